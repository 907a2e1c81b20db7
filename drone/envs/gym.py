"""Gymnasium environments over the dm_control ones: `drone/Hover-v0`, `drone/Goto-v0`,
`drone/Track-v0` (each with `action=` position | velocity | attitude | motors).

Observations: one float32 Box, the dm_control observations concatenated in their order
(`env.unwrapped.observation_names` names every element, `observation_units` its unit).
`terminated`: the supervisor cut the motors or the simulation diverged (`info["termination"]`
says which); `truncated`: the task's time limit. Seeding as Gymnasium specifies: `reset(seed=s)`
seeds `np_random`, from which each episode draws its vehicle, gusts and target; the same seed
gives the same episode.
"""

from __future__ import annotations

import numpy as np

from drone.extras import require

gymnasium = require("gymnasium", "drone.envs.gym", "the Gymnasium environments")
from gymnasium import spaces  # noqa: E402

from drone.envs import dm  # noqa: E402

IDS = {"hover": "drone/Hover-v0", "goto": "drone/Goto-v0", "track": "drone/Track-v0"}


class DroneEnv(gymnasium.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 200}  # a frame per 5 ms step

    def __init__(self, task: str = "hover", action: str = "position",
                 render_mode: str | None = None, record=None, privileged: bool = False,
                 time_limit_s: float | None = None, width: int = 320, height: int = 240,
                 **flight) -> None:
        from drone.errors import ConfigError

        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ConfigError("render_mode", f"{render_mode!r} is not supported",
                              "use None or 'rgb_array'")
        self.render_mode = render_mode
        self.dm = dm.load(task, action, seed=0, privileged=privileged, record=record,
                          time_limit_s=time_limit_s, **flight)
        self.task_name = task
        a = self.dm.action_spec()
        self.action_space = spaces.Box(a.minimum.astype(np.float32),
                                       a.maximum.astype(np.float32), dtype=np.float32)
        self._keys = list(self.dm.observation_spec())
        n = sum(self.dm.observation_spec()[k].shape[0] for k in self._keys)
        self.observation_space = spaces.Box(-np.inf, np.inf, (n,), dtype=np.float32)
        self._size = (width, height)
        self._renderer = None
        f = self.dm.task.observation_fields(self.dm.physics)
        self.observation_names = tuple(f"{k}.{n}" for k in self._keys for n, _ in f[k])
        self.observation_units = tuple(u for k in self._keys for _, u in f[k])

    def _flat(self, obs: dict) -> np.ndarray:
        return np.concatenate([obs[k] for k in self._keys]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.dm.task.random = np.random.RandomState(int(self.np_random.integers(0, 2**32)))
        ts = self.dm.reset()
        return self._flat(ts.observation), {}

    def step(self, action):
        ts = self.dm.step(np.asarray(action, dtype=np.float64))
        info = dict(ts.info)
        terminated = ts.last() and info.get("termination") != "time_limit"
        truncated = ts.last() and not terminated
        reward = 0.0 if ts.reward is None else float(ts.reward)  # (a step after the end resets)
        return self._flat(ts.observation), reward, terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        import mujoco

        plant = self.dm.physics.sim.rig.plant
        if self._renderer is None:
            w, h = self._size
            try:
                self._renderer = mujoco.Renderer(plant.mj_model, height=h, width=w)
            except mujoco.FatalError as exc:
                from drone.errors import ConfigError

                raise ConfigError("render_mode='rgb_array'", f"no OpenGL context ({exc})",
                                  "headless: set MUJOCO_GL=egl before Python starts; or "
                                  "render_mode=None") from None
            self._camera = mujoco.MjvCamera()
            self._camera.distance, self._camera.elevation, self._camera.azimuth = 1.2, -20, 135
        if self._renderer.model is not plant.mj_model:  # a new episode, a new rig
            self._renderer.close()
            self._renderer = None
            return self.render()
        self._camera.lookat[:] = plant.mj_data.qpos[:3]
        self._renderer.update_scene(plant.mj_data, self._camera)
        return self._renderer.render()

    def close(self) -> None:
        self.dm.close()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class BatchedVectorEnv(gymnasium.vector.VectorEnv):
    """`drone.envs.batch.BatchedEnv` as a Gymnasium vector env (next-step autoreset):
    `gymnasium.make_vec("drone/Hover-v0", num_envs=64)` steps all of them in one C loop.
    Observations and actions as the single env's, one float32 row per drone."""

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, task: str = "hover", action: str = "position",
                 privileged: bool = False, time_limit_s: float | None = None,
                 render_mode: str | None = None, **flight) -> None:
        from gymnasium.vector.utils import batch_space

        from drone.envs.batch import BatchedEnv
        from drone.errors import ConfigError

        if render_mode is not None:
            raise ConfigError("render_mode", "the batched env does not render",
                              "render a single env (gymnasium.make)")
        self.batch = BatchedEnv(task, n=num_envs, action=action, privileged=privileged,
                                time_limit_s=time_limit_s, **flight)
        self.num_envs = num_envs
        b = self.batch
        self.single_action_space = spaces.Box(b.action_low.astype(np.float32),
                                              b.action_high.astype(np.float32), dtype=np.float32)
        self.single_observation_space = spaces.Box(-np.inf, np.inf,
                                                   (len(b.observation_names),), np.float32)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.observation_names, self.observation_units = b.observation_names, b.observation_units

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        # seed None: the batch's generator goes on (fresh entropy before any seed)
        return self.batch.reset(seed=seed).astype(np.float32), {}

    def step(self, actions):
        obs, r, term, trunc, info = self.batch.step(np.asarray(actions, dtype=np.float64))
        why = np.array(info["termination"], dtype=object)
        info = {"termination": why, "_termination": why != None}  # noqa: E711 (elementwise)
        return obs.astype(np.float32), r, term, trunc, info

    def close_extras(self, **kwargs) -> None:
        self.batch.close()


def register_envs() -> None:
    """Register drone/Hover-v0, drone/Goto-v0, drone/Track-v0 (the `gymnasium.envs` entry
    point in pyproject.toml names this function)."""
    from gymnasium.envs.registration import register, registry

    for task, env_id in IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point="drone.envs.gym:DroneEnv", kwargs={"task": task},
                     vector_entry_point="drone.envs.gym:BatchedVectorEnv",
                     max_episode_steps=None)


register_envs()
