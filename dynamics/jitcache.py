"""Whether numba's on-disk cache already holds compiled kernels (to say so before compiling).

A fresh install compiles each kernel on first use (tens of seconds in all) and caches it beside
the source; later processes load it in well under a second. Commands call :func:`is_cached` on
the kernels a job will need and, when it is False, print one line saying that the first run
compiles, so a user does not take the pause for a hang.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable


def is_cached(kernels: Iterable) -> bool:
    """True if every numba dispatcher in ``kernels`` has a fresh entry in its on-disk cache.

    Reads numba's cache index (fresh means: written for the current source file). On any
    numba internals it does not recognise it answers True (no message rather than a wrong one).
    """
    for k in kernels:
        try:
            index = k._cache._cache_file._load_index()  # {} when absent or stale
        except Exception:  # noqa: BLE001 - private numba API; assume cached
            continue
        if not index:
            return False
    return True


def announce_compile(kernels: Iterable, what: str, *, seconds: str, stream=None) -> bool:
    """Print ``note: first run: compiling <what> (about <seconds>, once)`` unless cached.

    Returns whether the note was printed.
    """
    if is_cached(kernels):
        return False
    print(f"note: first run: compiling {what} (about {seconds}; cached for later runs)",
          file=stream if stream is not None else sys.stderr, flush=True)
    return True
