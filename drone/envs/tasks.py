"""The tasks' targets and the reward, declared once for the dm_control tasks (`drone.envs.dm`)
and the batched environment (`drone.envs.batch`). Plain numpy: a target function takes a time
(s, since handover) and the episode's parameters, scalars or arrays alike.

  * hover: hold the takeoff point at 1.1 m for 10 s;
  * goto: fly to a random waypoint (x, y uniform in +-1.5 m from the takeoff point, altitude
    uniform in [0.6, 1.8] m) within 8 s;
  * track: follow a horizontal figure eight through the handover point (0.8 m by 0.4 m, 8 s a
    lap) at 1.1 m for 12 s, from a random phase.
Reward per 5 ms step: 1 / (1 + (d / 0.25 m)^2), d the true distance of the CoG from the target
(1 on it, 0.5 at 25 cm); 0 on the step the supervisor cuts the motors or the simulation
diverges (the episode then ends with discount 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drone.missions import HOVER_ALT_M  # m, where the takeoff leaves the drone

DISTANCE_SCALE_M = 0.25  # the reward halves at this distance from the target


def reward(d2):
    """The step's reward for a squared distance d2 (m^2) to the target; arrays alike."""
    return 1.0 / (1.0 + d2 / DISTANCE_SCALE_M ** 2)


@dataclass(frozen=True)
class TaskDef:
    name: str
    time_limit_s: float
    moving = False  # the target moves with time (else it is computed once per episode)

    def draw(self, rng, n: int | None = None) -> np.ndarray:
        """The episode's parameters (one row per drone when n is given)."""
        return np.zeros((0,) if n is None else (n, 0))

    def target(self, t_s, params) -> np.ndarray:
        """(x, y, alt) in m: shape (3,), or (n, 3) for parameter rows."""
        shape = np.shape(params)[:-1]
        return np.broadcast_to(np.array([0.0, 0.0, HOVER_ALT_M]), shape + (3,)).copy()


class Goto(TaskDef):
    XY_M, ALT_M = 1.5, (0.6, 1.8)

    def draw(self, rng, n=None):
        size = (3,) if n is None else (n, 3)
        u = rng.uniform(0.0, 1.0, size)
        lo = np.array([-self.XY_M, -self.XY_M, self.ALT_M[0]])
        hi = np.array([self.XY_M, self.XY_M, self.ALT_M[1]])
        return lo + (hi - lo) * u

    def target(self, t_s, params):
        return np.array(params, dtype=np.float64)


class Track(TaskDef):
    moving = True
    AX_M, AY_M, PERIOD_S = 0.8, 0.4, 8.0

    def draw(self, rng, n=None):
        return rng.uniform(0.0, 2.0 * math.pi, (1,) if n is None else (n, 1))

    def target(self, t_s, params):
        ph = np.asarray(params, dtype=np.float64)[..., 0]
        a = 2.0 * math.pi / self.PERIOD_S * np.asarray(t_s) + ph
        x = self.AX_M * (np.sin(a) - np.sin(ph))
        y = self.AY_M * (np.sin(2.0 * a) - np.sin(2.0 * ph))
        return np.stack([x, y, np.full_like(x, HOVER_ALT_M)], axis=-1)


TASKS = {t.name: t for t in (TaskDef("hover", 10.0), Goto("goto", 8.0), Track("track", 12.0))}
