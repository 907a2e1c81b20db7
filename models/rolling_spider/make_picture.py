"""Draw `model.png` (the README's picture) from the STL parts, with matplotlib (no OpenGL needed).

    python models/rolling_spider/make_picture.py [--wheels] [--out model.png]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))

from drone.model import DroneModel  # noqa: E402
from drone.model.drone_model import rotor_positions_flu  # noqa: E402

COLOURS = {"frame": (0.85, 0.85, 0.88), "battery": (0.25, 0.25, 0.3), "motor": (0.3, 0.3, 0.35),
           "propeller": (0.15, 0.15, 0.15), "wheel": (0.2, 0.5, 0.9)}
LIGHT = np.array([0.3, -0.4, 0.85]) / np.linalg.norm([0.3, -0.4, 0.85])


def _shaded(mesh, offset, colour):
    tris = mesh.triangles + np.asarray(offset)
    shade = 0.45 + 0.55 * np.clip(mesh.face_normals @ LIGHT, 0, 1)
    return tris, np.clip(np.outer(shade, colour), 0, 1)


def draw(model: DroneModel, out: Path) -> Path:
    items = [(model.meshes[p.part], p.pos, COLOURS[p.part]) for p in model.placements]
    for i, pos in enumerate(rotor_positions_flu(model.params)):
        prop = model.meshes["propeller"].copy()
        prop.apply_transform(_rot_z(0.6 + i * 0.9))
        items.append((prop, pos, COLOURS["propeller"]))
    fig = plt.figure(figsize=(6, 4.5), dpi=120)
    ax = fig.add_subplot(projection="3d")
    tris, cols = zip(*(_shaded(m, o, c) for m, o, c in items))
    ax.add_collection3d(Poly3DCollection(np.vstack(tris) * 1e3, facecolors=np.vstack(cols),
                                         edgecolors="none"))
    r = 95 if model.wheels else 80
    ax.set(xlim=(-r, r), ylim=(-r, r), zlim=(-r / 2, r / 2), xlabel="x forward (mm)",
           ylabel="y left (mm)", zlabel="z up (mm)")
    ax.set_box_aspect((2, 2, 1))
    ax.view_init(elev=28, azim=-130)
    ax.set_title(f"Rolling Spider model: {model.mass_kg * 1e3:.1f} g, parts from make_parts.py")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wheels", action="store_true")
    ap.add_argument("--out", type=Path, default=HERE / "model.png")
    a = ap.parse_args()
    print("wrote", draw(DroneModel.load(HERE, wheels=a.wheels), a.out))
