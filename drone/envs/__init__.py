"""Environments for learning and tuning over the Rolling Spider model.

    import drone.envs
    env = drone.envs.load("hover")            # dm_control (dm_env API)
    import gymnasium; gym_env = gymnasium.make("drone/Hover-v0")   # after `import drone.envs`

The plant is the one `drone fly` flies (`drone.flight_setup.build_flight`: thrust table, motor
lag, battery, ground effect, drag, gusts, sensors as the firmware reports them, estimator,
supervisor), stepped one 5 ms control cycle per step through the C kernel. Tasks, actions,
observations and rewards: README ("Environments"). The modules:
  * `drone.envs.sim`: one drone stepped by an agent, the actions and observation fields (no
    dm_control / Gymnasium needed); `override.c`: the motor-command action;
  * `drone.envs.tasks`: the tasks' targets, time limits and the reward;
  * `drone.envs.rates`: the flight software's controller for the thrust_rates action;
  * `drone.envs.dm`: the dm_control tasks and `load()`;
  * `drone.envs.gym`: the Gymnasium environments (registered on import);
  * `drone.envs.batch`: N drones per call in one C loop (`batch.c`).
"""

from __future__ import annotations

from drone.envs.sim import ACTIONS  # noqa: F401

TASKS = ("hover", "goto", "track")


def load(task: str = "hover", action: str = "position", **kwargs):
    """drone.envs.dm.load (dm_control); see its help."""
    from drone.envs import dm

    return dm.load(task, action, **kwargs)


def __getattr__(name):  # `drone.envs.gym` / `drone.envs.dm` on first use
    if name in ("gym", "dm"):
        import importlib

        return importlib.import_module(f"drone.envs.{name}")
    raise AttributeError(name)


try:  # registering the Gymnasium ids costs nothing when gymnasium is there
    import gymnasium as _gymnasium  # noqa: F401
except ImportError:  # pragma: no cover - without the envs extra
    pass
else:
    from drone.envs import gym as _gym  # noqa: F401
