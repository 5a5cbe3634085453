import os

import pytest
import rerun as rr

os.environ.setdefault("RERUN_ANALYTICS", "0")


@pytest.fixture(autouse=True, scope="session")
def _rerun_strict():
    """Rerun logging errors raise in tests instead of warning."""
    rr.set_strict_mode(True)
    yield
