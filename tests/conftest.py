"""Fixtures shared by the test files."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def ray_session():
    """One local Ray instance for the whole test run (per xdist worker), shut down at its end;
    tests that need it are skipped when Ray (the optional extra `drone[ray]`) is missing."""
    ray = pytest.importorskip("ray")
    from drone.sweep.ray_backend import init_local

    if not ray.is_initialized():
        init_local(2)
    yield ray
    ray.shutdown()
