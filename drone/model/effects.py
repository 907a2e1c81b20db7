"""Plant variants: a plant effect written once, in Python, that runs in every engine.

An effect is a function in `firmware_gen.pyc`'s subset (see drone/model/cycle.py),

    def my_effect(kin: Vec, t: float, p: Vec, ctrl: Out, xfrc: Out) -> None: ...

called once per control period after the nominal plant (motors, ground effect, drag) with
`kin` (drone.model.cycle.KIN: CoG offset and velocity in MuJoCo's world, body rates, CoG
height), the period's start time `t` (s), its parameters `p` (in the order of its `ParamSet`),
and MuJoCo's eight controls `ctrl` (thrust1..4 N, spin1..4 N m) and the body's wrench `xfrc`
(force N, torque N m, world axes at the body's CoM) to change in place. Its parameters are
declared as a `drone.paramset.ParamSet` (unit, default, range, source), overridden by name:

    PlantEffect(my_effect, MY_PARAMS, {"force_n": 0.05})

and it flies through `fly(plant_options={"effects": [effect]})`: the Python engine calls the
function, the C kernel compiles the same source (firmware_gen.pyc) into its plant.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from drone.errors import ConfigError
from drone.paramset import ParamSet


@dataclass(frozen=True)
class PlantEffect:
    apply: Callable  # (kin, t, p, ctrl, xfrc) -> None, in firmware_gen.pyc's subset
    params: ParamSet  # its parameters, declared once
    values: dict = field(default_factory=dict)  # overrides of the declared defaults

    def vector(self) -> tuple[float, ...]:
        """The parameters in declaration order, checked against their declared ranges."""
        v = self.params.resolve(self.values)
        return tuple(float(v[name]) for name in self.params.params)


def check_effects(effects) -> tuple[PlantEffect, ...]:
    effects = tuple(effects or ())
    for i, e in enumerate(effects):
        if not isinstance(e, PlantEffect):
            raise ConfigError(f"plant.effects[{i}]", f"{type(e).__name__} is not a PlantEffect",
                              "wrap the function: drone.model.effects.PlantEffect(fn, params)")
    names = [e.apply.__name__ for e in effects]
    if len(set(names)) != len(names):
        raise ConfigError("plant.effects", f"two effects share a function name: {names}",
                          "give each effect's function its own name")
    return effects


def effects_c(effects) -> str:
    """The effects' C (translated from their source) and `plant_effects`, which calls each with
    its slice of the parameter vector: the kernel's part of kernel_plant.h."""
    from firmware_gen.pyc import translate

    fns = [e.apply for e in effects]
    body, off = [], 0
    for e in effects:
        body.append(f"    py_{e.apply.__name__}(kin, t, p + {off}, ctrl, xfrc);")
        off += len(e.params.params)  # (a dict: name -> Param)
    disp = ("static void plant_effects(const double *kin, double t, const double *p, "
            "double *ctrl, double *xfrc)\n{\n    (void)kin; (void)t; (void)p; (void)ctrl; "
            "(void)xfrc;\n" + "\n".join(body) + ("\n" if body else "") + "}\n")
    return translate(fns, prelude=False) + "\n" + disp
