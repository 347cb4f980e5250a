"""The fault-injection suite: every test runs in its own empty directory (the shared
``isolated`` fixture of tests/conftest.py)."""
import pytest


@pytest.fixture(autouse=True)
def _isolated(isolated):
    return isolated
