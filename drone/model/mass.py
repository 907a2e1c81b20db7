"""Mass properties: each part's from its mesh and published mass, combined by parallel axes.

A part is a watertight mesh of uniform density scaled to its mass: trimesh's exact polyhedral
integrals give its centre of mass and its inertia about that centre (MuJoCo's own default mesh
inertia is not used). Parts placed in the body frame by a translation combine by the
parallel-axis theorem: I = sum(I_i + m_i (|d_i|^2 E - d_i d_i^T)), d_i from the combined CoM.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh

from drone.errors import ModelError


@dataclass(frozen=True)
class MassProps:
    mass_kg: float
    com_m: tuple[float, float, float]  # centre of mass in the frame the part is placed in
    inertia_kgm2: tuple[tuple[float, ...], ...]  # 3x3 about com_m, axes of that frame

    def moved(self, offset: tuple[float, float, float]) -> "MassProps":
        """The same part translated by `offset` (m)."""
        c = tuple(a + b for a, b in zip(self.com_m, offset))
        return MassProps(self.mass_kg, c, self.inertia_kgm2)

    def principal(self) -> tuple[float, float, float]:
        return tuple(float(v) for v in np.linalg.eigvalsh(np.array(self.inertia_kgm2)))


def check_mass(where: str, mass_kg: float) -> float:
    if not (isinstance(mass_kg, (int, float)) and math.isfinite(mass_kg) and mass_kg > 0):
        raise ModelError(where, f"mass must be > 0 kg, got {mass_kg!r}", "fix the mass parameter")
    return float(mass_kg)


def check_inertia(where: str, inertia) -> np.ndarray:
    """Raise ModelError unless `inertia` is a finite, symmetric, positive-definite 3x3 that
    satisfies the triangle inequality (a physical rigid body)."""
    a = np.asarray(inertia, dtype=float)
    if a.shape != (3, 3) or not np.all(np.isfinite(a)):
        raise ModelError(where, "inertia must be a finite 3x3 matrix", "fix the part or parameter")
    if not np.allclose(a, a.T, rtol=1e-9, atol=1e-15):
        raise ModelError(where, "inertia matrix is not symmetric", "fix the part or parameter")
    ev = np.linalg.eigvalsh(a)
    if ev[0] <= 0:
        raise ModelError(where, f"inertia must be positive definite, eigenvalues {ev.tolist()}",
                         "a mass or inertia <= 0 is not a rigid body; fix the part or its mass")
    if ev[0] + ev[1] < ev[2] * (1 - 1e-9):
        raise ModelError(where, "principal inertias violate the triangle inequality",
                         "fix the part's inertia")
    return a


def part_props(name: str, mesh: trimesh.Trimesh, mass_kg: float) -> MassProps:
    """Centre of mass and inertia (about it) of a uniform-density mesh of the given mass."""
    mass_kg = check_mass(f"{name}.mass", mass_kg)
    volume = float(mesh.volume)
    if not volume > 0:
        raise ModelError(name, f"mesh volume {volume} m^3 is not positive", "check the part")
    m = mesh.copy()
    m.density = mass_kg / volume
    inertia = check_inertia(f"{name}.inertia", m.moment_inertia)
    com = tuple(float(v) for v in m.center_mass)
    return MassProps(mass_kg, com, tuple(tuple(float(v) for v in row) for row in inertia))


def combine(parts: list[MassProps], where: str = "model") -> MassProps:
    """One rigid body from parts in the same frame (parallel-axis theorem)."""
    if not parts:
        raise ModelError(where, "no parts to combine", "give at least one part")
    mass = sum(p.mass_kg for p in parts)
    com = np.sum([p.mass_kg * np.array(p.com_m) for p in parts], axis=0) / mass
    inertia = np.zeros((3, 3))
    for p in parts:
        d = np.array(p.com_m) - com
        inertia += np.array(p.inertia_kgm2) + p.mass_kg * (d @ d * np.eye(3) - np.outer(d, d))
    inertia = 0.5 * (inertia + inertia.T)
    check_inertia(f"{where}.inertia", inertia)
    return MassProps(float(mass), tuple(float(v) for v in com),
                     tuple(tuple(float(v) for v in row) for row in inertia))
