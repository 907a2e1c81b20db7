"""The flight loop: MuJoCo physics at 1 kHz, the flight software at 200 Hz, logging, a summary.

    plant (MuJoCo + motors + battery)  --Truth-->  sensors  --SensorReadings (1 sample late)-->
    flight software (estimator, controller, mixer, supervisor)  --MotorCommands-->  plant

`fly()` is the one call behind `drone fly`; it returns a `FlightResult` with the summary (the
`--json` object) and the recorded arrays. Deterministic for a given seed.

Two engines run that loop: `_python_loop` below, the reference, and `drone.kernel` (the same
cycle in C: a fixed skeleton around the plant's functions generated from drone/model/cycle.py,
fed and read once per simulated second by `_kernel_loop`), the
default wherever the flight software has a C form (`float`: the traced FlightSoftware as
IEEE-double C; `sil`: the fixed-point firmware). They give the same flight bit for bit
(tests/test_kernel.py); `fixed` and `pil` run in the Python loop.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import os
import time
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Callable

import numpy as np

from drone.camera import GL_BACKENDS
from drone.errors import ConfigError
from drone.fieldspec import (ANY, BOOL, DICT, INT, PATH, PYTHON, STR, Naming, check_fields,
                             spec, spec_of)
from drone.frames import FRD_SIGNS
from drone.model import cycle
from drone.fsw.controllers import controller_label
from drone.metrics import rms, stepinfo
from drone.frame_values import frame_getter
from drone.log.topics import FRAME_TOPICS, frame_sources
from drone.signals import Event, ExitStatus, event_level

MODEL_DIR = Path(__file__).resolve().parent.parent / "models" / "rolling_spider"
CONTROLLER_IMPLS = ("float", "fixed", "sil", "pil")
ENGINES = ("auto", "kernel", "python")  # auto: the C kernel where the implementation has one
KERNEL_IMPLS = ("float", "sil")
CAMERA_MODES = ("auto", "off", "fast", "mujoco")
MAX_DURATION_S = 1e6  # s, the longest --duration (11 days; the battery lasts minutes)


@dataclass(frozen=True)
class FlightConfig:
    """One flight. Every field is declared with its type, physical range and unit (and the
    `drone fly` option that sets it); `validate` checks them all before anything is built."""

    # a name (open_loop | p | pid | rse | registered | installed), "file.py:Class",
    # "package.module:Class", a controller class or instance (drone.fsw.controllers)
    controller: object = spec("pid", kind=ANY, option="--controller")
    # hover | step | square | figure8 | a setpoint or waypoint CSV path
    mission: str | os.PathLike = spec("hover", kind=PATH, option="--mission")
    duration_s: float | None = spec(None, lo=0.0, hi=MAX_DURATION_S, unit="s", optional=True,
                                    option="--duration")  # None: the mission's own duration
    power_gain: float = spec(1.0, lo=0.0, hi=1.0, lo_open=True,
                             option="--power-gain")  # scales all motor commands
    seed: int = spec(0, kind=INT, lo=0, hi=2**64 - 1, option="--seed")
    physics_dt_s: float = spec(0.001, lo=1e-5, hi=0.01, unit="s")  # MuJoCo timestep
    control_dt_s: float = spec(0.005, lo=1e-4, hi=0.05, unit="s")  # flight-software period (200 Hz)
    # MCAP path; None: record in memory only
    log_path: str | os.PathLike | None = spec(None, kind=PATH, optional=True, option="--log")
    sensor_noise: bool = spec(True, kind=BOOL)  # IMU/pressure noise and biases on
    ground_effect: bool = spec(True, kind=BOOL)
    drag: bool = spec(True, kind=BOOL)
    wheels: bool = spec(False, kind=BOOL)
    battery_soc: float = spec(1.0, lo=0.0, hi=1.0, option="--battery", option_scale=100.0,
                              option_unit="%")  # state of charge at start
    # std of the per-flight motor thrust mismatch about the airframe's motor_eff_1..4, a fraction
    # of thrust (the real flights' variation: drone.calibration.power.fit_motors)
    motor_spread: float = spec(0.0, lo=0.0, hi=0.5)
    controller_impl: str = spec("float", kind=STR, choices=CONTROLLER_IMPLS,
                                option="--controller-impl")  # float | fixed | sil | pil
    model_dir: str = spec(str(MODEL_DIR), kind=PATH)
    # overrides of the model's parameters (drone.model.parameters checks them)
    model_params: dict = spec(kind=DICT, default_factory=dict)
    # overrides of the controller's config fields (SI), checked against their declared ranges
    gains: dict = spec(kind=DICT, default_factory=dict, option="--gain")
    plant_options: dict = spec(kind=DICT, default_factory=dict)  # extra keyword arguments for Plant
    sensor_options: dict = spec(kind=DICT, default_factory=dict)  # ... for Sensors
    # Dryden gust intensity (horizontal std, drone.wind), m/s; 0: still air
    wind_sigma_m_s: float = spec(0.0, lo=0.0, hi=10.0, unit="m/s")
    # kernel (the loop in C, drone.kernel) | python (the reference loop) | auto
    engine: str = spec("auto", kind=STR, choices=ENGINES, option="--engine")
    # fly at this multiple of real time (1: real time); None: flat out
    pace: float | None = spec(None, lo=0.0, hi=1e6, lo_open=True, optional=True, option="--pace")
    # HOST:PORT of an RSE reference-value server whose live references the hover phases fly
    # (drone.reference; `drone reference-server`); None: the mission alone
    reference: str | None = spec(None, kind=STR, optional=True, option="--reference")
    # the downward camera (drone.camera): fast (the floor's plane projection, no GL) | mujoco
    # (MuJoCo's renderer, EGL/OSMesa) | off | auto (fast when the mission or a hook needs it)
    camera: str = spec("auto", kind=STR, choices=CAMERA_MODES, option="--camera")
    # called with (t_s, rgb (120, 160, 3) uint8) at every 60 Hz frame; for `line`, replaces
    # the follower's image processing (return drone.course.LineFeatures)
    camera_hook: object = spec(None, kind=ANY, optional=True)
    # a drone's parameters (TOML, drone.params_file: [model], [sensors], ... sections of the
    # parameter sets, e.g. from `drone calibrate`), merged into model_params, sensor_options, ...
    params: str | os.PathLike | None = spec(None, kind=PATH, optional=True, option="--params")
    # the course file (TOML, drone.course) of `line` and of the camera's floor; None: default
    course: str | os.PathLike | None = spec(None, kind=PATH, optional=True, option="--course")
    # camera frames written to the log (/camera/image, PNG), per second; 0: none
    image_log_hz: float = spec(10.0, lo=0.0, hi=60.0, unit="Hz", option="--image-rate")

    def __post_init__(self) -> None:  # a pathlib.Path is as good as a str
        for name in ("mission", "log_path", "model_dir", "course", "params"):
            value = getattr(self, name)
            if isinstance(value, os.PathLike):
                object.__setattr__(self, name, os.fspath(value))

    def validate(self, naming: Naming = PYTHON) -> None:
        """Check every field (type, range, choices), the gains against the controller's
        declared ranges and the mission (a CSV is read and checked) before anything is built.
        A ConfigError names the field as the user wrote it: `naming` PYTHON (keywords, the
        default) or CLI (`drone fly`'s options)."""
        from drone.fsw.controllers import check_gains, resolve_controller
        from drone.missions import make_mission
        from drone.outputs import output_file

        check_fields(self, naming)
        where = lambda name: naming.where(name, spec_of(_FIELDS[name]))  # noqa: E731
        if self.params is not None:  # the file's sections, keys and ranges
            from drone.params_file import load

            load(self.params, where("params"))
        try:
            resolve_controller(self.controller)  # an unknown one lists the available ones
        except ConfigError as exc:  # named as the user named it (keyword or option)
            raise ConfigError(where("controller"), exc.problem, exc.fix) from None
        check_gains(self.controller, self.gains, naming, spec_of(_FIELDS["gains"]))
        if self.engine == "kernel" and self.controller_impl not in KERNEL_IMPLS:
            raise ConfigError(where("engine"), f"the C kernel cannot run the "
                              f"{self.controller_impl} implementation",
                              "use the python engine or auto")
        ratio = self.control_dt_s / self.physics_dt_s
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"control period {self.control_dt_s} s must be a whole multiple of "
                             f"the physics step {self.physics_dt_s} s")
        make_mission(self.mission, self.duration_s, where=where("mission"), course=self.course)
        if self.reference is not None:
            from drone.reference import split_address

            split_address(self.reference, where("reference"))
        if self.camera_hook is not None and not callable(self.camera_hook):
            raise ConfigError(where("camera_hook"), f"{self.camera_hook!r} is not callable",
                              "give a function of (t_s, rgb image)")
        if self.camera == "mujoco" and os.environ.get("MUJOCO_GL") not in GL_BACKENDS:
            raise ConfigError(where("camera"), "MuJoCo's renderer needs a headless OpenGL",
                              "set MUJOCO_GL=egl (or osmesa) before starting, or use the fast "
                              "camera")
        if self.mission == "line" and self.camera == "off":
            raise ConfigError(where("camera"), "the line mission flies by its camera",
                              "use --camera fast, mujoco or auto")
        if self.log_path is not None:
            output_file(self.log_path, where("log_path"))

    @property
    def use_kernel(self) -> bool:
        return self.engine == "kernel" or (self.engine == "auto"
                                           and self.controller_impl in KERNEL_IMPLS)


