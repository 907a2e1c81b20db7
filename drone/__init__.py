"""drone: open simulator, flight software and firmware generator for the Parrot Rolling Spider."""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__", "fly"]


def fly(*args, **kwargs):
    """Fly one flight; see `drone.flight.fly`. Imported lazily so `import drone` stays light."""
    from drone.flight import fly as _fly

    return _fly(*args, **kwargs)
