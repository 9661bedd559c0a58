//! The skeleton in rapier: building the world from a pose, reading bodies and joints, the
//! obstacles, and the stick figure drawn from it.

use super::*;

pub(super) fn v2(p: [f64; 2]) -> Vector {
    Vector::new(p[0] as f32, p[1] as f32)
}

impl RunEnv {
    /// Rebuild the rapier world in the pose given by pelvis `[tilt, x, y]` and leg angles.
    pub(super) fn build_world(&mut self, pelvis: [f64; 3], legs: [[f64; 3]; 2]) {
        let m = self.model;
        self.pending_work = None;
        let mut w = PhysicsWorld::new();
        w.gravity = Vector::new(0.0, -GRAVITY as f32);
        w.integration_parameters.dt = (CONTROL_DT / self.cfg.substeps.max(1) as f64) as f32;
        w.integration_parameters.num_solver_iterations = self.cfg.solver_iterations.max(1);
        w.integration_parameters.num_internal_stabilization_iterations = self.cfg.stabilization_iterations;
        if self.cfg.contact == ContactModel::HuntCrossley {
            w.integration_parameters.num_internal_pgs_iterations = CONTACT_PGS_ITERATIONS;
        }
        let [tilt, px, mut py] = pelvis;
        let compliant = self.cfg.contact == ContactModel::HuntCrossley;
        // Rapier's contacts are rigid: a start with the spheres sunk into the floor (the
        // original's soft Hunt-Crossley equilibrium, up to 3.9 cm) would be pushed out violently.
        // The model is lifted until the lowest sphere rests on the floor.
        let lowest = Self::lowest_sphere(m, [tilt, px, py], legs);
        if !compliant && lowest < m.sphere_radius {
            py += m.sphere_radius - lowest;
        }
        let pelvis_pose = Pose::new(Vector::new(px as f32, py as f32), tilt as f32);
        // The root's rapier frame: the pelvis origin, or its centre of mass (`root_frame`).
        let off = match self.cfg.root_frame {
            RootFrame::Origin => [0.0; 2],
            RootFrame::CentreOfMass => m.pelvis.com,
        };
        self.root_offset = off;
        let mk = |w: &mut PhysicsWorld, pose: Pose, b: &model::BodyDef, shift: [f64; 2]| {
            let com = [b.com[0] - shift[0], b.com[1] - shift[1]];
            let rb = RigidBodyBuilder::dynamic()
                .pose(pose)
                .additional_mass_properties(MassProperties::new(v2(com), b.mass as f32, b.izz as f32))
                .can_sleep(false)
                .build();
            w.bodies.insert(rb)
        };
        let mut handles = [RigidBodyHandle::invalid(); 7];
        let root_pose = Pose::new(pelvis_pose.transform_point(v2(off)), tilt as f32);
        handles[PELVIS] = mk(&mut w, root_pose, &m.pelvis, off);
        let mut joints = [[MultibodyJointHandle::invalid(); 3]; 2];
        for side in 0..2 {
            let fr = LegFrames::new(m, legs[side]);
            let q = legs[side];
            let pose_of = |o: [f64; 2], ang: f64| {
                let p = pelvis_pose.transform_point(v2(o));
                Pose::new(p, (tilt + ang) as f32)
            };
            handles[FEMUR[side]] = mk(&mut w, pose_of(fr.o_femur, q[0]), &m.femur, [0.0; 2]);
            handles[TIBIA[side]] = mk(&mut w, pose_of(fr.o_tibia, q[0] + q[1]), &m.tibia, [0.0; 2]);
            handles[FOOT[side]] = mk(&mut w, pose_of(fr.o_foot, q[0] + q[1] + q[2]), &m.foot, [0.0; 2]);
            let joint = |a1: [f64; 2]| {
                RevoluteJointBuilder::new()
                    .local_anchor1(v2(a1))
                    .local_anchor2(Vector::ZERO)
                    .contacts_enabled(false)
                    .motor_model(MotorModel::ForceBased)
            };
            // Reduced-coordinate (multibody) joints: impulse joints drift ~1 cm under the 50 kg
            // pelvis and their position correction pumped energy into the chain.
            let mut ins = |a: usize, b: usize, anchor: [f64; 2]| {
                w.multibody_joints
                    .insert(handles[a], handles[b], joint(anchor), true)
                    .expect("tree joint")
            };
            joints[side][0] = ins(PELVIS, FEMUR[side], [m.hip_loc[0] - off[0], m.hip_loc[1] - off[1]]);
            joints[side][1] = ins(FEMUR[side], TIBIA[side], fr.knee_offset);
            joints[side][2] = ins(TIBIA[side], FOOT[side], m.ankle_loc);
        }
        if self.cfg.start_pose == StartPose::Exact {
            // Rapier 0.36's 2-D free root keeps its start angle beside, not in, its angle
            // coordinate, and its first step resets the angle from that coordinate (0): put
            // the tilt into the coordinate.
            if let Some((mb, _)) = w.multibody_joints.get_mut(joints[0][0]) {
                let mut disp = vec![0.0; mb.ndofs()];
                disp[ANG_AXIS] = tilt as f32;
                mb.apply_displacements(&disp);
            }
        }
        // Contact: rapier's own (implicit) contact solver between the heel/toe balls and the
        // floor and obstacles. Only feet touch the environment; the two feet, which sit at
        // different z in the original, never touch each other.
        let feet = InteractionGroups::new(Group::GROUP_1, Group::GROUP_2, InteractionTestMode::And);
        let world_group = InteractionGroups::new(Group::GROUP_2, Group::GROUP_1, InteractionTestMode::And);
        for s in 0..2 {
            for sph in [m.heel, m.toe] {
                let c = ColliderBuilder::ball(m.sphere_radius as f32)
                    .translation(Vector::new(sph[0] as f32, sph[1] as f32))
                    .friction(m.friction as f32)
                    .restitution(0.0)
                    .density(0.0)
                    .collision_groups(feet)
                    .build();
                w.colliders.insert_with_parent(c, handles[FOOT[s]], &mut w.bodies);
            }
        }
        let ground = w.bodies.insert(RigidBodyBuilder::fixed().build());
        if compliant {
            // The floor is the contact joints' (contact.rs); the spheres still meet obstacles.
            self.contact_joints = Self::add_contact_joints(&mut w, ground, [handles[FOOT[0]], handles[FOOT[1]]]);
        } else {
            let floor = ColliderBuilder::cuboid(1.0e4, 1.0)
                .translation(Vector::new(0.0, -1.0))
                .friction(m.friction as f32)
                .collision_groups(world_group)
                .build();
            w.colliders.insert_with_parent(floor, ground, &mut w.bodies);
        }
        // On a body of their own: the contact joints disable contacts between the feet and
        // `ground` (`obstacle_contact = "legacy"` keeps them there, as runs before 2026-12-25).
        let course = match self.cfg.obstacle_contact {
            ObstacleContact::Felt => w.bodies.insert(RigidBodyBuilder::fixed().build()),
            ObstacleContact::Legacy => ground,
        };
        for [x, y, r] in self.obstacle_bodies() {
            let c = ColliderBuilder::ball(r as f32)
                .translation(Vector::new(x as f32, y as f32))
                .friction(0.0)
                .collision_groups(world_group)
                .build();
            w.colliders.insert_with_parent(c, course, &mut w.bodies);
        }
        if let Some((mb, _)) = w.multibody_joints.get(joints[0][0]) {
            for link in mb.links() {
                if let Some(i) = handles.iter().position(|&h| h == link.rigid_body_handle()) {
                    self.links[i] = link.link_id();
                }
            }
        }
        self.world = w;
        self.bodies = handles;
        self.joints = joints;
        self.velocities = None;
        self.read_at_step_end = None;
        // Fibres start in static equilibrium with the current activations (the 2017 env left
        // them at 0.1 m, not equilibrated, which only adds a start-up transient). Path lengths
        // depend on the leg angles alone, so the pose and activations decide the result.
        self.fibre_speed = [0.0; N_MUSCLES];
        if self.cfg.muscle_start == MuscleStart::Osim2017 {
            for (f, mus) in self.fibre.iter_mut().zip(&m.muscles) {
                *f = mus.default_fibre;
            }
            return;
        }
        match self.start_fibres {
            Some(c) if c.legs == legs && c.activation == self.activation => self.fibre = c.fibre,
            _ => {
                for s in 0..2 {
                    let fr = self.muscle_frames(legs[s]);
                    for k in 0..9 {
                        let i = s * 9 + k;
                        let (l, _) = path_length(&m.muscles[i], &fr);
                        self.fibre[i] = equilibrium_fibre_length(&m.muscles[i], self.activation[i], l);
                    }
                }
                self.start_fibres = Some(StartFibres {
                    legs,
                    activation: self.activation,
                    fibre: self.fibre,
                });
            }
        }
    }