_FIELDS = {f.name: f for f in fields(FlightConfig)}


@dataclass
class FlightResult:
    summary: dict
    arrays: dict  # topic -> {"t_s": array, field: array, ...}
    events: list  # (t_s, text)

    @property
    def exit_status(self) -> ExitStatus:
        return ExitStatus(self.summary["exit_status"])


def fly(config: FlightConfig | None = None, *, progress: Callable[[float, float], None] | None = None,
        watch: Callable | None = None, **kwargs) -> FlightResult:
    """Fly one flight: `fly(controller="p", duration_s=10)` or `fly(FlightConfig(...))`.

    The keywords are FlightConfig's fields (see `help(drone.flight.FlightConfig)`); keywords
    given with a config replace its fields. `progress(sim_s, total_s)` is called once per
    simulated second; `watch(plant)` after each paced chunk (a viewer). Bad values raise a
    ConfigError naming the keyword before anything is
    built or written."""
    unknown = [k for k in kwargs if k not in _FIELDS]
    if unknown:
        raise ConfigError(unknown[0], "not a flight setting",
                          f"choose from {', '.join(_FIELDS)}")
    if config is not None and not isinstance(config, FlightConfig):
        raise ConfigError("config", f"{type(config).__name__} is not a FlightConfig",
                          "pass keywords or drone.flight.FlightConfig(...)")
    cfg = replace(config or FlightConfig(), **kwargs) if kwargs else (config or FlightConfig())
    cfg.validate()
    from drone.flight_setup import build_flight  # imports mujoco; kept out of `import drone`

    rig = build_flight(cfg)
    st = _LoopState(watch=watch)
    if hasattr(rig.mission, "events"):  # a live reference notes its changes with the loop's
        rig.mission.events = st.events
    try:
        kern = _prepare_kernel(cfg, rig) if cfg.use_kernel else None  # setup, before the clock
    except BaseException:
        rig.recorder.discard()  # nothing was flown: no log
        raise
    wall0 = time.perf_counter()
    try:
        if kern is not None:
            _kernel_loop(cfg, rig, st, progress, *kern)
        else:
            _python_loop(cfg, rig, st, progress)
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM (drone.errors.Interrupted)
        st.events.append((st.t + cfg.control_dt_s,
                          f"flight interrupted by {getattr(exc, 'name', 'SIGINT')}"))
        raise
    finally:
        dt = cfg.control_dt_s
        sim_time = st.k * dt if st.status is ExitStatus.COMPLETED else st.t + dt
        if hasattr(rig.mission, "close"):  # a live reference: disconnect
            rig.mission.close()
        st.log_events(rig.recorder)  # the last ones (the loop logs the others as they happen)
        events = st.events + st.fsw_events
        events.sort(key=lambda ev: ev[0])
        wall = time.perf_counter() - wall0
        if progress is not None:
            progress(rig.mission.duration_s, rig.mission.duration_s)
        log_path = rig.recorder.close()
    arrays = rig.recorder.arrays()
    summary = _summary(cfg, rig, st.status, sim_time, wall, arrays, st.phases, log_path)
    if rig.notice:
        summary["notice"] = rig.notice
    if rig.camera is not None:
        summary["camera"] = rig.camera_mode
        summary["camera_frames"] = rig.camera.frames
        summary["camera_ms_per_frame"] = (1e3 * rig.camera.render_s / rig.camera.frames
                                          if rig.camera.frames else math.nan)
    if hasattr(rig.mission, "summary"):
        summary.update(rig.mission.summary(arrays))
    return FlightResult(summary=summary, arrays=arrays, events=events)


