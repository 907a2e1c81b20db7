"""The dm_control environment: `drone.envs.load("hover" | "goto" | "track", action=...)`.

A `dm_control.rl.control.Task` per task over a `control.Physics` that is the `drone fly` rig
stepped through the C kernel (`drone.envs.sim.DroneSim`), in a `control.Environment` whose
time steps carry `info` (why the episode ended). See drone/envs/__init__.py for the
observations, actions and rewards.
"""

from __future__ import annotations

import math

import numpy as np

from drone.envs.sim import (ACTIONS, ESTIMATE_UNITS, SENSOR_FIELDS, TRUTH_FIELDS, DroneSim)
from drone.errors import ConfigError
from drone.extras import require

_control = require("dm_control.rl.control", "drone.envs", "the dm_control environment")
dm_env = require("dm_env", "drone.envs", "the dm_control environment")
from dm_env import specs  # noqa: E402

DISTANCE_SCALE_M = 0.25  # the reward halves at this distance from the target
TILT_LIMIT_RAD = math.radians(60.0)  # as the supervisor's tumble rule (for the reward only)


class TimeStep(dm_env.TimeStep):
    """dm_env's TimeStep with `info`: {"termination": ExitStatus value or "time_limit",
    "reason": text} on the last step of an episode, {} before."""


class DronePhysics(_control.Physics):
    """dm_control's Physics over one `DroneSim`: `step()` runs one 5 ms control cycle (the
    physics' 1 ms MuJoCo steps run inside the C kernel)."""

    def __init__(self, sim: DroneSim) -> None:
        self.sim = sim

    def step(self, n_sub_steps: int = 1) -> None:
        self.sim.advance(n_sub_steps)

    def time(self) -> float:
        return self.sim.time_s

    def timestep(self) -> float:
        return self.sim.dt_s

    def reset(self) -> None:
        pass

    def after_reset(self) -> None:
        pass


class DroneTask(_control.Task):
    """The shared part: episodes, observations, action, termination. `target(t_s)`: where the
    drone should be (x, y from the takeoff point, altitude above the floor; m)."""

    name = ""
    TIME_LIMIT_S = 10.0

    def __init__(self, action: str = "position", privileged: bool = False, random=None) -> None:
        self.action_kind = ACTIONS[action]
        self.privileged = bool(privileged)
        self.random = (random if isinstance(random, np.random.RandomState)
                       else np.random.RandomState(random))
        self._target = np.array([0.0, 0.0, 1.1])

    # episodes
    def initialize_episode(self, physics: DronePhysics) -> None:
        physics.sim.start(int(self.random.randint(0, 2**31 - 1)))
        self.start_target(physics)

    def start_target(self, physics) -> None:  # the task's random draws, after the vehicle's
        pass

    def target(self, t_s: float) -> np.ndarray:
        return self._target

    # action
    def action_spec(self, physics) -> specs.BoundedArray:
        a = self.action_kind
        return specs.BoundedArray((len(a.fields),), np.float64, a.lo, a.hi,
                                  name=",".join(a.names))

    def before_step(self, action, physics) -> None:
        physics.sim.set_action(action)

    # observations
    def observation_fields(self, physics) -> dict[str, tuple[tuple[str, str], ...]]:
        """Per observation, its fields (name, SI unit) in order."""
        sim = physics.sim
        out = {"sensors": SENSOR_FIELDS,
               "estimate": tuple((f, ESTIMATE_UNITS[f]) for f in sim.estimate_fields),
               "target": (("x_m", "m"), ("y_m", "m"), ("alt_m", "m"))}
        if self.privileged:
            out["truth"] = TRUTH_FIELDS
        return out

    def observation_spec(self, physics) -> dict:
        return {k: specs.Array((len(v),), np.float64, name=k)
                for k, v in self.observation_fields(physics).items()}

    def get_observation(self, physics) -> dict:
        sim = physics.sim
        obs = {"sensors": sim.sensors(), "estimate": sim.estimate(),
               "target": np.array(self.target(sim.time_s), dtype=np.float64)}
        if self.privileged:
            obs["truth"] = sim.truth()
        return obs

    # reward and termination
    def get_reward(self, physics) -> float:
        """1 / (1 + (d / 0.25 m)^2), d the true CoG distance to the target (1 on it, 0.5 at
        25 cm), times 0 once the supervisor has cut the motors or the simulation diverged."""
        sim = physics.sim
        if sim.status is not None:
            return 0.0
        t = sim._truth  # kernel truth: x, y (world), alt
        d2 = ((t[1] - sim.origin[0] - self.target(sim.time_s)[0]) ** 2
              + (t[2] - sim.origin[1] - self.target(sim.time_s)[1]) ** 2
              + (t[3] - self.target(sim.time_s)[2]) ** 2)
        return 1.0 / (1.0 + d2 / DISTANCE_SCALE_M ** 2)

    def get_termination(self, physics):
        """0.0 (discount) when the supervisor cut the motors or the simulation diverged."""
        return 0.0 if physics.sim.status is not None else None


