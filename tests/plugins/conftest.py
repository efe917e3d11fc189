"""The plugin tests: ``shoal_faulty`` (plugins that break their contracts) on sys.path."""

from pathlib import Path

import pytest

FAULTY = Path(__file__).parent / "faulty"


@pytest.fixture
def faulty(monkeypatch):
    """``shoal_faulty`` importable in this process and in the processes it starts."""
    monkeypatch.syspath_prepend(str(FAULTY))
    monkeypatch.setenv("PYTHONPATH", str(FAULTY))
    return "shoal_faulty"