def _signature() -> inspect.Signature:
    """fly's signature as help() shows it: `config`, then every FlightConfig field as a
    keyword-only parameter with its default (the field list lives in FlightConfig alone)."""
    P = inspect.Parameter
    params = [P("config", P.POSITIONAL_OR_KEYWORD, default=None, annotation="FlightConfig | None"),
              P("progress", P.KEYWORD_ONLY, default=None,
                annotation="Callable[[float, float], None] | None"),
              P("watch", P.KEYWORD_ONLY, default=None, annotation="Callable | None")]
    for f in fields(FlightConfig):
        default = f.default if f.default_factory is dataclasses.MISSING else f.default_factory()
        params.append(P(f.name, P.KEYWORD_ONLY, default=default, annotation=f.type))
    return inspect.Signature(params, return_annotation="FlightResult")


def _keywords_doc() -> str:
    """One line per keyword: its type and declared range (from FlightConfig's field specs)."""
    lines = ["", "", "    Keywords (checked against these declarations before a flight):"]
    for f in fields(FlightConfig):
        s = spec_of(f)
        line = f"      {f.name}: {f.type}"
        if s.lo is not None:
            line += f", in {s.range_text()}"
        if s.choices:
            line += f", one of {', '.join(map(str, s.choices))}"
        lines.append(line)
    return "\n".join(lines)


