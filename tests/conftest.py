import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")


@pytest.fixture(scope="session")
def variations_cache(tmp_path_factory):
    """One variation-cache directory for the whole run (never the user's). Each small set is then
    generated once per run instead of once per test (10–25 s each on 2 cores). Sharing cannot hand
    a test the wrong set: a file is keyed by everything its set depends on, and a stale or corrupt
    one is rebuilt. Tests of the cache itself use an empty directory of their own."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        # Under pytest-xdist each worker has its own basetemp; their parent is this run's, so the
        # workers share one directory. Cache writes are atomic, so two workers that build the same
        # set at once only duplicate work.
        path = tmp_path_factory.getbasetemp().parent / "variations-cache"
        path.mkdir(exist_ok=True)
        return path
    return tmp_path_factory.mktemp("variations-cache")
