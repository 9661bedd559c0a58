"""The 2017 Learning-to-Run ``RunEnv`` (osim-rl v1.5) on OpenSim 4.6, with the smallest patches.

Ported from osim-rl v1.5 (``osim/env/osim.py`` and ``osim/env/run.py``, MIT licence, (c) 2017
Stanford NMBL Group). What the port changes, and nothing else:

* ``PrescribedController.prescribeControlForActuator`` takes the muscle's name (4.6 throws on
  an index; the function order is unchanged);
* each 10 ms step is a new ``Manager`` run as 4.x wants it: ``state.setTime(t0)``,
  ``manager.initialize(state)``, ``state = manager.integrate(t1)``, with the default integrator
  and accuracy (the 2017 code never applied its ``integration_accuracy``);
* no gym: ``reset(difficulty, seed)`` and ``step(action) -> (obs, reward, done, info)`` are the
  2017 calls that gym <= 0.9 dispatched to ``_reset`` / ``_step``.

What the 2017 final had and this keeps (they are the physics the winners ran on):

* the "left psoas" strength goes to muscle 11, ``glut_max_l`` (``MUSCLES_PSOAS_L = 11``), and the
  observation reports that muscle's strength;
* obstacle radius and contact stiffness set after ``initSystem`` never reach the system: every
  obstacle is physically a sphere of radius 0.1 m and stiffness 1e7 at the position drawn, while
  the observation reports the drawn radius. Unused obstacles sit at (0, -0.1), tangent to the
  floor under the start (each is locked in place).
"""

import math
import os

import numpy as np
import opensim

MODEL_PATH = os.path.join(os.path.dirname(__file__), "gait9dof18musc.osim")
STEP_SIZE = 0.01
TIMESTEP_LIMIT = 1000


