"""Train a Stable-Baselines3 agent on the runner for a few minutes, then count its muscle
patterns into a library the Rust CLI reads.

    pip install ./python stable-baselines3
    python python/examples/sb3_harvest.py --algo sac --minutes 5 --out libs/sb3-sac.json
    musclepat patterns stats libs/sb3-sac.json
    musclepat patterns show libs/sb3-sac.json --top 8

SAC's tanh-squashed actor is the continuous actor-critic closest to the paper's DDPG; PPO
(`--algo ppo`, 4 envs) takes more steps in the same time. A few minutes do not teach a gait:
the point is the path from any agent to a pattern library.
"""

import argparse
import json
import pathlib
import time

import numpy as np
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

import musclepat


class StopAfter(BaseCallback):
    """Stop training after `seconds` of wall-clock time."""

    def __init__(self, seconds):
        super().__init__()
        self.deadline = time.monotonic() + seconds

    def _on_step(self):
        return time.monotonic() < self.deadline


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algo", choices=["sac", "ppo"], default="sac")
    p.add_argument("--minutes", type=float, default=5.0, help="training time")
    p.add_argument("--difficulty", type=int, default=0)
    p.add_argument("--episodes", type=int, default=5, help="evaluation episodes harvested")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="libs/sb3.json", help="library file written")
    args = p.parse_args()

    kwargs = {"difficulty": args.difficulty}
    if args.algo == "sac":
        env = make_vec_env(musclepat.RunnerEnv, n_envs=1, seed=args.seed, env_kwargs=kwargs)
        model = SAC("MlpPolicy", env, learning_starts=2_000, seed=args.seed, verbose=0)
    else:
        env = make_vec_env(musclepat.RunnerEnv, n_envs=4, seed=args.seed, env_kwargs=kwargs)
        model = PPO("MlpPolicy", env, n_steps=512, batch_size=256, seed=args.seed, verbose=0)
    start = time.monotonic()
    model.learn(total_timesteps=10**9, callback=StopAfter(60 * args.minutes))
    trained = model.num_timesteps

    lib = musclepat.harvest_policy(
        model,
        env=musclepat.RunnerEnv(**kwargs),
        episodes=args.episodes,
        seed=10_000 + args.seed,
        source=f"sb3:{args.algo}:seed{args.seed}",
    )
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    lib.save(str(out))
    stats = lib.stats()
    distances = []
    for ep in range(args.episodes):
        e = musclepat.RunnerEnv(**kwargs)
        obs, _ = e.reset(seed=10_000 + args.seed + ep)
        done = False
        while not done:
            obs, _, terminated, truncated, info = e.step(model.predict(obs, deterministic=True)[0])
            done = terminated or truncated
        distances.append(info["distance"])
    print(
        json.dumps(
            {
                "algo": args.algo,
                "timesteps": trained,
                "train_seconds": round(time.monotonic() - start, 1),
                "mean_distance_m": round(float(np.mean(distances)), 3),
                "library": str(out),
                "steps_counted": lib.total_steps,
                "unique": stats["unique"],
                "top8_share": round(stats["top8_share"], 3),
                "saturation": stats["saturation"],
            }
        )
    )


if __name__ == "__main__":
    main()
