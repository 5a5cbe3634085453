"""``rerun rrd verify`` on a recording, as the tests check every ``.rrd`` they write."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path


def assert_rrd_verifies(path: str | Path) -> None:
    """Run the ``rerun`` CLI's ``rrd verify`` on ``path``; fail the test with its stderr unless
    it exits 0 (the file reads back and every chunk matches its archetypes)."""
    rerun = shutil.which("rerun")
    assert rerun is not None, "the rerun CLI (rerun-sdk) is not on PATH"
    res = subprocess.run([rerun, "rrd", "verify", str(path)], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
