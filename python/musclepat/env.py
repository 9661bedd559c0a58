"""`RunnerEnv`: the Rust runner behind the Gymnasium API."""

from __future__ import annotations

import json
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _core

OBSERVATIONS = ("2017", "features")
# The 2017 rounds as `musclepat eval --conditions` sets them: difficulty 2, the obstacles, and
# the two quirks of osim-rl v1.5 that the rounds ran with.
CONDITIONS = {"round1": 3, "round2": 10}
QUIRKS_2017 = {"left_psoas": "glut_max_l", "obstacle_radius": "osim2017"}


def runner_config(
    difficulty: int = 0,
    observation: str = "2017",
    history: int = 0,
    max_obstacles: int | None = None,
    config: dict[str, Any] | None = None,
) -> str:
    """The JSON of a `[runner]` table (as in the CLI's TOML configs) from keyword settings.

    `config` holds any other `[runner]` fields (e.g. `{"shaping": {"velocity": 0.5}}`); an
    unknown field is a `ValueError` naming it when the env is built.
    """
    if observation not in OBSERVATIONS:
        raise ValueError(f"observation: {observation!r}, expected one of {OBSERVATIONS}")
    cfg: dict[str, Any] = dict(config or {})
    cfg["difficulty"] = int(difficulty)
    if max_obstacles is not None:
        cfg["max_obstacles"] = int(max_obstacles)
    obs = dict(cfg.get("observation", {}))
    if observation == "features":
        obs["features"] = True
        obs["history"] = int(history)
    elif history:
        raise ValueError("history: frame stacking needs observation='features'")
    if obs:
        cfg["observation"] = obs
    return json.dumps(cfg)


class RunnerEnv(gym.Env):
    """The 2017 osim-rl `RunEnv` (a planar human with 18 muscles running for 10 s over
    obstacles), re-created on rapier2d with Thelen muscles.

    Observation: the 2017 41 values (`observation="2017"`, default) or the normalised feature
    frame, optionally stacked (`observation="features"`, `history`). Action: 18 excitations in
    [0, 1]. Reward: metres the pelvis moved forward this step (minus a tiny joint-limit
    penalty). `terminated` when the pelvis falls below 0.65 m; `truncated` at 1000 steps or on a
    physics blow-up (`info["blew_up"]`). `info` also holds `distance` (m from the start),
    `shaping` (optional reward shaping, apart from the reward) and `release_rebounds` (this
    episode's heel-releases-toe chatter, on which OpenSim's integrator crawls).

    `conditions="round2"` (or "round1") runs a 2017 round's course: difficulty 2 and its 10 (3)
    obstacles, over the `difficulty` and `max_obstacles` given, with the 2017 code's quirks
    (`left_psoas="glut_max_l"`, `obstacle_radius="osim2017"`; `config` may set them back). `action_repeat` holds each action for that many control steps (10 ms each), summing their
    rewards and stopping at an episode's end, as an agent trained with it decides (every 40 ms
    for 4).

    `reset(seed=..., options={"difficulty": d})` changes the difficulty for later episodes.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self,
        difficulty: int = 0,
        observation: str = "2017",
        history: int = 0,
        max_obstacles: int | None = None,
        config: dict[str, Any] | None = None,
        render_mode: str | None = None,
        width: int = 360,
        height: int = 420,
        action_repeat: int = 1,
        conditions: str | None = None,
    ):
        if conditions is not None:
            if conditions not in CONDITIONS:
                raise ValueError(f"conditions: {conditions!r}, expected one of {sorted(CONDITIONS)}")
            difficulty, max_obstacles = 2, CONDITIONS[conditions]
            config = {**QUIRKS_2017, **(config or {})}
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: {render_mode!r}, expected None or 'rgb_array'")
        self._settings = dict(observation=observation, history=history, max_obstacles=max_obstacles, config=config)
        self._difficulty = int(difficulty)
        if int(action_repeat) < 1:
            raise ValueError(f"action_repeat: {action_repeat}, expected >= 1")
        self.action_repeat = int(action_repeat)
        self._core = _core.Runner(runner_config(difficulty=self._difficulty, **self._settings))
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)
        n = self._core.observation_size
        self.observation_space = spaces.Box(-np.inf, np.inf, (n,), np.float32)
        self.action_space = spaces.Box(0.0, 1.0, (_core.N_MUSCLES,), np.float32)
        self.observation_names = self._core.observation_names()
        self.action_names = self._core.action_names()

    @property
    def difficulty(self) -> int:
        return self._difficulty

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"difficulty"}
        if unknown:
            raise ValueError(f"reset options: unknown {sorted(unknown)}, known: ['difficulty']")
        if "difficulty" in options and int(options["difficulty"]) != self._difficulty:
            self._difficulty = int(options["difficulty"])
            self._core = _core.Runner(runner_config(difficulty=self._difficulty, **self._settings))
        obs = self._core.reset(seed)
        return obs, {"distance": 0.0}

    def step(self, action):
        action = np.ascontiguousarray(action, dtype=np.float32).reshape(-1)
        obs, reward, terminated, truncated, info = self._core.step(action)
        for _ in range(1, self.action_repeat):
            if terminated or truncated:
                break
            shaping = info.get("shaping", 0.0)
            obs, r, terminated, truncated, info = self._core.step(action)
            reward += r
            if "shaping" in info:
                info["shaping"] += shaping
        return obs, reward, terminated, truncated, info

    def render(self):
        if self.render_mode == "rgb_array":
            return self._core.render(self.width, self.height)
        return None

    def config(self) -> dict[str, Any]:
        """Every `[runner]` setting in use."""
        return json.loads(self._core.config_json())
