"""`RunnerVectorEnv`: N runners stepped together inside Rust, the GIL released."""

from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from . import _core
from .env import runner_config


class RunnerVectorEnv(gym.vector.VectorEnv):
    """`num_envs` runners (see `RunnerEnv`) stepped in Rust on `threads` threads (default: the
    machine's cores). Autoreset is Gymnasium's `NEXT_STEP`: the step after an env's episode ends
    resets it and returns its first observation, with reward 0 and both flags false.

    `reset(seed=s)` seeds env `i` with `s + i`; a list gives one seed per env. `info` holds
    `distance`, `fell`, `blew_up` and `shaping` arrays (with Gymnasium's `_key` masks).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 2,
        difficulty: int = 0,
        observation: str = "2017",
        history: int = 0,
        max_obstacles: int | None = None,
        config: dict[str, Any] | None = None,
        threads: int | None = None,
        render_mode: str | None = None,
        max_episode_steps: int | None = None,
    ):
        # `gym.make_vec` passes the spec's limit; the runners truncate at MAX_STEPS themselves.
        if max_episode_steps is not None and int(max_episode_steps) != _core.MAX_STEPS:
            raise ValueError(f"max_episode_steps: {max_episode_steps}; the runners truncate at {_core.MAX_STEPS} steps")
        if render_mode is not None:
            raise ValueError("RunnerVectorEnv does not render; use RunnerEnv(render_mode='rgb_array')")
        cfg = runner_config(difficulty, observation, history, max_obstacles, config)
        self._core = _core.VecRunner(int(num_envs), cfg, threads)
        self.num_envs = self._core.num_envs
        n = self._core.observation_size
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (n,), np.float32)
        self.single_action_space = spaces.Box(0.0, 1.0, (_core.N_MUSCLES,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None

    @property
    def threads(self) -> int:
        return self._core.threads

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        if options:
            raise ValueError("RunnerVectorEnv.reset: options are not supported (set difficulty at construction)")
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
            self._np_random, self._np_random_seed = gym.utils.seeding.np_random(int(seed))
        else:
            seeds = [None if s is None else int(s) for s in seed]
        return self._core.reset(seeds), {}

    def step(self, actions):
        actions = np.ascontiguousarray(actions, dtype=np.float32).reshape(self.num_envs, -1)
        obs, rewards, terminated, truncated, info = self._core.step(actions)
        for key in list(info):
            info["_" + key] = np.ones(self.num_envs, dtype=bool)
        return obs, rewards, terminated, truncated, info
