"""Everything a flight needs, built from a `FlightConfig`: plant, sensors, flight software,
mission, recorder. Kept apart from the loop so `drone.flight` stays the loop alone."""

from __future__ import annotations

import dataclasses
import functools
import subprocess
import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from drone import __version__
from drone.fsw.controllers import controller_label
from drone.fsw.flight_software import FlightSoftware, FswConfig
from drone.log import FlightRecorder
from drone.log.meta import model_attachments
from drone.log.topics import TOPICS, doubles_topic, flight_frame_topics, image_topic
from drone.missions import make_mission
from drone.model import DroneModel, Plant
from drone.sensors import Sensors


IMAGE_TOPIC = "/camera/image"


@dataclass
class FlightRig:
    plant: Plant
    sensors: Sensors
    fsw: FlightSoftware
    mission: object
    recorder: FlightRecorder
    model: DroneModel
    motor_scale: tuple[float, float, float, float]
    wind: object = None  # drone.wind.DrydenWind (gusts, rotor inflow), or None in still air
    after_step: Callable[[float], None] = lambda t_s: None  # per-cycle hook (PIL logs its count)
    fsw_runs_in: str = "python"  # "c" | "python callback" (set by the kernel engine) | "python"
    notice: str | None = None  # one line for the user (e.g. why the controller is not in C)
    camera: object = None  # drone.camera.FlightCamera, or None without a camera
    camera_mode: str = "off"  # fast | mujoco | off