fly.__signature__ = _signature()
fly.__doc__ += _keywords_doc()


class _Pacer:
    """Holds the simulation at `pace` x real time (sleeps while it runs ahead of the clock)."""

    def __init__(self, pace: float | None) -> None:
        self.pace, self.t0 = pace, time.monotonic()

    def __call__(self, sim_s: float) -> None:
        if self.pace is not None:
            ahead = sim_s / self.pace - (time.monotonic() - self.t0)
            if ahead > 0.0:
                time.sleep(ahead)


PACED_CHUNK = 10  # kernel cycles per call when paced (50 ms of flight)


@dataclass
class _LoopState:
    status: ExitStatus = ExitStatus.COMPLETED
    k: int = 0  # cycles run (when completed) / index of the last cycle run
    t: float = 0.0  # start time of the last cycle run, s
    events: list = field(default_factory=list)  # (t_s, text) of the loop
    fsw_events: list = field(default_factory=list)  # (t_s, text) of the flight software
    phases: list = field(default_factory=list)  # (start time, mission phase)
    logged: list = field(default_factory=lambda: [0, 0])  # events of each list already logged
    watch: Callable | None = None  # called with the plant after each paced chunk (a viewer)

    def log_events(self, rec) -> None:
        """Hand the events not yet logged to the recorder, so its next flush writes them with
        the frames of the same cycles (a killed flight keeps both up to its last flush)."""
        for i, evs in enumerate((self.events, self.fsw_events)):
            for ev_t, text in evs[self.logged[i]:]:
                rec.event(ev_t, event_level(text), text)
            self.logged[i] = len(evs)


