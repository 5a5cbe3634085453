"""The first-run note: numba's on-disk cache is read correctly (absent, then fresh, then stale)."""

from __future__ import annotations

import importlib.util
import io
import os
import sys

from dynamics.jitcache import announce_compile, is_cached

SOURCE = """
import numba as nb

@nb.njit(cache=True)
def twice(x):
    return 2.0 * x
"""


def _load(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def test_cache_state_is_read_from_numbas_index(tmp_path):
    src = tmp_path / "jit_probe_mod.py"
    src.write_text(SOURCE)
    mod = _load(src, "jit_probe_mod")
    assert not is_cached([mod.twice])                    # never compiled: no index
    out = io.StringIO()
    assert announce_compile([mod.twice], "the probe", seconds="1 s", stream=out)
    assert out.getvalue().startswith("note: first run: compiling the probe")
    assert mod.twice(1.5) == 3.0                         # compiles and writes the cache
    assert is_cached([mod.twice])
    # a fresh process (a new dispatcher) sees the cache; nothing is printed
    again = _load(src, "jit_probe_mod_again")
    assert is_cached([again.twice])
    quiet = io.StringIO()
    assert not announce_compile([again.twice], "the probe", seconds="1 s", stream=quiet)
    assert quiet.getvalue() == ""
    # editing the source makes the cache stale
    src.write_text(SOURCE + "\n# edited\n")
    os.utime(src, (1e9, 1e9))
    edited = _load(src, "jit_probe_mod_edited")
    assert not is_cached([edited.twice])
