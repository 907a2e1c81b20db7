"""The Rolling Spider model: parameters, CAD parts, mass properties, MJCF and the physics plant.

Re-exports are lazy (PEP 562) so that `from drone.model.thrust_table import ThrustTable` — what
the flight software needs — never imports mujoco or trimesh.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "DroneModel": "drone.model.drone_model",
    "MODEL_PARAMS": "drone.model.parameters",
    "Plant": "drone.model.plant",
    "ThrustTable": "drone.model.thrust_table",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'drone.model' has no attribute {name!r}")