def _python_loop(cfg, rig, st: _LoopState, progress) -> None:
    """The reference loop: every cycle in Python."""
    plant, sensors, fsw, mission, rec = rig.plant, rig.sensors, rig.fsw, rig.mission, rig.recorder
    st.fsw_events = fsw.events
    dt = cfg.control_dt_s
    n_sub = int(round(dt / cfg.physics_dt_s))
    duration = mission.duration_s  # the mission fits its phases to cfg.duration_s
    n_steps = int(round(duration / dt))
    frame_obj = rec.frame(frame_topics(fsw))
    frame = frame_obj.write
    values = frame_getter(frame_sources(frame_obj.topics), fsw.internal_fields)
    truth = plant.truth()
    wind = rig.wind
    next_progress = 0
    phase = None
    phases = st.phases
    pace = _Pacer(cfg.pace) if cfg.pace else None
    cam = rig.camera
    if cam is not None:
        cam.pose_col = pose_col(frame_obj)
    for k in range(n_steps):
        if k >= int(round(mission.duration_s / dt)):  # a closed-loop mission ended early
            n_steps = k
            break
        if pace is not None and k % PACED_CHUNK == 0:
            pace(k * dt)
            if st.watch is not None:
                st.watch(plant)
        st.k = k
        st.t = t = k * dt
        readings = sensors.step(truth)
        sp = mission.setpoint(t)
        if sp.phase != phase:
            phase = sp.phase
            phases.append((t, phase))
        cmds = fsw.step(readings, sp)  # no ground truth: the flight software has its estimate
        c = cmds.as_tuple()
        armed = fsw.armed
        if wind is not None:
            w = [0.0, 0.0, 0.0]
            cycle.frd_to_world(FRD_SIGNS, wind.step(), w)  # as the kernel converts it
            plant.set_wind(*w)
            plant.set_turbulence(wind.turbulence)
        plant.set_commands(c, armed, dt)
        plant.advance(n_sub)
        # --- log what this cycle saw and did (time = the cycle's start): one frame ----------
        if len(fsw.events) > st.logged[1] or len(st.events) > st.logged[0]:
            st.log_events(rec)  # before the frame, whose write may flush
        vals = values(readings, fsw, c, truth)  # drone.log.topics.FRAME's sources
        frame(t, vals)
        if cam is not None and cam.due(k):  # the frame of this cycle's pose (60 Hz)
            pc = cam.pose_col - 1  # (the values have no time column)
            cam.shoot(t, vals[pc:pc + 3], vals[pc + 3:pc + 7])
        rig.after_step(t)
        # --- next state, health, supervisor ------------------------------------------------
        truth = plant.truth()
        why = plant.health()
        if why is not None:
            st.status = ExitStatus.SIM_DIVERGED
            st.events.append((t + dt, Event(f"simulator diverged: {why}", "error")))
            return
        if fsw.status is not None:
            st.status = fsw.status
            return
        if progress is not None and k >= next_progress:  # once per simulated second
            progress(t, duration)
            next_progress = k + 200
    st.k = n_steps


def _prepare_kernel(cfg, rig):
    """The flight software's kernel entry (traced, built or taken from the cache) and the
    kernel loaded with this rig."""
    from drone.kernel import Kernel
    from drone.kernel.entries import fsw_entry

    entry = fsw_entry(cfg, rig)
    rig.fsw_runs_in = "python callback" if entry.notice else "c"
    rig.notice = entry.notice
    topics = rig.recorder.topics
    sources = frame_sources([topics[n] for n in frame_topics(rig.fsw)])
    return entry, Kernel(rig.plant, rig.sensors, entry, sources,
                         cfg.control_dt_s, wind=rig.wind)


