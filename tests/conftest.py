"""Shared test configuration: hypothesis profiles, headless plotting, compiles for a cold cache."""

import os
import warnings

import _warm_up
import numpy as np
import pytest
from hypothesis import HealthCheck, settings

os.environ.setdefault("MPLBACKEND", "Agg")

# CI runs derandomized so a landing never fails by chance; locally, explore.
settings.register_profile(
    "ci",
    derandomize=True,
    deadline=None,
    max_examples=40,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", deadline=None, max_examples=40, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("ci" if os.environ.get("CI") else "dev")


@pytest.fixture
def rng():
    """A seeded generator per test."""
    return np.random.default_rng(12345)


def pytest_collection_finish(session):
    """On a cold Numba cache, compile what the session needs alongside it (tests/_warm_up.py)."""
    if not session.config.option.collectonly:
        try:
            _warm_up.start(session.items)
        except Exception as exc:  # noqa: BLE001 - a helper's failure must not stop the tests (they compile)
            warnings.warn(f"tests/_warm_up.py did not start: {type(exc).__name__}: {exc}", stacklevel=1)


def pytest_sessionfinish(session):
    _warm_up.stop()
