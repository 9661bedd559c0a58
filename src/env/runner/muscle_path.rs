//! Musculotendon geometry: each muscle's path through its points, its length and moment arms.
//!
//! Geometry is computed per leg in the pelvis frame from the leg's three joint angles, with exact
//! derivatives: length `L(q)` and `dL/dq`, so the moment arm is `r = -dL/dq` (OpenSim's
//! definition) and the muscle acts on the skeleton as the generalized torques `T r` — exactly
//! what OpenSim applies, moving and conditional path points included, with no finite differences.

use super::model::{Model, MuscleDef, PointKind, Seg};

type V2 = [f64; 2];

#[inline]
fn rot(c: f64, s: f64, p: V2) -> V2 {
    [c * p[0] - s * p[1], s * p[0] + c * p[1]]
}
#[inline]
fn perp(p: V2) -> V2 {
    [-p[1], p[0]]
}
#[inline]
fn add(a: V2, b: V2) -> V2 {
    [a[0] + b[0], a[1] + b[1]]
}
#[inline]
fn sub(a: V2, b: V2) -> V2 {
    [a[0] - b[0], a[1] - b[1]]
}

/// Segment frames of one leg in the pelvis frame, for joint angles `q = [hip, knee, ankle]`.
#[derive(Debug, Clone, Copy)]
pub struct LegFrames {
    /// Joint angles.
    pub q: [f64; 3],
    /// Femur origin (hip centre).
    pub o_femur: V2,
    /// Tibia origin.
    pub o_tibia: V2,
    /// Foot (talus) origin: the ankle centre.
    pub o_foot: V2,
    cs: [(f64, f64); 3], // cos/sin of femur, tibia, foot angles
    ds_dk: V2,           // d(knee translation)/dk in the pelvis frame
    /// Knee translation in the femur frame (also the rapier knee anchor).
    pub knee_offset: V2,
    /// The knee angles the moving path points are located at and take their slope at (the
    /// same, or with [`Self::with_points_clamped`] the first clamped).
    points_knee: (f64, f64),
}

/// The knee coordinate's range in the model file (`knee_angle_r/l`, rad): OpenSim 4.6 reads the
/// moving path points (the quadriceps' patella) at the knee angle clamped to it.
pub const KNEE_RANGE: [f64; 2] = [-2.0943951, 0.17453293];

impl LegFrames {
    /// Forward kinematics of one leg.
    pub fn new(m: &Model, q: [f64; 3]) -> Self {
        let [h, k, a] = q;
        let (sh, ch) = h.sin_cos();
        let (st, ct) = (h + k).sin_cos();
        let (sa, ca) = (h + k + a).sin_cos();
        let (sx, dsx) = m.knee_x.eval(k);
        let (sy, dsy) = m.knee_y.eval(k);
        let o_femur = m.hip_loc;
        let o_tibia = add(o_femur, rot(ch, sh, [sx, sy]));
        let o_foot = add(o_tibia, rot(ct, st, m.ankle_loc));
        Self {
            q,
            o_femur,
            o_tibia,
            o_foot,
            cs: [(ch, sh), (ct, st), (ca, sa)],
            ds_dk: rot(ch, sh, [dsx, dsy]),
            knee_offset: [sx, sy],
            points_knee: (k, k),
        }
    }

    /// The same frames with the moving path points as OpenSim 4.6 has them past the knee's
    /// range ([`KNEE_RANGE`]): each point *located* at the clamped knee angle (past +0.1745 rad
    /// the quadriceps' patella stays where it was at the range's end), while the generalized
    /// force it adds (`MovingPathPoint::getdPointdQ`) takes the splines' slope at the knee angle
    /// itself. So `path_length`'s `dL/dq` is then the force's lever, not the length's slope.
    pub fn with_points_clamped(mut self) -> Self {
        let k = self.q[1];
        self.points_knee = (k.clamp(KNEE_RANGE[0], KNEE_RANGE[1]), k);
        self
    }

