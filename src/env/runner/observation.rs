//! What the agent observes: the 2017 41 values (or the feature frame, `features.rs`), their
//! names, and the left/right mirror maps.

use super::*;

impl RunEnv {
    /// The agent's observation: the 2017 values, or the feature frames.
    pub(super) fn observe(&mut self, b: &[BodyState; 7], j: &Joints) -> Vec<f32> {
        if !self.cfg.observation.features {
            return self.observe_2017(b, j);
        }
        let m = self.model;
        let p = &b[PELVIS];
        let pv = Self::point_vel(p, p.pos);
        let px = p.pos[0];
        let point = |s: usize, local: [f64; 2]| {
            let f = &b[FOOT[s]];
            let w = Self::body_point(f, local);
            (w, Self::point_vel(f, w))
        };
        let toes = [point(0, m.toes_origin), point(1, m.toes_origin)];
        // The talus is the foot body's origin.
        let talus = [point(0, [0.0; 2]), point(1, [0.0; 2])];
        let (next, prev) = features::obstacles_around(&self.obstacles, px, &self.cfg.observation);
        let input = features::FrameInput {
            pelvis: [p.angle, px, p.pos[1], p.angvel, pv[0], pv[1]],
            q: j.q,
            qd: j.qd,
            com: self.centre_of_mass(b),
            head: Self::body_point(p, m.head_origin),
            torso: Self::body_point(p, m.torso_origin),
            toes: [toes[0].0, toes[1].0],
            talus: [talus[0].0, talus[1].0],
            toes_vel: [toes[0].1, toes[1].1],
            talus_vel: [talus[0].1, talus[1].1],
            psoas: [self.strength[3], self.strength[self.cfg.left_psoas.muscle()]],
            next,
            prev,
        };
        let frame = features::frame(&input);
        self.history.observe(&self.cfg.observation, frame)
    }

    /// Whole-body centre of mass and its velocity: `[x, y, vx, vy]`.
    pub(super) fn centre_of_mass(&self, b: &[BodyState; 7]) -> [f64; 4] {
        let (mut c, mut mt) = ([0.0; 4], 0.0);
        for (i, s) in b.iter().enumerate() {
            let mass = self.body_def(i).mass;
            for (c, v) in c.iter_mut().zip([s.com[0], s.com[1], s.vel[0], s.vel[1]]) {
                *c += mass * v;
            }
            mt += mass;
        }
        c.map(|v| v / mt)
    }

    pub(super) fn observe_2017(&self, b: &[BodyState; 7], j: &Joints) -> Vec<f32> {
        let m = self.model;
        let p = &b[PELVIS];
        let pv = Self::point_vel(p, p.pos);
        let mut o = Vec::with_capacity(OBS_SIZE);
        o.extend([p.angle, p.pos[0], p.pos[1], p.angvel, pv[0], pv[1]]);
        for s in 0..2 {
            o.extend(j.q[s]);
        }
        for s in 0..2 {
            o.extend(j.qd[s]);
        }
        o.extend(self.centre_of_mass(b));
        let head = Self::body_point(p, m.head_origin);
        let torso = Self::body_point(p, m.torso_origin);
        o.extend(head);
        o.extend(p.pos);
        o.extend(torso);
        o.extend(Self::body_point(&b[FOOT[1]], m.toes_origin));
        o.extend(Self::body_point(&b[FOOT[0]], m.toes_origin));
        o.extend(b[FOOT[1]].pos);
        o.extend(b[FOOT[0]].pos);
        o.push(self.strength[self.cfg.left_psoas.muscle()]); // the left psoas (glut_max_l in the 2017 code)
        o.push(self.strength[3]); // iliopsoas_r
        let px = p.pos[0];
        match self.obstacles.iter().find(|ob| ob.x + ob.r >= px) {
            Some(ob) => o.extend([ob.x - px, ob.y, self.cfg.observation.observed_radius(ob.r)]),
            None => o.extend([100.0, 0.0, 0.0]),
        }
        o.into_iter().map(|v| v as f32).collect()
    }
}

/// The 41 observation names, in order (the 2017 spec's names; entry 36 is the left psoas).
pub fn observation_names() -> Vec<String> {
    let v: serde_json::Value = serde_json::from_str(model::MODEL_JSON).expect("model JSON");
    v["env_spec_2017"]["observation"]
        .as_array()
        .expect("observation spec")
        .iter()
        .map(|o| {
            let n = o["name"].as_str().expect("name");
            if n.starts_with("strength_muscle11") {
                "strength_iliopsoas_l".to_string()
            } else {
                n.to_string()
            }
        })
        .collect()
}

/// The 18 muscle names in action order.
pub fn muscle_names() -> Vec<String> {
    Model::get().muscles.iter().map(|m| m.name.clone()).collect()
}

/// Left/right mirror maps of the runner's observation and action.
pub fn runner_mirror() -> MirrorMap {
    let mut obs_perm: Vec<usize> = (0..OBS_SIZE).collect();
    let mut swap = |a: usize, b: usize| {
        obs_perm[a] = b;
        obs_perm[b] = a;
    };
    for k in 0..3 {
        swap(6 + k, 9 + k); // joint angles
        swap(12 + k, 15 + k); // joint speeds
    }
    swap(28, 30); // toes x
    swap(29, 31); // toes y
    swap(32, 34); // talus x
    swap(33, 35); // talus y
    swap(36, 37); // psoas strengths
    let act_perm = (0..N_MUSCLES).map(|i| (i + 9) % N_MUSCLES).collect();
    MirrorMap {
        obs_perm,
        obs_sign: vec![1.0; OBS_SIZE],
        act_perm,
    }
}