def _kernel_loop(cfg, rig, st: _LoopState, progress, entry, kern) -> None:
    """The same loop in C (`drone.kernel`), CHUNK cycles per call; Python feeds the chunk's
    setpoints and noise, writes its frames in one block and handles the events."""
    from drone import kernel as kernel_mod
    from drone.fsw.supervisor import TRIP_STATUSES
    from drone.kernel import layout

    CHUNK = PACED_CHUNK if cfg.pace else kernel_mod.CHUNK
    pace = _Pacer(cfg.pace)
    st.fsw_events = entry.events
    mission, rec = rig.mission, rig.recorder
    dt = cfg.control_dt_s
    duration = mission.duration_s
    n_steps = int(round(duration / dt))
    frame = rec.frame(frame_topics(rig.fsw))
    if frame.n + 1 != kern.row_len:
        raise AssertionError(f"kernel rows have {kern.row_len} values, the frame {frame.n + 1}")
    rows = np.empty((CHUNK, kern.row_len))
    cam = rig.camera
    if cam is not None:
        cam.pose_col = pose_col(frame)
    k = 0
    while k < n_steps:
        n_steps = min(n_steps, int(round(mission.duration_s / dt)))  # a closed-loop mission
        if k >= n_steps:  # ... may end early
            break
        n = min(CHUNK, n_steps - k)
        if cam is not None:  # end the chunk at the next frame: its setpoint from the next cycle
            n = min(n, cam.next_due(k) - k + 1)
        pace(k * dt)
        if st.watch is not None:
            st.watch(rig.plant)
        sp, chunk_phases = mission.setpoint_block(k, n, dt)
        kern.k.flags_changed = 0
        done, stop = kern.run(k, sp, rows[:n])
        st.phases.extend((t, p) for j, t, p in chunk_phases if j < done)
        st.k = k + done - 1
        st.t = st.k * dt
        if kern.k.flags_changed:
            entry.note_events(st.t, kern.readings, kern.outputs)
        st.log_events(rec)  # before the block, whose write may flush
        frame.write_block(rows[:done])
        if cam is not None:
            cam.shoot_rows(k, rows[:done])
        if stop == layout.STOP_NONFINITE:
            st.status = ExitStatus.SIM_DIVERGED
            st.events.append((st.t + dt, Event("simulator diverged: non-finite MuJoCo state at "
                                               f"t = {rig.plant.mj_data.time:.3f} s", "error")))
            return
        if stop == layout.STOP_WARNING:
            st.status = ExitStatus.SIM_DIVERGED
            st.events.append((st.t + dt, Event(f"simulator diverged: {rig.plant.warnings()}",
                                               "error")))
            return
        code = kern.k.flags[3]
        if code:
            st.status = TRIP_STATUSES[code]
            return
        if progress is not None and (k + done) // 200 != k // 200:  # once per simulated second
            progress(st.t, duration)
        k += done
    st.k = n_steps


def pose_col(frame) -> int:
    """The column of /truth/pose's x_m in a frame's rows (t_s first)."""
    names = [t.name for t in frame.topics]
    return 1 + sum(len(t.fields) for t in frame.topics[:names.index("/truth/pose")])


def frame_topics(fsw) -> tuple[str, ...]:
    """FRAME_TOPICS, without /control/internals for a controller that logs no terms."""
    return FRAME_TOPICS if fsw.internal_fields else FRAME_TOPICS[:-1]


HOVER_SETTLE_S = 3.0  # hover-phase figures start this long after the hover phase begins


def phase_windows(phases: list[tuple[float, str]], end_s: float, name: str):
    """[(start, end)] of every stretch of the named mission phase."""
    out = []
    for i, (t0, ph) in enumerate(phases):
        if ph == name:
            out.append((t0, phases[i + 1][0] if i + 1 < len(phases) else end_s))
    return out


def _xy_figures(arrays, phases, sim_time) -> dict:
    """Horizontal figures (m), the truth taken from the takeoff point as the estimate is:
    xy_estimate_error_max_m, the largest |estimate - truth| while armed; over the hover phases
    (from HOVER_SETTLE_S after each begins, as the other hover figures: not the takeoff or
    landing) flown in position mode on both x and y, xy_tracking_rms_m and xy_tracking_max_m,
    the RMS and the largest |truth - reference|, and xy_final_drift_m, that distance at the
    last such sample (NaN without any)."""
    tw, e, m = arrays["/truth/twist"], arrays["/estimate"], arrays["/setpoint/modes"]
    t = tw["t_s"]
    if not len(t):
        return {"xy_estimate_error_max_m": math.nan, "xy_tracking_rms_m": math.nan,
                "xy_tracking_max_m": math.nan, "xy_final_drift_m": math.nan}
    x, y = tw["x_m"] - tw["x_m"][0], tw["y_m"] - tw["y_m"][0]
    armed = arrays["/setpoint"]["armed"] > 0.5
    err = np.hypot(e["x_m"] - x, e["y_m"] - y)[armed]
    rows = np.zeros(len(t), dtype=bool)
    for t0, t1 in phase_windows(phases, sim_time, "hover"):
        rows |= (t >= t0 + HOVER_SETTLE_S) & (t < t1)
    rows &= (m["mode_x"] < 0.5) & (m["mode_y"] < 0.5)
    track = np.hypot(x - m["x_m"], y - m["y_m"])[rows]
    return {"xy_estimate_error_max_m": float(err.max()) if len(err) else math.nan,
            "xy_tracking_rms_m": rms(track),
            "xy_tracking_max_m": float(track.max()) if len(track) else math.nan,
            "xy_final_drift_m":
            float(track[-1]) if len(track) else math.nan}


