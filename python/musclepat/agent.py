"""Any shipped or trained agent in Python: `load_agent(path)` opens it through the Rust door."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from . import _core
from .env import RunnerEnv


class TrainedAgent:
    """A trained musclepat agent (DDPG, DQN, DecQN or PPO) with Stable-Baselines3's calls.

    `predict(obs)` returns `(action, None)` as an SB3 model's does; calling the agent returns the
    action (so `harvest_policy(agent, ...)` takes it); `make_env()` builds the env it was
    trained on, its observation, difficulty and action repeat included.
    """

    def __init__(self, path, best: bool = False):
        self.path, self.best = str(path), bool(best)
        self._core = _core.Agent(self.path, self.best)
        self.learner = self._core.learner
        self.variant = self._core.variant
        self.observation_size = self._core.observation_size
        trained = json.loads(self._core.env_json())
        self.env_name = trained["env"]
        self.action_repeat = int(trained["action_repeat"])
        self.runner = trained["runner"]

    def act(self, obs) -> np.ndarray:
        """The greedy action for one observation."""
        return self._core.act(np.ascontiguousarray(obs, dtype=np.float32).reshape(-1))

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """SB3's `predict`: `(action, None)`, for one observation or a batch of them (a vector
        env's, one row each); the agent acts greedily whatever `deterministic`."""
        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim == 2:
            return np.stack([self.act(o) for o in obs]), None
        return self.act(obs), None

    def __call__(self, obs) -> np.ndarray:
        return self.act(obs)

    def config(self) -> dict[str, Any]:
        """The agent's saved `config.toml` (its learner's settings too)."""
        return json.loads(self._core.config_json())

    def make_env(self, conditions: str | None = None, **overrides) -> RunnerEnv:
        """A `RunnerEnv` as the agent's: its `[runner]` settings (under a 2017 round's
        `conditions`, "round1" or "round2", when given) and its action repeat; `overrides` are
        `RunnerEnv` keywords (e.g. `difficulty=0`, `render_mode="rgb_array"`)."""
        if self.env_name != "runner":
            raise ValueError(f"{self.path}: trained on {self.env_name!r}; make_env builds the runner")
        trained = json.loads(self._core.env_json(conditions))
        runner = dict(trained["runner"])
        kwargs: dict[str, Any] = {
            "difficulty": runner.pop("difficulty"),
            "max_obstacles": runner.pop("max_obstacles"),
            "action_repeat": trained["action_repeat"],
        }
        kwargs.update(overrides)
        extra = dict(kwargs.pop("config", None) or {})
        runner.update(extra)
        return RunnerEnv(config=runner, **kwargs)

    def make_vec_env(self, n: int, conditions: str | None = None, asynchronous: bool = False, **overrides):
        """`n` of the agent's envs (`make_env(conditions, **overrides)`, its action repeat
        included) as a Gymnasium vector env: `SyncVectorEnv`, or `AsyncVectorEnv` (one process
        each) with `asynchronous=True`. `RunnerVectorEnv` steps runners faster inside Rust but
        holds each action one control step."""
        import functools

        import gymnasium as gym

        if int(n) < 1:
            raise ValueError(f"n: {n}, expected >= 1")
        make = functools.partial(self.make_env, conditions, **overrides)
        self.make_env(conditions, **overrides).close()  # bad settings raise here, not in a worker
        cls = gym.vector.AsyncVectorEnv if asynchronous else gym.vector.SyncVectorEnv
        return cls([make] * int(n))

    def __repr__(self) -> str:
        return f"TrainedAgent({self.path!r}, learner={getattr(self, 'variant', '?')!r}, best={self.best})"


def load_agent(path, best: bool = False) -> TrainedAgent:
    """Open the agent folder `path` (its final weights, or with `best=True` the kept ones)."""
    return TrainedAgent(path, best)
