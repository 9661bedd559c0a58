"""Observations for musclepat agents built from the 2017 env's OpenSim state.

An agent trained in musclepat observes either the 2017 41 values or the runner's feature frame
(with its frame stack). :class:`Observer` builds either from a :class:`~.runenv.RunEnv`'s state,
with the runner's own normalisation and stacking (``musclepat._core.FeatureObserver``: one
implementation, in Rust), so that the agent sees in OpenSim what it would see in musclepat on
the same state.
"""

import json

import numpy as np
import opensim

from .. import _core

SIDES = ("r", "l")
JOINTS = ("hip", "knee", "ankle")


def frame_values(env):
    """The raw quantities of one feature frame (``FrameInput``, SI units) from ``env``'s state."""
    s, m = env.state, env.model
    m.realizeVelocity(s)
    p = env.pelvis
    pelvis = [p.getCoordinate(i).getValue(s) for i in range(3)] + [p.getCoordinate(i).getSpeedValue(s) for i in range(3)]
    coord = lambda j: env.jointSet.get(j).getCoordinate()
    q = [[coord(f"{j}_{side}").getValue(s) for j in JOINTS] for side in SIDES]
    qd = [[coord(f"{j}_{side}").getSpeedValue(s) for j in JOINTS] for side in SIDES]
    com, comv = m.calcMassCenterPosition(s), m.calcMassCenterVelocity(s)

    def origin(body):
        t = env.bodySet.get(body).getTransformInGround(s).p()
        return [t[0], t[1]]

    def velocity(body):
        v = env.bodySet.get(body).findStationVelocityInGround(s, opensim.Vec3(0, 0, 0))
        return [v[0], v[1]]

    strengths = env.env_desc["muscles"]
    return {
        "pelvis": pelvis,
        "q": q,
        "qd": qd,
        "com": [com[0], com[1], comv[0], comv[1]],
        "head": origin("head"),
        "torso": origin("torso"),
        "toes": [origin(f"toes_{side}") for side in SIDES],
        "talus": [origin(f"talus_{side}") for side in SIDES],
        "toes_vel": [velocity(f"toes_{side}") for side in SIDES],
        "talus_vel": [velocity(f"talus_{side}") for side in SIDES],
        # The runner reads its psoas strengths at the iliopsoas muscles (3 and 12).
        "psoas": [strengths[3], strengths[12]],
    }


class Observer:
    """An agent's observation from the 2017 env: ``observation`` is the agent's
    ``[runner.observation]`` table (``features``, ``history``, ``history_lag``,
    ``obstacle_radius_ceil``). Call :meth:`reset` at each episode start, then :meth:`observe`
    once per control step (the frame stack counts control steps, not decisions)."""

    def __init__(self, observation=None):
        cfg = {"features": False, "history": 0, "history_lag": 4, "obstacle_radius_ceil": 0.0}
        cfg.update(observation or {})
        self.cfg = cfg
        self.features = bool(cfg["features"])
        self._frames = _core.FeatureObserver(json.dumps(cfg)) if self.features else None

    def reset(self):
        if self._frames is not None:
            self._frames.reset()

    def observed_radius(self, r):
        q = float(self.cfg["obstacle_radius_ceil"])
        return float(np.ceil(r / q) * q) if q > 0 else r

    def observe(self, env):
        if self.features:
            return np.asarray(self._frames.observe(json.dumps(frame_values(env)), [list(o) for o in env.env_desc["obstacles"]]), dtype=np.float32)
        o = list(env.get_observation())
        # The runner's 2017 observation reports the iliopsoas strengths (the 2017 code read
        # glut_max_l for the left one) and the observed radius.
        o[36], o[37] = env.env_desc["muscles"][12], env.env_desc["muscles"][3]
        o[40] = self.observed_radius(o[40])
        return np.asarray(o, dtype=np.float32)