class RunEnv:
    """osim-rl v1.5's ``RunEnv``: ``reset(difficulty=2, seed=None)`` returns the 41-value
    observation, ``step(action)`` returns ``(observation, reward, done, info)``; ``done`` when the
    pelvis is below 0.65 m or after 1000 steps."""

    STATE_PELVIS_X = 1
    STATE_PELVIS_Y = 2
    MUSCLES_PSOAS_R = 3
    MUSCLES_PSOAS_L = 11
    ninput = 41
    noutput = 18
    timestep_limit = TIMESTEP_LIMIT
    stepsize = STEP_SIZE

    def __init__(self, visualize=False, max_obstacles=3, model_path=MODEL_PATH, accuracy=None):
        self.max_obstacles = max_obstacles
        self.accuracy = accuracy
        self.model = opensim.Model(model_path)
        self.model.initSystem()
        self.brain = opensim.PrescribedController()
        self.model.setUseVisualizer(visualize)
        self.muscleSet = self.model.getMuscles()
        self.forceSet = self.model.getForceSet()
        self.bodySet = self.model.getBodySet()
        self.jointSet = self.model.getJointSet()
        self.contactGeometrySet = self.model.getContactGeometrySet()
        self.maxforces = []
        for j in range(self.muscleSet.getSize()):
            self.brain.addActuator(self.muscleSet.get(j))
            # 4.6: by name (the index overload throws).
            self.brain.prescribeControlForActuator(self.muscleSet.get(j).getName(), opensim.Constant(1.0))
            self.maxforces.append(self.muscleSet.get(j).getMaxIsometricForce())
        self.model.addController(self.brain)
        self.create_obstacles()
        self.state = self.model.initSystem()
        self.pelvis = opensim.PlanarJoint.safeDownCast(self.jointSet.get("ground_pelvis"))
        self.env_desc = {"obstacles": [], "muscles": [1] * 18}
        self.istep = 0
        self.last_action = None
        self.last_state = self.current_state = None
        self.num_obstacles = 0

    # --- the course -------------------------------------------------------------------------

    def generate_env(self, difficulty, seed, max_obstacles):
        """The 2017 course draw (numpy's global RNG, seeded as the 2017 code did)."""
        if seed is not None:
            np.random.seed(seed)
        num_obstacles = 0
        xs, ys, rs = [], [], []
        if 0 < difficulty:
            num_obstacles = min(3, max_obstacles)
            xs = np.random.uniform(1.0, 5.0, num_obstacles)
            ys = np.random.uniform(-0.25, 0.25, num_obstacles)
            rs = [0.05 + r for r in np.random.exponential(0.05, num_obstacles)]
        if 0 < difficulty and 3 < max_obstacles:
            extra = max(min(20, max_obstacles) - num_obstacles, 0)
            xs = np.concatenate([xs, np.cumsum(np.random.uniform(2.0, 4.0, extra)) + 5])
            ys = np.concatenate([ys, np.random.uniform(-0.05, 0.25, extra)])
            rs = rs + [0.05 + r for r in np.random.exponential(0.05, extra)]
        ys = [y * r for y, r in zip(ys, rs)]
        rpsoas = lpsoas = 1
        if difficulty >= 2:
            rpsoas = max(0.5, 1 - np.random.normal(0, 0.1))
            lpsoas = max(0.5, 1 - np.random.normal(0, 0.1))
        muscles = [1] * 18
        muscles[self.MUSCLES_PSOAS_R] = rpsoas
        muscles[self.MUSCLES_PSOAS_L] = lpsoas
        obstacles = sorted(zip((float(x) for x in xs), (float(y) for y in ys), (float(r) for r in rs)))
        return {"muscles": [float(m) for m in muscles], "obstacles": [list(o) for o in obstacles]}

    def create_obstacles(self):
        r = 0.1
        for i in range(self.max_obstacles):
            name = str(i)
            blockos = opensim.Body(name + "-block", 0.0001, opensim.Vec3(0), opensim.Inertia(1, 1, 0.0001, 0, 0, 0))
            pj = opensim.PlanarJoint(
                name + "-joint",
                self.model.getGround(),
                opensim.Vec3(0, 0, 0),
                opensim.Vec3(0, 0, 0),
                blockos,
                opensim.Vec3(0, 0, 0),
                opensim.Vec3(0, 0, 0),
            )
            self.model.addJoint(pj)
            self.model.addBody(blockos)
            block = opensim.ContactSphere(r, opensim.Vec3(0, 0, 0), blockos)
            block.setName(name + "-contact")
            self.model.addContactGeometry(block)
            force = opensim.HuntCrossleyForce()
            force.setName(name + "-force")
            for g in (name + "-contact", "r_heel", "l_heel", "r_toe", "l_toe"):
                force.addGeometry(g)
            force.setStiffness(1.0e6 / r)
            force.setDissipation(1e-5)
            force.setStaticFriction(0.0)
            force.setDynamicFriction(0.0)
            force.setViscousFriction(0.0)
            self.model.addForce(force)

    def clear_obstacles(self, state):
        for j in range(self.max_obstacles):
            joint = opensim.PlanarJoint.safeDownCast(self.jointSet.get("%d-joint" % j))
            joint.getCoordinate(1).setValue(state, 0)
            joint.getCoordinate(2).setValue(state, -0.1)
            contact = opensim.ContactSphere.safeDownCast(self.contactGeometrySet.get("%d-contact" % j))
            contact.setRadius(0.0001)  # after initSystem: never reaches the system (2017 quirk)
            for i in range(3):
                joint.getCoordinate(i).setLocked(state, True)
        self.num_obstacles = 0

    def add_obstacle(self, state, x, y, r):
        contact = opensim.ContactSphere.safeDownCast(self.contactGeometrySet.get("%d-contact" % self.num_obstacles))
        contact.setRadius(r)  # 2017 quirk: not propagated
        force = opensim.HuntCrossleyForce.safeDownCast(self.forceSet.get("%d-force" % self.num_obstacles))
        force.setStiffness(1.0e6 / r)  # 2017 quirk: not propagated
        joint = opensim.PlanarJoint.safeDownCast(self.jointSet.get("%d-joint" % self.num_obstacles))
        for i, v in enumerate([x, y]):
            joint.getCoordinate(1 + i).setLocked(state, False)
            joint.getCoordinate(1 + i).setValue(state, v, False)
            joint.getCoordinate(1 + i).setLocked(state, True)
        self.num_obstacles += 1

    def set_strength(self, strength):
        for i, s in enumerate(strength):
            self.muscleSet.get(i).setMaxIsometricForce(s * self.maxforces[i])

    def setup(self, difficulty, seed=None, env_desc=None):
        self.env_desc = env_desc if env_desc is not None else self.generate_env(difficulty, seed, self.max_obstacles)
        self.clear_obstacles(self.state)
        for x, y, r in self.env_desc["obstacles"][: self.max_obstacles]:
            self.add_obstacle(self.state, x, y, r)
        self.set_strength(self.env_desc["muscles"])

    # --- the episode ------------------------------------------------------------------------

    def reset(self, difficulty=2, seed=None, env_desc=None):
        """The 2017 reset; ``env_desc`` (``{"obstacles": [[x, y, r], ...], "muscles": [18]}``)
        replaces the draw, to run a given course."""
        self.istep = 0
        self.state = self.model.initializeState()
        self.setup(difficulty, seed, env_desc)
        self.last_state = self.get_observation()
        self.current_state = self.last_state
        return list(self.last_state)

    def activate_muscles(self, action):
        action = np.asarray(action, dtype=float)
        if np.any(np.isnan(action)):
            raise ValueError("NaN passed in the activation vector. Values in [0,1] interval are required.")
        action = np.clip(action, 0.0, 1.0)
        self.last_action = action
        brain = opensim.PrescribedController.safeDownCast(self.model.getControllerSet().get(0))
        functions = brain.get_ControlFunctions()
        for j in range(functions.getSize()):
            opensim.Constant.safeDownCast(functions.get(j)).setValue(float(action[j]))

    def step(self, action):
        self.last_state = self.current_state
        self.activate_muscles(action)
        manager = opensim.Manager(self.model)
        if self.accuracy is not None:
            manager.setIntegratorAccuracy(self.accuracy)
        self.state.setTime(self.stepsize * self.istep)
        try:
            manager.initialize(self.state)
            self.state = opensim.State(manager.integrate(self.stepsize * (self.istep + 1)))
        except Exception as e:  # the 2017 env's answer to an integrator failure
            return self.get_observation(), -500, True, {"error": str(e)}
        self.istep += 1
        obs = self.get_observation()
        return list(obs), self.compute_reward(), self.is_done(), {}

    def compute_reward(self):
        lig_pen = 0.0
        for j in range(20, 26):
            lig = opensim.CoordinateLimitForce.safeDownCast(self.forceSet.get(j))
            lig_pen += lig.calcLimitForce(self.state) ** 2
        delta_x = self.current_state[self.STATE_PELVIS_X] - self.last_state[self.STATE_PELVIS_X]
        return delta_x - math.sqrt(lig_pen) * 10e-8

    def is_done(self):
        return self.current_state[self.STATE_PELVIS_Y] < 0.65 or self.istep >= self.timestep_limit

    def next_obstacle(self):
        x = self.pelvis.getCoordinate(self.STATE_PELVIS_X).getValue(self.state)
        for o in self.env_desc["obstacles"]:
            if o[0] + o[2] < x:
                continue
            return [o[0] - x, o[1], o[2]]
        return [100, 0, 0]

    def get_observation(self):
        s, m = self.state, self.model
        m.realizeVelocity(s)
        bodies = ["head", "pelvis", "torso", "toes_l", "toes_r", "talus_l", "talus_r"]
        pelvis_pos = [self.pelvis.getCoordinate(i).getValue(s) for i in range(3)]
        pelvis_vel = [self.pelvis.getCoordinate(i).getSpeedValue(s) for i in range(3)]
        jnts = ["hip_r", "knee_r", "ankle_r", "hip_l", "knee_l", "ankle_l"]
        q = [self.jointSet.get(j).getCoordinate().getValue(s) for j in jnts]
        qd = [self.jointSet.get(j).getCoordinate().getSpeedValue(s) for j in jnts]
        com = m.calcMassCenterPosition(s)
        comv = m.calcMassCenterVelocity(s)
        bt = []
        for b in bodies:
            p = self.bodySet.get(b).getTransformInGround(s).p()
            bt += [p[0], p[1]]
        muscles = [self.env_desc["muscles"][self.MUSCLES_PSOAS_L], self.env_desc["muscles"][self.MUSCLES_PSOAS_R]]
        self.current_state = pelvis_pos + pelvis_vel + q + qd + [com[0], com[1], comv[0], comv[1]] + bt + muscles + self.next_obstacle()
        return self.current_state
