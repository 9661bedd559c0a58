"""musclepat for Python: the 2017 Learning-to-Run env re-created in Rust as a Gymnasium env, and
the muscle-pattern harvester.

>>> import gymnasium as gym, musclepat
>>> env = gym.make("musclepat/Runner-v0", difficulty=0)
>>> obs, info = env.reset(seed=0)
>>> obs.shape
(41,)
>>> agent = musclepat.load_agent("agents/quick/seed_4")  # any shipped agent, any learner
>>> env = agent.make_env()
>>> obs, info = env.reset(seed=0)
>>> agent.predict(obs)[0].shape
(18,)
"""

import gymnasium as _gym

from . import _core
from ._core import PatternLibrary, rust_steps_per_second, train_ppo
from .agent import TrainedAgent, load_agent
from .env import RunnerEnv, runner_config
from .harvest import harvest_actions, harvest_policy
from .vector import RunnerVectorEnv

__all__ = [
    "PatternLibrary",
    "RunnerEnv",
    "RunnerVectorEnv",
    "TrainedAgent",
    "harvest_actions",
    "harvest_policy",
    "load_agent",
    "runner_config",
    "rust_steps_per_second",
    "train_ppo",
]

N_MUSCLES = _core.N_MUSCLES
MAX_STEPS = _core.MAX_STEPS
EVAL_SEED_BASE = _core.EVAL_SEED_BASE  # episode e of `musclepat eval` runs on seed EVAL_SEED_BASE + e

for _id, _kwargs in [
    ("musclepat/Runner-v0", {}),
    ("musclepat/RunnerFeatures-v0", {"observation": "features"}),
]:
    if _id not in _gym.registry:
        _gym.register(
            id=_id,
            entry_point="musclepat.env:RunnerEnv",
            vector_entry_point="musclepat.vector:RunnerVectorEnv",
            kwargs=_kwargs,
            max_episode_steps=MAX_STEPS,  # 10 s; the env truncates there itself (fewer with action_repeat)
        )
