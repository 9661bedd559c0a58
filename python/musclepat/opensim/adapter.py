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


def _knee_slide(env, side, s):
    """The velocity (ground, m/s) of the tibia origin relative to the femur that the knee's
    coupled translation gives (``ds/dk`` of its splines times the knee speed): the 2017 model
    has it, musclepat's rigid leg chain does not (its knee anchor moves between substeps)."""
    knee = opensim.CustomJoint.safeDownCast(env.jointSet.get(f"knee_{side}"))
    st = knee.getSpatialTransform()
    k = env.jointSet.get(f"knee_{side}").getCoordinate()
    q, qd, h = k.getValue(s), k.getSpeedValue(s), 1e-6
    d = []
    for axis in (3, 4):
        f = st.getTransformAxis(axis).getFunction()
        d.append((f.calcValue(opensim.Vector(1, q + h)) - f.calcValue(opensim.Vector(1, q - h))) / (2 * h))
    angle = env.pelvis.getCoordinate(0).getValue(s) + env.jointSet.get(f"hip_{side}").getCoordinate().getValue(s)
    c, sn = np.cos(angle), np.sin(angle)
    return [(c * d[0] - sn * d[1]) * qd, (sn * d[0] + c * d[1]) * qd]


def frame_values(env, velocities="musclepat"):
    """The raw quantities of one feature frame (``FrameInput``, SI units) from ``env``'s state.

    ``velocities="musclepat"`` (default) gives the feet velocities as musclepat's runner reports
    them, without the knee's coupled-translation rate (what an agent trained there saw); "true"
    gives OpenSim's own."""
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
    feet_vel = {b: [velocity(f"{b}_{side}") for side in SIDES] for b in ("toes", "talus")}
    com_v = [comv[0], comv[1]]
    if velocities == "musclepat":
        total = m.getTotalMass(s)
        for i, side in enumerate(SIDES):
            slide = _knee_slide(env, side, s)
            for b in feet_vel:
                feet_vel[b][i] = [feet_vel[b][i][0] - slide[0], feet_vel[b][i][1] - slide[1]]
            # The shank and foot carry the slide in the centre of mass's velocity too.
            share = sum(env.bodySet.get(f"{b}_{side}").getMass() for b in ("tibia", "talus", "calcn", "toes")) / total
            com_v = [com_v[0] - share * slide[0], com_v[1] - share * slide[1]]
    elif velocities != "true":
        raise ValueError(f"velocities: {velocities!r}, expected 'musclepat' or 'true'")
    return {
        "pelvis": pelvis,
        "q": q,
        "qd": qd,
        "com": [com[0], com[1], com_v[0], com_v[1]],
        "head": origin("head"),
        "torso": origin("torso"),
        "toes": [origin(f"toes_{side}") for side in SIDES],
        "talus": [origin(f"talus_{side}") for side in SIDES],
        "toes_vel": feet_vel["toes"],
        "talus_vel": feet_vel["talus"],
        # The runner reads its psoas strengths at the iliopsoas muscles (3 and 12).
        "psoas": [strengths[3], strengths[12]],
    }


class Observer:
    """An agent's observation from the 2017 env: ``observation`` is the agent's
    ``[runner.observation]`` table (``features``, ``history``, ``history_lag``,
    ``obstacle_radius_ceil``). Call :meth:`reset` at each episode start, then :meth:`observe`
    once per control step (the frame stack counts control steps, not decisions)."""

    def __init__(self, observation=None, velocities="musclepat"):
        cfg = {"features": False, "history": 0, "history_lag": 4, "obstacle_radius_ceil": 0.0}
        cfg.update(observation or {})
        self.cfg = cfg
        self.features = bool(cfg["features"])
        self.velocities = velocities
        self._frames = _core.FeatureObserver(json.dumps(cfg)) if self.features else None

    def reset(self):
        if self._frames is not None:
            self._frames.reset()

    def observed_radius(self, r):
        q = float(self.cfg["obstacle_radius_ceil"])
        return float(np.ceil(r / q) * q) if q > 0 else r

    def observe(self, env):
        if self.features:
            return np.asarray(self._frames.observe(json.dumps(frame_values(env, self.velocities)), [list(o) for o in env.env_desc["obstacles"]]), dtype=np.float32)
        o = list(env.get_observation())
        # The runner's 2017 observation reports the iliopsoas strengths (the 2017 code read
        # glut_max_l for the left one) and the observed radius.
        o[36], o[37] = env.env_desc["muscles"][12], env.env_desc["muscles"][3]
        o[40] = self.observed_radius(o[40])
        return np.asarray(o, dtype=np.float32)


def set_state(env, obs41):
    """Put the 2017 env's skeleton in the state of a musclepat 2017 observation (pelvis and
    joint coordinates and speeds); muscles and obstacles are left as they are."""
    s = env.state
    for i in range(3):
        c = env.pelvis.getCoordinate(i)
        c.setValue(s, float(obs41[i]), False)
        c.setSpeedValue(s, float(obs41[3 + i]))
    names = [f"{j}_{side}" for side in SIDES for j in JOINTS]
    for k, n in enumerate(names):
        c = env.jointSet.get(n).getCoordinate()
        c.setValue(s, float(obs41[6 + k]), False)
        c.setSpeedValue(s, float(obs41[12 + k]))
    env.model.realizeVelocity(s)


def check(actions, observation=None, steps=200, seed=0, velocities="musclepat"):
    """The adapter against musclepat's own observation on shared states: musclepat steps
    ``actions`` (difficulty 0); at each step the 2017 env is put in the same skeleton state
    and the adapter's feature frame is set beside musclepat's. Returns, per feature name, the
    largest absolute difference and the step it occurred at."""
    from .runenv import RunEnv

    obs_cfg = {"features": True, "history": 0, "history_lag": 4, "obstacle_radius_ceil": 0.0}
    obs_cfg.update(observation or {})
    raw = _core.Runner(json.dumps({"difficulty": 0}))
    feat = _core.Runner(json.dumps({"difficulty": 0, "observation": obs_cfg}))
    names = feat.observation_names()
    o_raw, o_feat = raw.reset(seed), feat.reset(seed)
    env = RunEnv()
    env.reset(difficulty=0, seed=0)
    observer = Observer(obs_cfg, velocities)
    worst = {n: (0.0, 0) for n in names}
    for k in range(min(steps, len(actions)) + 1):
        set_state(env, o_raw)
        mine = observer.observe(env)
        for i, n in enumerate(names):
            d = abs(float(mine[i]) - float(o_feat[i]))
            if d > worst[n][0]:
                worst[n] = (d, k)
        if k == min(steps, len(actions)):
            break
        a = np.asarray(actions[k], dtype=np.float32)
        o_raw, _, t1, u1, _ = raw.step(a)
        o_feat, _, t2, u2, _ = feat.step(a)
        if t1 or u1:
            break
    return worst