    /// Height of the lowest heel/toe sphere centre for a pose.
    pub(super) fn lowest_sphere(m: &Model, pelvis: [f64; 3], legs: [[f64; 3]; 2]) -> f64 {
        let [tilt, _, py] = pelvis;
        let (st, ct) = tilt.sin_cos();
        let mut lowest = f64::INFINITY;
        for q in legs {
            let fr = LegFrames::new(m, q);
            for sph in [m.heel, m.toe] {
                let p = fr.point(model::Seg::Foot, [sph[0], sph[1]]);
                lowest = lowest.min(py + st * p[0] + ct * p[1]);
            }
        }
        lowest
    }

    /// Put the model in a pose given by coordinates (tilt, x, y, then hip/knee/ankle right and
    /// left), at rest. Used by tests and to inspect geometry.
    pub fn set_pose(&mut self, pelvis: [f64; 3], legs: [[f64; 3]; 2]) {
        self.build_world(pelvis, legs);
        self.last_x = pelvis[1];
        self.start_x = pelvis[1];
    }

    pub(super) fn body_def(&self, i: usize) -> &'static model::BodyDef {
        let m = self.model;
        match i {
            PELVIS => &m.pelvis,
            1 | 4 => &m.femur,
            2 | 5 => &m.tibia,
            _ => &m.foot,
        }
    }

    pub(super) fn body(&self, i: usize) -> BodyState {
        let rb = &self.world.bodies[self.bodies[i]];
        let p = rb.position();
        let v = rb.linvel();
        let angle = p.rotation.angle() as f64;
        let (s, c) = angle.sin_cos();
        // The pelvis origin from the root's frame (`root_frame`).
        let off = if i == PELVIS { self.root_offset } else { [0.0; 2] };
        let pos = [
            p.translation.x as f64 - (c * off[0] - s * off[1]),
            p.translation.y as f64 - (s * off[0] + c * off[1]),
        ];
        let (vel, angvel) = match &self.velocities {
            Some(v) => ([v[i][0], v[i][1]], v[i][2]),
            None => ([v.x as f64, v.y as f64], rb.angvel() as f64),
        };
        // World COM from the pose: rapier refreshes its own copy only inside a step, so right
        // after a (re)build it is stale.
        let lc = self.body_def(i).com;
        let com = [pos[0] + c * lc[0] - s * lc[1], pos[1] + s * lc[0] + c * lc[1]];
        BodyState {
            pos,
            angle,
            com,
            vel,
            angvel,
        }
    }

    pub(super) fn read(&self) -> ([BodyState; 7], Joints) {
        let b: [BodyState; 7] = std::array::from_fn(|i| self.body(i));
        let mut j = Joints::default();
        for s in 0..2 {
            let chain = [PELVIS, FEMUR[s], TIBIA[s], FOOT[s]];
            for c in 0..3 {
                j.q[s][c] = wrap(b[chain[c + 1]].angle - b[chain[c]].angle);
                j.qd[s][c] = b[chain[c + 1]].angvel - b[chain[c]].angvel;
            }
        }
        (b, j)
    }

    /// After a step with `body_velocities = "current"`: each body's velocity from the
    /// multibody (body Jacobian times generalized velocities, both as the step left them).
    pub(super) fn refresh_velocities(&mut self) {
        if self.cfg.body_velocities != BodyVelocities::Current {
            return;
        }
        let Some((mb, _)) = self.world.multibody_joints.get(self.joints[0][0]) else {
            return;
        };
        let v = mb.generalized_velocity();
        self.velocities = Some(std::array::from_fn(|i| {
            let j = mb.body_jacobian(self.links[i]);
            let row = |r: usize| (0..v.len()).map(|c| j[(r, c)] as f64 * v[c] as f64).sum::<f64>();
            [row(0), row(1), row(2)]
        }));
    }

    /// Joint coordinates as OpenSim orders them: hip, knee, ankle (right), then left.
    pub fn joint_angles(&self) -> [[f64; 3]; 2] {
        self.read().1.q
    }

    /// Joint speeds (rad/s), ordered as [`Self::joint_angles`].
    pub fn joint_speeds(&self) -> [[f64; 3]; 2] {
        self.read().1.qd
    }

    /// Lock one joint (`side` 0 right / 1 left; `joint` 0 hip, 1 knee, 2 ankle) at its current
    /// angle, for tests that isolate a joint.
    pub fn lock_joint(&mut self, side: usize, joint: usize) {
        let q = self.read().1.q[side][joint] as f32;
        if let Some(jt) = self.joint_mut(side, joint) {
            jt.set_limits(JointAxis::AngX, [q, q]);
        }
    }

    /// Hold the pelvis still (a fixed multibody root), for tests that isolate the legs.
    pub fn fix_pelvis(&mut self) {
        let rb = &mut self.world.bodies[self.bodies[PELVIS]];
        rb.set_body_type(RigidBodyType::Fixed, true);
    }

    /// Velocity of a world point attached to body state `b`.
    pub(super) fn point_vel(b: &BodyState, p: [f64; 2]) -> [f64; 2] {
        [b.vel[0] - b.angvel * (p[1] - b.com[1]), b.vel[1] + b.angvel * (p[0] - b.com[0])]
    }

    pub(super) fn body_point(b: &BodyState, local: [f64; 2]) -> [f64; 2] {
        let (s, c) = b.angle.sin_cos();
        [b.pos[0] + c * local[0] - s * local[1], b.pos[1] + s * local[0] + c * local[1]]
    }

    pub(super) fn joint_mut(&mut self, side: usize, c: usize) -> Option<&mut GenericJoint> {
        let (mb, link) = self.world.multibody_joints.get_mut(self.joints[side][c])?;
        Some(&mut mb.link_mut(link)?.joint.data)
    }

    /// Total mechanical energy (kinetic + gravitational potential), J.
    pub fn mechanical_energy(&self) -> f64 {
        let mut e = 0.0;
        for i in 0..7 {
            let d = self.body_def(i);
            let s = self.body(i);
            e += 0.5 * d.mass * (s.vel[0].powi(2) + s.vel[1].powi(2)) + 0.5 * d.izz * s.angvel * s.angvel;
            e += d.mass * GRAVITY * s.com[1];
        }
        e
    }

    pub(super) fn draw_obstacles(&mut self) {
        self.obstacles.clear();
        self.strength = [1.0; N_MUSCLES];
        if let Some(c) = &self.course {
            self.strength = c.muscles;
            self.obstacles = c.obstacles.iter().map(|&[x, y, r]| Obstacle { x, y, r }).collect();
            self.obstacles
                .sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)).then(a.r.total_cmp(&b.r)));
            return;
        }
        if self.cfg.difficulty == 0 {
            self.spread_strengths();
            return;
        }
        let n_first = self.cfg.max_obstacles.min(3);
        let exp = |rng: &mut Rng| -0.05 * (1.0 - rng.random::<f64>()).ln();
        let xs: Vec<f64> = (0..n_first).map(|_| self.rng.random_range(1.0..5.0)).collect();
        let ys: Vec<f64> = (0..n_first).map(|_| self.rng.random_range(-0.25..0.25)).collect();
        let rs: Vec<f64> = (0..n_first).map(|_| 0.05 + exp(&mut self.rng)).collect();
        for i in 0..n_first {
            self.obstacles.push(Obstacle {
                x: xs[i],
                y: ys[i] * rs[i],
                r: rs[i],
            });
        }
        if self.cfg.max_obstacles > 3 {
            let extra = self.cfg.max_obstacles.min(20) - 3;
            let mut x = 5.0;
            let xs: Vec<f64> = (0..extra)
                .map(|_| {
                    x += self.rng.random_range(2.0..4.0);
                    x
                })
                .collect();
            let ys: Vec<f64> = (0..extra).map(|_| self.rng.random_range(-0.05..0.25)).collect();
            let rs: Vec<f64> = (0..extra).map(|_| 0.05 + exp(&mut self.rng)).collect();
            for i in 0..extra {
                self.obstacles.push(Obstacle {
                    x: xs[i],
                    y: ys[i] * rs[i],
                    r: rs[i],
                });
            }
        }
        self.obstacles
            .sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)).then(a.r.total_cmp(&b.r)));
        if self.cfg.difficulty >= 2 {
            for idx in [3, self.cfg.left_psoas.muscle()] {
                let n: f64 = StandardNormal.sample(&mut self.rng);
                self.strength[idx] = (1.0 - 0.1 * n).max(0.5);
            }
        }
        self.spread_strengths();
    }

    /// `strength_spread`'s per-episode factors (none drawn at 0, so the episode is as before).
    fn spread_strengths(&mut self) {
        let x = self.cfg.strength_spread;
        if x > 0.0 {
            for s in &mut self.strength {
                *s *= self.rng.random_range(1.0 - x..=1.0 + x);
            }
        }
    }

    /// Largest joint gap (m): distance between a joint's two anchors (impulse-joint drift).
    pub fn joint_gap(&self) -> f64 {
        let (b, j) = self.read();
        let mut g: f64 = 0.0;
        for s in 0..2 {
            let fr = LegFrames::new(self.model, j.q[s]);
            let k = Self::body_point(&b[FEMUR[s]], fr.knee_offset);
            let t = b[TIBIA[s]].pos;
            g = g.max((k[0] - t[0]).hypot(k[1] - t[1]));
            let a = Self::body_point(&b[TIBIA[s]], self.model.ankle_loc);
            let f = b[FOOT[s]].pos;
            g = g.max((a[0] - f[0]).hypot(a[1] - f[1]));
        }
        g
    }

    /// Positions for drawing: per side, the world points hip, knee, ankle, heel, toe; and the
    /// pelvis, torso and head origins.
    pub fn skeleton(&self) -> Skeleton {
        let m = self.model;
        let (b, j) = self.read();
        let leg = |s: usize| {
            [
                b[FEMUR[s]].pos,
                b[TIBIA[s]].pos,
                b[FOOT[s]].pos,
                Self::body_point(&b[FOOT[s]], [m.heel[0], m.heel[1]]),
                Self::body_point(&b[FOOT[s]], [m.toe[0], m.toe[1]]),
            ]
        };
        let muscles = (0..N_MUSCLES)
            .map(|i| {
                let fr = self.muscle_frames(j.q[i / 9]);
                muscles::path_points(&m.muscles[i], &fr)
                    .into_iter()
                    .map(|p| Self::body_point(&b[PELVIS], p))
                    .collect()
            })
            .collect();
        Skeleton {
            muscles,
            obstacles: self.obstacles.iter().map(|o| [o.x, o.y, o.r]).collect(),
            pelvis: b[PELVIS].pos,
            torso: Self::body_point(&b[PELVIS], m.torso_origin),
            head: Self::body_point(&b[PELVIS], m.head_origin),
            legs: [leg(0), leg(1)],
            activations: self.activation,
        }
    }
}

/// Stick-figure geometry of the current state (world metres).
#[derive(Debug, Clone)]
pub struct Skeleton {
    /// Each muscle's path points (world), in action order.
    pub muscles: Vec<Vec<[f64; 2]>>,
    /// Obstacles `[x, y, r]`.
    pub obstacles: Vec<[f64; 3]>,
    /// Pelvis origin.
    pub pelvis: [f64; 2],
    /// Torso origin.
    pub torso: [f64; 2],
    /// Head origin.
    pub head: [f64; 2],
    /// Per side (right, left): hip, knee, ankle, heel sphere, toe sphere.
    pub legs: [[[f64; 2]; 5]; 2],
    /// Muscle activations.
    pub activations: [f64; N_MUSCLES],
}