def _summary(cfg, rig, status, sim_time, wall, arrays, phases, log_path) -> dict:
    tw = arrays["/truth/twist"]
    t = tw["t_s"]
    alt = tw["alt_m"]  # CoG height above the floor, as the missions' setpoints are
    roll, pitch = tw["roll_rad"], tw["pitch_rad"]
    tilt = np.arccos(np.clip(np.cos(roll) * np.cos(pitch), -1.0, 1.0))
    sp = arrays["/setpoint"]
    mot = arrays["/motors"]
    cmd_mean = (mot["cmd1"] + mot["cmd2"] + mot["cmd3"] + mot["cmd4"]) / 4.0
    sel = np.zeros(len(t), dtype=bool)
    for t0, t1 in phase_windows(phases, sim_time, "hover"):
        sel |= (t >= t0 + HOVER_SETTLE_S) & (t < t1)
    nan = math.nan
    summary = {
        "exit_status": status.value,
        "exit_reason": status.reason,
        "controller": controller_label(cfg.controller),
        "controller_impl": cfg.controller_impl,
        "engine": "kernel" if cfg.use_kernel else "python",
        # where the flight software's step ran: C (generated), or Python (the reference loop,
        # or called back from the kernel when the controller is not traceable)
        "fsw_runs_in": rig.fsw_runs_in,
        "mission": cfg.mission,
        "seed": cfg.seed,
        "sim_time_s": round(sim_time, 6),
        "wall_time_s": wall,
        "real_time_factor": sim_time / wall if wall > 0 else nan,
        "hover_command_mean": float(np.mean(cmd_mean[sel])) if sel.any() else nan,
        "altitude_rms_error_m": rms(alt[sel] - sp["alt_m"][sel]) if sel.any() else nan,
        "roll_std_rad": float(np.std(roll[sel])) if sel.any() else nan,
        "pitch_std_rad": float(np.std(pitch[sel])) if sel.any() else nan,
        "max_tilt_rad": float(np.max(tilt)) if len(tilt) else nan,
        "max_tilt_hover_rad": float(np.max(tilt[sel])) if sel.any() else nan,
        "max_altitude_m": float(np.max(alt)) if len(t) else nan,
        "max_drift_m": float(np.max(np.hypot(tw["x_m"] - tw["x_m"][0], tw["y_m"] - tw["y_m"][0])))
        if len(t) else nan,  # horizontal distance from the takeoff point
        "hover_window_s": float(np.count_nonzero(sel) * cfg.control_dt_s),
        **_xy_figures(arrays, phases, sim_time),
        "log_path": str(log_path) if log_path else None,
    }
    if cfg.controller_impl != "float":  # the traced firmware's IR: `drone firmware` prints it
        summary["ir_hash"] = rig.fsw.graph.hash()
    # The first altitude step of the mission, by MATLAB's stepinfo definitions.
    alt_steps = [s for s in rig.mission.steps if s[1] == "alt_m" and s[0] < sim_time]
    if alt_steps:
        t_step, _, y0, y1 = alt_steps[0]
        t_end = next((s[0] for s in rig.mission.steps if s[0] > t_step), sim_time)
        within = t < t_end
        info = stepinfo(t[within], alt[within], t_step, y0, y1)
        summary.update({f"step_{k}": v for k, v in info.items()})
    return summary
