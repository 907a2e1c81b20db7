"""Plugging `drone/Hover-v0` into a standard RL library: Stable-Baselines3's PPO.

Not run in CI: Stable-Baselines3 needs PyTorch, which the project does not depend on.

    pip install "drone[envs]" stable-baselines3       # brings torch (CPU is enough)
    python examples/sb3_hover.py --steps 200000       # ~15 min on two cores
    python examples/sb3_hover.py --steps 200000 --action attitude --task goto

Notes for other libraries (the env is a plain `gymnasium.Env`):
  * `import drone.envs` registers the ids (drone/Hover-v0, drone/Goto-v0, drone/Track-v0);
    keyword arguments of `gymnasium.make` choose the action (position | velocity | attitude |
    motors), `privileged=True` adds the simulator's truth to the observation, and any
    `drone.flight.FlightConfig` field (wind_sigma_m_s, model_params, plant_options, gains...)
    sets up the plant;
  * the observation is one float32 vector: `env.unwrapped.observation_names` names every
    element (sensors.*, estimate.*, target.*, truth.*) and `observation_units` its SI unit.
    Pressure (~1e5 Pa) dwarfs the rest: normalise (SB3's VecNormalize, below);
  * the action Box is in SI units (its bounds: `env.action_space`); PPO's Gaussian policy
    prefers [-1, 1], so the wrapper below rescales;
  * `terminated` is the supervisor's cut (`info["termination"]` names the rule), `truncated`
    the time limit: bootstrap on truncation only;
  * for many environments in one process use `gymnasium.vector.SyncVectorEnv` (or SB3's
    `make_vec_env`); each reset builds a new vehicle (about 0.1 s).
"""

from __future__ import annotations

import argparse
import sys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--task", default="hover", choices=("hover", "goto", "track"))
    ap.add_argument("--action", default="position",
                    choices=("position", "velocity", "attitude", "motors"))
    ap.add_argument("--out", default="logs/ppo_hover")
    args = ap.parse_args(argv)
    try:
        from stable_baselines3 import PPO
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import VecNormalize
    except ImportError:
        print("sb3_hover: error: needs stable-baselines3 (pip install stable-baselines3)",
              file=sys.stderr)
        return 2
    import gymnasium
    from gymnasium.wrappers import RescaleAction

    import drone.envs  # noqa: F401  (registers the ids)

    env_id = {"hover": "drone/Hover-v0", "goto": "drone/Goto-v0", "track": "drone/Track-v0"}
    venv = make_vec_env(lambda: RescaleAction(gymnasium.make(env_id[args.task],
                                                             action=args.action,
                                                             wind_sigma_m_s=0.3), -1.0, 1.0),
                        n_envs=2, seed=0)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=True)
    model = PPO("MlpPolicy", venv, n_steps=1024, batch_size=256, verbose=1, seed=0)
    model.learn(total_timesteps=args.steps)
    model.save(args.out)
    venv.save(args.out + "_vecnormalize.pkl")
    print(f"saved {args.out}.zip")
    return 0


if __name__ == "__main__":
    sys.exit(main())