    /// Position of a point given in a segment frame, in the pelvis frame.
    pub fn point(&self, seg: Seg, local: V2) -> V2 {
        match seg {
            Seg::Pelvis => local,
            Seg::Femur => add(self.o_femur, rot(self.cs[0].0, self.cs[0].1, local)),
            Seg::Tibia => add(self.o_tibia, rot(self.cs[1].0, self.cs[1].1, local)),
            Seg::Foot => add(self.o_foot, rot(self.cs[2].0, self.cs[2].1, local)),
        }
    }

    /// Point position and its derivatives with respect to hip, knee, ankle.
    fn point_with_jacobian(&self, seg: Seg, local: V2, dlocal_dk: V2) -> (V2, [V2; 3]) {
        let p = self.point(seg, local);
        let z = [0.0, 0.0];
        let j = match seg {
            Seg::Pelvis => [z, z, z],
            Seg::Femur => [perp(sub(p, self.o_femur)), z, z],
            Seg::Tibia => {
                let dk = add(
                    add(self.ds_dk, perp(sub(p, self.o_tibia))),
                    rot(self.cs[1].0, self.cs[1].1, dlocal_dk),
                );
                [perp(sub(p, self.o_femur)), dk, z]
            }
            Seg::Foot => [
                perp(sub(p, self.o_femur)),
                add(self.ds_dk, perp(sub(p, self.o_tibia))),
                perp(sub(p, self.o_foot)),
            ],
        };
        (p, j)
    }
}

/// The active path points of a muscle in the pelvis frame (for drawing).
pub fn path_points(mus: &MuscleDef, legs: &LegFrames) -> Vec<V2> {
    let q = legs.q;
    let mut out = Vec::new();
    for pt in &mus.points {
        let local = match &pt.kind {
            PointKind::Fixed => [pt.loc[0], pt.loc[1]],
            PointKind::Conditional { coord, lo, hi } => {
                let v = q[*coord as usize];
                if v < *lo || v > *hi {
                    continue;
                }
                [pt.loc[0], pt.loc[1]]
            }
            PointKind::Moving { x, y } => [x.eval(legs.points_knee.0).0, y.eval(legs.points_knee.0).0],
        };
        out.push(legs.point(pt.seg, local));
    }
    out
}

/// Musculotendon length and `dL/dq` (`q` = hip, knee, ankle of the muscle's leg).
pub fn path_length(mus: &MuscleDef, legs: &LegFrames) -> (f64, [f64; 3]) {
    let q = legs.q;
    let mut prev: Option<(V2, f64, [V2; 3])> = None;
    let mut len = 0.0;
    let mut dl = [0.0; 3];
    for pt in &mus.points {
        let (local, dlocal) = match &pt.kind {
            PointKind::Fixed => ([pt.loc[0], pt.loc[1]], [0.0, 0.0]),
            PointKind::Conditional { coord, lo, hi } => {
                let v = q[*coord as usize];
                if v < *lo || v > *hi {
                    continue;
                }
                ([pt.loc[0], pt.loc[1]], [0.0, 0.0])
            }
            PointKind::Moving { x, y } => {
                let (at, slope_at) = legs.points_knee;
                let (vx, vy) = (x.eval(at).0, y.eval(at).0);
                ([vx, vy], [x.eval(slope_at).1, y.eval(slope_at).1])
            }
        };
        let (p, j) = legs.point_with_jacobian(pt.seg, local, dlocal);
        if let Some((p0, z0, j0)) = prev {
            let d = [p[0] - p0[0], p[1] - p0[1], pt.loc[2] - z0];
            let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            len += l;
            let u = [d[0] / l, d[1] / l];
            for c in 0..3 {
                dl[c] += u[0] * (j[c][0] - j0[c][0]) + u[1] * (j[c][1] - j0[c][1]);
            }
        }
        prev = Some((p, pt.loc[2], j));
    }
    (len, dl)
}