@functools.lru_cache(maxsize=1)
def git_revision() -> str:
    """The source tree's commit (once per process: flights of a campaign share it)."""
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, cwd=Path(__file__).parent, timeout=5)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def model_hash(folder: str | Path) -> str:
    """SHA-256 over the model folder's MJCF, STL parts and tables (names and bytes)."""
    h = hashlib.sha256()
    folder = Path(folder)
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.suffix.lower() in (".xml", ".stl", ".csv"):
            h.update(p.relative_to(folder).as_posix().encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def single_threaded_blas():
    """A context in which BLAS/LAPACK use one thread. The set-up's LAPACK calls on tiny
    matrices (the estimator's Riccati solve, the Dryden filters' matrix exponentials) otherwise
    wake OpenBLAS's thread pool, whose threads then spin for about 0.1 s on the other cores:
    that made two flights in parallel processes each 1.4x slower (drone bench, batch)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def build_flight(cfg) -> FlightRig:
    with single_threaded_blas():
        return _build_flight(cfg)


def _build_flight(cfg) -> FlightRig:
    from drone import params_file

    cfg = params_file.apply(cfg)  # a --params file's values into model_params, sensor_options...

    seeds = np.random.SeedSequence(cfg.seed).spawn(2)
    sensor_rng = np.random.default_rng(seeds[0])
    mission = make_mission(cfg.mission, cfg.duration_s, course=cfg.course)
    if cfg.reference is not None:  # connect before anything is built or written
        from drone.reference import LiveMission, ReferenceClient, split_address

        mission = LiveMission(mission, ReferenceClient(*split_address(cfg.reference)))
    model, plant, motor_scale = _model_and_plant(cfg)
    fsw = _make_fsw(cfg, fsw_config(cfg, model, plant))
    sensors = Sensors(sensor_rng, noise=cfg.sensor_noise, **cfg.sensor_options)
    metadata = {
        "package_version": __version__,
        "git_revision": git_revision(),
        "model_hash": model_hash(cfg.model_dir),
        "flight_config": _jsonable(dataclasses.asdict(cfg)),
        "model_params": model.params.as_dict(),
        "parameters": params_file.provenance(cfg),  # every set's values and where each came from
        "controller": controller_label(cfg.controller),
        "controller_spec": cfg.controller if isinstance(cfg.controller, str) else repr(cfg.controller),
        "controller_gains": _jsonable(_gains(fsw)),
        "mission": cfg.mission,
        "seed": cfg.seed,
        "motor_scale": list(motor_scale),
        "sensor_bias": list(sensors.bias),
    }
    if cfg.controller_impl != "float":
        metadata["firmware_ir_hash"] = fsw.graph.hash()
    attachments = model_attachments(cfg.model_dir) if cfg.log_path else ()
    # the frame's run-time topics (a controller may log no terms: no /control/internals)
    topics = [t for t in flight_frame_topics(
        fsw.internal_fields, f"{controller_label(cfg.controller)} controller terms")
        if t.name not in TOPICS]
    if cfg.controller_impl == "pil":
        topics.append(doubles_topic("/firmware/pil", [("instr_count", "1")],
                                    "instructions the emulated ARM926 executed in each step"))
    cam_mode = camera_mode(cfg, mission)
    if cam_mode != "off" and cfg.image_log_hz > 0:
        topics.append(image_topic(IMAGE_TOPIC, "the downward camera's frames (PNG, 160 x 120 "
                                  "RGB; row 0 the drone's front, column 0 its left), "
                                  f"{cfg.image_log_hz:g} per second of the 60 Hz stream"))
    recorder = FlightRecorder(cfg.log_path, metadata, attachments, topics=topics)
    wind = None
    mp = model.params
    if cfg.wind_sigma_m_s or mp.rotor_turbulence:  # the air: gusts, the rotors' inflow
        from drone.wind import DrydenConfig, DrydenWind

        # a third child seed: the first two streams stay as they were
        wind_rng = np.random.default_rng(np.random.SeedSequence(cfg.seed).spawn(3)[2])
        wind = DrydenWind(DrydenConfig.low_altitude(cfg.wind_sigma_m_s, dt_s=cfg.control_dt_s),
                          wind_rng, mp.rotor_turbulence, mp.rotor_turbulence_tau_s)
    rig = FlightRig(plant, sensors, fsw, mission, recorder, model, motor_scale, wind)
    rig.camera_mode = cam_mode
    if cam_mode != "off":
        rig.camera = _flight_camera(cfg, rig)
    if cfg.controller_impl == "pil":
        write = recorder.write
        rig.after_step = lambda t_s: write("/firmware/pil", t_s, (fsw.last_instructions,))
    return rig


def _model_and_plant(cfg) -> tuple[DroneModel, Plant, tuple[float, float, float, float]]:
    """The flight's model and plant at rest, with this seed's motor spread."""
    vehicle_rng = np.random.default_rng(np.random.SeedSequence(cfg.seed).spawn(2)[1])
    model = DroneModel.load(cfg.model_dir, wheels=cfg.wheels, params=cfg.model_params or None)
    spread = vehicle_rng.normal(0.0, 1.0, 4) * cfg.motor_spread  # this airframe's manufacturing
    motor_scale = tuple(float(max(0.0, 1.0 + s)) for s in spread)
    if "motor_scale" in cfg.plant_options:  # an explicit fault (e.g. a weak motor) multiplies
        motor_scale = tuple(a * float(b) for a, b in
                            zip(motor_scale, cfg.plant_options["motor_scale"]))
    options = {k: v for k, v in cfg.plant_options.items() if k != "motor_scale"}
    plant = Plant(model, physics_dt_s=cfg.physics_dt_s, ground_effect=cfg.ground_effect,
                  drag=cfg.drag, battery_soc=cfg.battery_soc, motor_scale=motor_scale, **options)
    return model, plant, motor_scale


def fsw_config(cfg, model: DroneModel | None = None, plant: Plant | None = None) -> FswConfig:
    """The flight software's configuration for the flight `cfg` (a `FlightConfig`): the model's
    numbers, where the CoG and sonar sit at rest on the plant, the controller, its gains and the
    power gain. The one function behind every `drone fly` implementation and `drone firmware`
    (so the firmware it emits is the one the simulator flies: same IR hash). Builds the model
    and plant when not given."""
    if model is None or plant is None:
        from drone import params_file

        model, plant, _ = _model_and_plant(params_file.apply(cfg))
    surface = model.params.platform_height_m if plant.start == "platform" else 0.0
    fsw_cfg = FswConfig.from_model(model, rest_truth=plant.truth(), surface_height_m=surface,
                                   controller=cfg.controller, power_gain=cfg.power_gain,
                                   dt_s=cfg.control_dt_s)
    return with_gains(fsw_cfg, cfg.gains) if cfg.gains else fsw_cfg


def with_gains(fsw_cfg: FswConfig, gains: dict) -> FswConfig:
    """`fsw_cfg` with fields of its controller's config replaced (e.g. {"kp_alt_n_m": 1.5}),
    checked by `drone.fsw.controllers.check_gains` (names and declared ranges)."""
    from drone.errors import ConfigError
    from drone.fsw.controllers import check_gains, controller_config

    base = controller_config(FlightSoftware(fsw_cfg).controller)  # its default (designed) config
    if base is None:
        raise ConfigError("gains", f"controller {controller_label(fsw_cfg.controller)} holds no "
                          "config dataclass (self.cfg)", "give it one, see docs/controllers.md")
    values = check_gains(fsw_cfg.controller, gains, config=type(base))
    return dataclasses.replace(fsw_cfg, controller_config=dataclasses.replace(base, **values))


def _make_fsw(cfg, fsw_cfg: FswConfig):
    """The flight software in the chosen implementation: `float` (Python floats), `fixed`
    (the traced IR in bit-exact integers), `sil` (the generated C on the host), `pil` (the
    generated C for the ARM926 on an emulated core)."""
    if cfg.controller_impl == "float":
        return FlightSoftware(fsw_cfg)
    from firmware_gen.runtime import FirmwareFlightSoftware

    return FirmwareFlightSoftware(fsw_cfg, impl=cfg.controller_impl)


def _gains(fsw) -> dict:
    from drone.fsw.controllers import controller_config

    c = controller_config(fsw.controller)
    return dataclasses.asdict(c) if c is not None else {}


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (int, float, str, bool)) or obj is None:
        return obj
    return repr(obj)


def camera_mode(cfg, mission) -> str:
    """fast | mujoco | off: `auto` is fast when the mission flies by its camera or a hook
    wants frames, else off."""
    if cfg.camera != "auto":
        return cfg.camera
    return "fast" if (hasattr(mission, "on_frame") or cfg.camera_hook is not None) else "off"


def _flight_camera(cfg, rig: FlightRig):
    """The flight's camera over the course's floor (the default course unless `course`)."""
    from drone import camera, course as course_mod

    course = getattr(rig.mission, "course", None) or course_mod.load_course(cfg.course)
    floor = course_mod.floor_of(course, rig.model.params.platform_half_m)
    if rig.camera_mode == "mujoco":
        renderer = camera.MujocoCamera(course_mod.render_spec(rig.model, course, floor).compile())
    else:
        renderer = camera.FloorCamera(floor, camera.camera_offset(rig.plant.mj_model))
    hook, on_result = cfg.camera_hook, None
    if hasattr(rig.mission, "on_frame"):
        hook = hook or rig.mission.hook
        on_result = rig.mission.on_frame
    record = _image_recorder(rig.recorder, cfg.image_log_hz) if cfg.image_log_hz > 0 else None
    return camera.FlightCamera(renderer, cfg.control_dt_s, hook, on_result, record)


def _image_recorder(recorder, rate_hz: float):
    """A frame callback that logs every frame at or after each 1/rate tick (PNG)."""
    from drone.log.images import encode_png

    period = 1.0 / rate_hz
    state = {"next": 0.0}

    def record(t_s: float, rgb) -> None:
        if t_s + 1e-9 >= state["next"]:
            recorder.image(IMAGE_TOPIC, t_s, encode_png(rgb))
            state["next"] += period * max(1, int((t_s + 1e-9 - state["next"]) // period) + 1)

    return record
