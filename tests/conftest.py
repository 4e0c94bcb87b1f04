import os
import warnings

# Torch in every test process on one thread: the CI machine has 2 cores and tests may run beside a sweep.
os.environ.setdefault("OMP_NUM_THREADS", "1")
warnings.filterwarnings("ignore", message=".*is not within the observation space.*")

import pytest  # noqa: E402


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory, monkeypatch):
    """Artifacts of one test session go to a temporary store, never the user's cache."""
    monkeypatch.setenv("RESKILL_BENCH_CACHE", str(tmp_path_factory.getbasetemp() / "cache"))
