"""The original 2017 Learning-to-Run env on OpenSim 4.6, and the bridge that runs musclepat
agents in it (``pip install ./python[opensim]``).

>>> from musclepat.opensim import RunEnv           # doctest: +SKIP
>>> env = RunEnv(max_obstacles=10)                 # osim-rl v1.5's RunEnv, the 2017 physics
>>> obs = env.reset(difficulty=2, seed=0)
>>> obs, reward, done, info = env.step([0.0] * 18)

``python -m musclepat.opensim eval AGENT --conditions round2 --json`` tells whether an agent
trained in musclepat runs there; ``record`` writes open-loop rollouts for ``musclepat env
compare``.
"""

try:
    import opensim as _opensim
except ImportError as e:  # pragma: no cover - depends on the extra
    raise ImportError("musclepat.opensim needs OpenSim: pip install 'musclepat[opensim]' (opensim 4.6 from PyPI)") from e

_opensim.Logger.setLevelString("error")
_opensim.Logger.removeFileSink()  # no opensim.log beside the caller's files

from .adapter import Observer, frame_values  # noqa: E402
from .runenv import RunEnv  # noqa: E402
from .transfer import Agent, evaluate  # noqa: E402

__all__ = ["Agent", "Observer", "RunEnv", "evaluate", "frame_values"]