class Hover(DroneTask):
    """Hold the takeoff point at 1.1 m (where the takeoff left the drone) for 10 s."""

    name = "hover"
    TIME_LIMIT_S = 10.0


class Goto(DroneTask):
    """Fly to a random waypoint (x, y uniform in +-1.5 m, altitude in [0.6, 1.8] m) within 8 s."""

    name = "goto"
    TIME_LIMIT_S = 8.0
    XY_M, ALT_M = 1.5, (0.6, 1.8)

    def start_target(self, physics) -> None:
        r = self.random
        self._target = np.array([r.uniform(-self.XY_M, self.XY_M),
                                 r.uniform(-self.XY_M, self.XY_M), r.uniform(*self.ALT_M)])


class Track(DroneTask):
    """Follow a reference path for 12 s: a horizontal figure eight through the takeoff point
    (0.8 m by 0.4 m, 8 s a lap) at 1.1 m, starting at a random phase."""

    name = "track"
    TIME_LIMIT_S = 12.0
    AX_M, AY_M, PERIOD_S, ALT_M = 0.8, 0.4, 8.0, 1.1

    def start_target(self, physics) -> None:
        self.phase = float(self.random.uniform(0.0, 2.0 * math.pi))
        self._cache_t = None

    def target(self, t_s: float) -> np.ndarray:
        if t_s != self._cache_t:
            w = 2.0 * math.pi / self.PERIOD_S
            a = w * t_s + self.phase
            self._cache = np.array([self.AX_M * (math.sin(a) - math.sin(self.phase)),
                                    self.AY_M * (math.sin(2 * a) - math.sin(2 * self.phase)),
                                    self.ALT_M])
            self._cache_t = t_s
        return self._cache


TASKS = {t.name: t for t in (Hover, Goto, Track)}


class Environment(_control.Environment):
    """control.Environment whose time steps carry `info` (see `TimeStep`)."""

    def reset(self) -> TimeStep:
        ts = TimeStep(*super().reset())
        ts.info = {}
        return ts

    def step(self, action) -> TimeStep:
        if self._reset_next_step:
            return self.reset()
        ts = TimeStep(*super().step(action))
        sim = self._physics.sim
        if ts.step_type is dm_env.StepType.LAST:
            if sim.status is not None:
                ts.info = {"termination": sim.status.value, "reason": sim.status.reason}
            else:
                ts.info = {"termination": "time_limit", "reason": "the task's time limit"}
        else:
            ts.info = {}
        return ts

    def close(self) -> None:
        self._physics.sim.close_episode()


def load(task: str = "hover", action: str = "position", *, seed=None, privileged: bool = False,
         record=None, time_limit_s: float | None = None, **flight) -> Environment:
    """A dm_control environment: `task` hover | goto | track, `action` position | velocity |
    attitude | motors (drone.envs.sim.ACTIONS), `seed` (an int or a RandomState: the episodes'
    vehicles, gusts and targets), `privileged` adds the `truth` observation, `record` an MCAP
    path, `time_limit_s` replaces the task's; further keywords are `drone.flight.FlightConfig`
    fields (wind_sigma_m_s, model_params, gains, controller, ...)."""
    if task not in TASKS:
        raise ConfigError("task", f"unknown task {task!r}", f"choose one of {', '.join(TASKS)}")
    sim = DroneSim(action, flight, record=record)
    t = TASKS[task](action, privileged=privileged, random=seed)
    limit = t.TIME_LIMIT_S if time_limit_s is None else float(time_limit_s)
    return Environment(DronePhysics(sim), t, time_limit=limit, n_sub_steps=1)
