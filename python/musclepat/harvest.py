"""Counting the patterns of any agent: from arrays of excitations, or by running a policy."""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from ._core import PatternLibrary
from .env import RunnerEnv


def harvest_actions(
    actions,
    threshold: float = 0.5,
    source: str = "actions",
    library: PatternLibrary | None = None,
    episode: int = 0,
) -> PatternLibrary:
    """Count each row of `actions` (`steps x 18` excitations in [0, 1]) as one step of
    `source`'s episode `episode`, into `library` (a new one at `threshold` by default)."""
    a = np.ascontiguousarray(actions, dtype=np.float32)
    if a.ndim != 2:
        raise ValueError(f"actions: {a.ndim} dimensions, expected 2 (steps x muscles)")
    lib = library if library is not None else PatternLibrary(threshold=threshold, width=a.shape[1])
    if source not in lib.sources:
        lib.add_source(source, "actions")
    lib.record(source, a, episode)
    return lib


def _act(policy: Any) -> Callable[[np.ndarray], np.ndarray]:
    if hasattr(policy, "predict"):  # a Stable-Baselines3 model: its deterministic action
        return lambda obs: policy.predict(obs, deterministic=True)[0]
    if callable(policy):
        return policy
    raise TypeError("policy: expected a callable obs -> action or an object with predict()")


def harvest_policy(
    policy: Any,
    env: RunnerEnv | None = None,
    episodes: int = 1,
    seed: int = 0,
    threshold: float = 0.5,
    source: str = "policy",
    library: PatternLibrary | None = None,
) -> PatternLibrary:
    """Run `policy` (a callable `obs -> action`, or an SB3 model) for `episodes` episodes on
    `env` (a difficulty-0 `RunnerEnv` by default), seeds `seed, seed + 1, ...`, and count the
    pattern of every action it took (clipped to [0, 1], as the env applies it).

    Returns the library; `library.save(path)` writes the file the Rust CLI reads.
    """
    env = env if env is not None else RunnerEnv()
    env = getattr(env, "unwrapped", env)
    act = _act(policy)
    lib = library if library is not None else PatternLibrary(threshold=threshold)
    lib.add_source(source, "policy")
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        rows = []
        done = False
        while not done:
            a = np.clip(np.asarray(act(obs), dtype=np.float32).reshape(-1), 0.0, 1.0)
            rows.append(a)
            obs, _, terminated, truncated, _ = env.step(a)
            done = terminated or truncated
        lib.record(source, np.stack(rows), ep)
    return lib
