from __future__ import annotations

import pytest

from tests.agents.runs import train_tiny


@pytest.fixture(scope="session")
def cloth_run(tmp_path_factory):
    """A tiny ClothDrag run (:func:`tests.agents.runs.train_tiny`), trained once per session
    (once per pytest-xdist worker): tests copy it before they change it."""
    return train_tiny(tmp_path_factory.mktemp("runs"))
