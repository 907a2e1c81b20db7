"""The robustness envelope: what a Monte Carlo campaign varies, and how one flight's draws are made.

Each `Variation` draws its values from its own stream, seeded by (campaign seed, flight index,
variation index): flight i's draws depend only on (seed, i), and switching one variation off
leaves the others' draws unchanged. The flight's own seed (sensor noise, the airframe's motor
spread) is derived from (seed, i) too.

The true drone varies; the flight software keeps the nominal model it was given (mass and inertia
are scaled in the plant, not in the model's parameters, so the controller is not retuned).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from drone.errors import ConfigError
from drone.model.parameters import MODEL_PARAMS
from drone.sensors import SENSOR_PARAMS

IMU_NOISE = ("acc_noise_x", "acc_noise_y", "acc_noise_z", "gyro_noise_x", "gyro_noise_y",
             "gyro_noise_z")
IMU_BIAS = ("acc_bias_std", "gyro_bias_std")


@dataclass(frozen=True)
class Variation:
    name: str  # the --vary name
    doc: str  # what is drawn, with its range and unit
    draw: Callable[[np.random.Generator], dict]  # -> {key: value}, JSON-friendly


def _u(lo: float, hi: float):
    return lambda rng: float(rng.uniform(lo, hi))


def _weak_motor(rng: np.random.Generator) -> dict:
    return {"weak_motor_index": int(rng.integers(0, 4)),
            "weak_motor_factor": float(rng.uniform(0.8, 1.0))}


# Order matters only for the streams' keys: append new variations at the end.
VARIATIONS: tuple[Variation, ...] = (
    Variation("mass", "total mass x U[0.9, 1.1]", lambda r: {"mass_scale": _u(0.9, 1.1)(r)}),
    Variation("inertia", "inertia about the CoG x U[0.8, 1.2]",
              lambda r: {"inertia_scale": _u(0.8, 1.2)(r)}),
    Variation("thrust", "thrust of every rotor x U[0.85, 1.15]",
              lambda r: {"thrust_scale": _u(0.85, 1.15)(r)}),
    Variation("motor_tau", "motor time constant x 2^U[-1, 1] (0.5x .. 2x)",
              lambda r: {"motor_tau_factor": float(2.0 ** r.uniform(-1.0, 1.0))}),
    Variation("imu", "IMU noise std x U[1, 2] and bias std x U[1, 2]",
              lambda r: {"imu_noise_factor": _u(1.0, 2.0)(r), "imu_bias_factor": _u(1.0, 2.0)(r)}),
    Variation("battery", "battery charge at start U[0.4, 1.0] (below 50 %: takeoff refused)",
              lambda r: {"battery_soc": _u(0.4, 1.0)(r)}),
    Variation("wind", "Dryden gusts, horizontal sigma U[0, 0.5] m/s",
              lambda r: {"wind_sigma_m_s": _u(0.0, 0.5)(r)}),
    Variation("weak_motor", "one motor (random) at U[0.8, 1.0] of its thrust", _weak_motor),
    Variation("sonar_dropout", "sonar dropout probability per sample U[0, 0.3]",
              lambda r: {"sonar_dropout_prob": _u(0.0, 0.3)(r)}),
)
NAMES = tuple(v.name for v in VARIATIONS)


def parse_vary(text: str | None) -> tuple[str, ...]:
    """'all' (or None), 'none', or a comma list of variation names."""
    if text is None or text.strip() == "all":
        return NAMES
    if text.strip() == "none":
        return ()
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in NAMES]
    if bad:
        raise ConfigError("--vary", f"unknown variation(s) {', '.join(bad)}",
                          f"choose from all, none, {', '.join(NAMES)}")
    return tuple(n for n in NAMES if n in names)  # canonical order


def flight_seed(seed: int, index: int) -> int:
    """The flight's own seed (sensor noise, motor spread) from (campaign seed, flight index)."""
    return int(np.random.SeedSequence(seed, spawn_key=(index,)).generate_state(1)[0])


def draw(seed: int, index: int, vary: tuple[str, ...]) -> dict:
    """All draws of flight `index` for the enabled variations."""
    out: dict = {}
    for k, v in enumerate(VARIATIONS):
        if v.name in vary:
            rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index, k + 1)))
            out.update(v.draw(rng))
    return out


def flight_kwargs(draws: dict) -> dict:
    """FlightConfig keyword arguments realising `draws` (plant, model, sensor and wind)."""
    plant: dict = {}
    sensors: dict = {}
    model: dict = {}
    kw: dict = {}
    for key in ("mass_scale", "inertia_scale", "thrust_scale"):
        if key in draws:
            plant[key] = draws[key]
    if "weak_motor_index" in draws:
        scale = [1.0, 1.0, 1.0, 1.0]
        scale[draws["weak_motor_index"]] = draws["weak_motor_factor"]
        plant["motor_scale"] = tuple(scale)
    if "motor_tau_factor" in draws:
        model["motor_tau_s"] = MODEL_PARAMS.params["motor_tau_s"].default * draws["motor_tau_factor"]
    for key, fields in (("imu_noise_factor", IMU_NOISE), ("imu_bias_factor", IMU_BIAS)):
        if key in draws:
            sensors.update({f: SENSOR_PARAMS.params[f].default * draws[key] for f in fields})
    if "sonar_dropout_prob" in draws:
        sensors["sonar_dropout_prob"] = draws["sonar_dropout_prob"]
    if "battery_soc" in draws:
        kw["battery_soc"] = draws["battery_soc"]
    if "wind_sigma_m_s" in draws:
        kw["wind_sigma_m_s"] = draws["wind_sigma_m_s"]
    if plant:
        kw["plant_options"] = plant
    if sensors:
        kw["sensor_options"] = sensors
    if model:
        kw["model_params"] = model
    return kw
