"""Fixtures of the fault-injection suite: every test runs in its own empty directory."""
import pytest

from securetrack_cli import cli
from securetrack_cli.store.cache import CACHE_ENV


@pytest.fixture(autouse=True)
def _isolate(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(CACHE_ENV, raising=False)
    monkeypatch.setitem(cli._STATE, "debug", False)
