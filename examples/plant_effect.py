"""A plant effect written once, in Python, flying in both engines: a steady side push.

The effect below is the whole change: one function in firmware_gen.pyc's subset plus the
declaration of its parameters. The Python engine calls it every control period; the C kernel
compiles the same source into its plant (drone.model.effects), so both fly the same flight bit
for bit.

    python examples/plant_effect.py           # hover 8 s, pushed sideways from t = 4 s
"""

from __future__ import annotations

from drone.model.cycle import K_SUBX, K_SUBZ, Out, Vec
from drone.model.effects import PlantEffect
from drone.paramset import Param, ParamSet

SIDE_PUSH_PARAMS = ParamSet("side_push", [
    Param("force_n", "N", 0.03, -0.5, 0.5, "assumed", "example: a light side wind on the hull",
          "steady force along MuJoCo's world y (left), N"),
    Param("start_s", "s", 4.0, 0.0, 1e6, "assumed", "example", "when the push starts, s"),
])


def side_push(kin: Vec, t: float, p: Vec, ctrl: Out, xfrc: Out) -> None:
    """From start_s on, a force along world y at the drone's CoG (the wrench acts at the
    body's CoM, so add the moment that moves it to the CoG, as the drag does)."""
    if t >= p[1]:
        fy = p[0]
        xfrc[1] = xfrc[1] + fy
        xfrc[3] = xfrc[3] - kin[K_SUBZ] * fy
        xfrc[5] = xfrc[5] + kin[K_SUBX] * fy


def side_push_effect(**values: float) -> PlantEffect:
    return PlantEffect(side_push, SIDE_PUSH_PARAMS, values)


def main() -> None:
    from drone.flight import fly

    opts = {"effects": [side_push_effect()]}
    base = fly(duration_s=8.0, seed=1)
    pushed = {e: fly(duration_s=8.0, seed=1, engine=e, plant_options=opts)
              for e in ("kernel", "python")}
    k, p = (pushed[e].arrays["/truth/twist"] for e in ("kernel", "python"))
    same = all((k[f] == p[f]).all() for f in k)
    print(f"nominal drift {base.summary['max_drift_m']:.3f} m, pushed "
          f"{pushed['kernel'].summary['max_drift_m']:.3f} m; kernel == python: {same}")


if __name__ == "__main__":
    main()
