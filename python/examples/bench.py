"""Runner steps per second from Python, beside the Rust figure, in one run.

    python python/examples/bench.py [--seconds 3] [--envs 16] [--json]

The policy is the Rust bench's (`benches/runner.rs`): random excitations, each muscle redrawn
with probability 0.2 per step, difficulty 2, episodes reset as they end. Measured: the Rust
loop over the same action rows (`rust_steps_per_second`), `RunnerEnv` stepped from Python, the
same through `gymnasium.make` (its checker and order wrappers), and `RunnerVectorEnv` on one
thread and on every core. Each figure, and each ratio (taken within one pass, so that both
sides meet the same machine), is the median of `--repeats` passes.
"""

import argparse
import json
import os
import statistics
import time

import gymnasium as gym
import numpy as np

import musclepat


def bench_actions(steps, n=1, seed=7):
    """`steps x n x 18` excitations: each entry redrawn with probability 0.2 per step."""
    rng = np.random.default_rng(seed)
    out = np.empty((steps, n, 18), np.float32)
    a = np.full((n, 18), 0.5, np.float32)
    for t in range(steps):
        redraw = rng.random((n, 18)) < 0.2
        a = np.where(redraw, rng.random((n, 18), dtype=np.float32), a)
        out[t] = a
    return out


def single(env, actions):
    env.reset(seed=7)
    t = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return len(actions) / (time.perf_counter() - t)


def vector(envs, actions):
    envs.reset(seed=7)
    t = time.perf_counter()
    for a in actions:
        envs.step(a)
    return actions.shape[0] * actions.shape[1] / (time.perf_counter() - t)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=2.0, help="about this long per pass")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--envs", type=int, default=16, help="envs in the vector env")
    p.add_argument("--json", action="store_true", help="one JSON object per measurement")
    args = p.parse_args()
    cores = os.cpu_count() or 1
    cfg = musclepat.runner_config(difficulty=2)
    steps = int(args.seconds * 50_000)
    flat = bench_actions(steps)[:, 0]
    batched = bench_actions(max(steps // args.envs, 1), args.envs, seed=8)

    # One pass measures everything in turn, so each ratio compares figures taken moments
    # apart (a VM's second core comes and goes); the medians are over passes.
    passes = []
    for _ in range(args.repeats):
        passes.append(
            {
                "rust": musclepat.rust_steps_per_second(flat, cfg, 7),
                "py": single(musclepat.RunnerEnv(difficulty=2), flat),
                "made": single(gym.make("musclepat/Runner-v0", difficulty=2), flat),
                "vec1": vector(musclepat.RunnerVectorEnv(args.envs, difficulty=2, threads=1), batched),
                "vecn": vector(musclepat.RunnerVectorEnv(args.envs, difficulty=2, threads=cores), batched),
            }
        )

    def median(f):
        return statistics.median(f(p) for p in passes)

    rust, py, made = median(lambda p: p["rust"]), median(lambda p: p["py"]), median(lambda p: p["made"])
    vec1, vecn = median(lambda p: p["vec1"]), median(lambda p: p["vecn"])
    rows = [
        ("rust_loop", rust, "steps/s", None, None),
        ("python_runner_env", py, "steps/s", "python / rust", median(lambda p: p["py"] / p["rust"])),
        ("python_gym_make", made, "steps/s", "python / rust", median(lambda p: p["made"] / p["rust"])),
        (f"python_vector_{args.envs}envs_1thread", vec1, "steps/s", "vector / single env", median(lambda p: p["vec1"] / p["py"])),
        (f"python_vector_{args.envs}envs_{cores}threads", vecn, "steps/s", "vector / single env", median(lambda p: p["vecn"] / p["py"])),
    ]
    targets = {"python_runner_env": 0.5, f"python_vector_{args.envs}envs_{cores}threads": 1.6}
    for name, value, unit, against, ratio in rows:
        if args.json:
            obj = {"name": name, "value": round(value, 1), "unit": unit}
            if ratio is not None:
                obj.update({"ratio": round(ratio, 3), "ratio_of": against})
            if name in targets:
                obj["target_ratio"] = targets[name]
            print(json.dumps(obj))
        else:
            extra = f"  ({ratio:.2f}x, {against}" + (f"; target {targets[name]}x)" if name in targets else ")") if ratio else ""
            print(f"{name:<32} {value:>9.0f} {unit}{extra}")


if __name__ == "__main__":
    main()
