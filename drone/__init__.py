"""drone: open simulator, flight software and firmware generator for the Parrot Rolling Spider.

    import drone
    result = drone.fly(controller="pid", mission="step", seed=3)   # drone.flight.fly
    drone.log.read("logs/hover.mcap")["/sensors/imu"]["acc_z"]     # drone.log

`fly` and `log` are imported on first use (PEP 562), so `import drone` stays light.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

__all__ = ["__version__", "fly", "log"]


def __getattr__(name: str):
    if name == "fly":
        from drone.flight import fly

        return fly
    if name == "log":
        return importlib.import_module("drone.log")
    raise AttributeError(f"module 'drone' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | {"fly", "log"})
