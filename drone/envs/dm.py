"""The dm_control environment: `drone.envs.load("hover" | "goto" | "track", action=...)`.

A `dm_control.rl.control.Task` per task over a `control.Physics` that is the `drone fly` rig
stepped through the C kernel (`drone.envs.sim.DroneSim`), in a `control.Environment` whose
time steps carry `info` (why the episode ended). Tasks, actions, observations, rewards: the
README's "Environments for learning and tuning", drone.envs.tasks and drone.envs.sim.
"""

from __future__ import annotations

import numpy as np

from drone.envs.sim import (ACTIONS, ESTIMATE_UNITS, SENSOR_FIELDS, TRUTH_FIELDS, DroneSim)
from drone.errors import ConfigError
from drone.extras import require

_control = require("dm_control.rl.control", "drone.envs", "the dm_control environment")
dm_env = require("dm_env", "drone.envs", "the dm_control environment")
from dm_env import specs  # noqa: E402

from drone.envs.tasks import TASKS as TASK_DEFS  # noqa: E402
from drone.envs.tasks import reward as distance_reward  # noqa: E402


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
    """One task of drone.envs.tasks (targets, reward) over a DronePhysics: episodes,
    observations, the action, termination."""

    def __init__(self, task: str, action: str = "position", privileged: bool = False,
                 random=None) -> None:
        self.name = task
        self.definition = TASK_DEFS[task]
        self.action_kind = ACTIONS[action]
        self.privileged = bool(privileged)
        self.random = (random if isinstance(random, np.random.RandomState)
                       else np.random.RandomState(random))
        self.params = self.definition.draw(self.random)
        self._target_t = None

    # episodes: the vehicle's seed, then the task's draws
    def initialize_episode(self, physics: DronePhysics) -> None:
        physics.sim.start(int(self.random.randint(0, 2**31 - 1)))
        self.params = self.definition.draw(self.random)
        self._target_t = None

    def target(self, t_s: float) -> np.ndarray:
        """Where the drone should be at episode time t_s: x, y from the takeoff point,
        altitude above the floor (m)."""
        if t_s != self._target_t and (self.definition.moving or self._target_t is None):
            self._target = self.definition.target(t_s, self.params)
            self._target_t = t_s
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
               "target": self.target(sim.time_s).copy()}
        if self.privileged:
            obs["truth"] = sim.truth()
        return obs

    # reward and termination (drone.envs.tasks)
    def get_reward(self, physics) -> float:
        sim = physics.sim
        if sim.status is not None:
            return 0.0
        d = sim.truth()[:3] - self.target(sim.time_s)
        return float(distance_reward(d @ d))

    def get_termination(self, physics):
        """0.0 (discount) when the supervisor cut the motors or the simulation diverged."""
        return 0.0 if physics.sim.status is not None else None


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
    if task not in TASK_DEFS:
        raise ConfigError("task", f"unknown task {task!r}",
                          f"choose one of {', '.join(TASK_DEFS)}")
    sim = DroneSim(action, flight, record=record)
    t = DroneTask(task, action, privileged=privileged, random=seed)
    limit = t.definition.time_limit_s if time_limit_s is None else float(time_limit_s)
    return Environment(DronePhysics(sim), t, time_limit=limit, n_sub_steps=1)
