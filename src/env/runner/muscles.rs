//! Musculotendon geometry and Thelen-2003 muscles (compliant tendon, implicit fibre update).
//!
//! Geometry is computed per leg in the pelvis frame from the leg's three joint angles, with exact
//! derivatives: length `L(q)` and `dL/dq`, so the moment arm is `r = -dL/dq` (OpenSim's
//! definition) and the muscle acts on the skeleton as the generalized torques `T r` — exactly
//! what OpenSim applies, moving and conditional path points included, with no finite differences.

use super::model::{LegCoord, Model, MuscleDef, PointKind, Seg};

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
}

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
        }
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
            PointKind::Moving { x, y } => [x.eval(q[LegCoord::Knee as usize]).0, y.eval(q[LegCoord::Knee as usize]).0],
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
                let (vx, dx) = x.eval(q[LegCoord::Knee as usize]);
                let (vy, dy) = y.eval(q[LegCoord::Knee as usize]);
                ([vx, vy], [dx, dy])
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

/// First-order activation dynamics (Thelen 2003), integrated exactly over `dt` for a constant
/// time constant: stable at any step.
pub fn activation_step(m: &MuscleDef, a: f64, u: f64, dt: f64) -> f64 {
    let tau = if u > a {
        m.tau_act * (0.5 + 1.5 * a)
    } else {
        m.tau_deact / (0.5 + 1.5 * a)
    };
    let next = u + (a - u) * (-dt / tau).exp();
    next.clamp(m.min_activation, 1.0)
}

/// Thelen-2003 tendon force-length (normalised by the maximum isometric force), strain `e`.
pub fn tendon_curve(e0: f64, strain: f64) -> f64 {
    const KTOE: f64 = 3.0;
    const FTOE: f64 = 0.33;
    let etoe = 99.0 * e0 * KTOE.exp() / (166.0 * KTOE.exp() - 67.0);
    let klin = (1.0 - FTOE) / (e0 - etoe);
    if strain <= 0.0 {
        0.0
    } else if strain <= etoe {
        FTOE / (KTOE.exp() - 1.0) * ((KTOE * strain / etoe).exp() - 1.0)
    } else {
        klin * (strain - etoe) + FTOE
    }
}

/// Thelen's force-velocity relation inverted: normalised fibre velocity (optimal lengths per
/// second, lengthening positive) for a force-velocity multiplier `fv`, with linear extrapolation
/// below 0 and above `0.95 Flen` (as OpenSim's `fv_linear_extrap_threshold`), where the
/// inverse is singular.
pub fn inverse_force_velocity(m: &MuscleDef, activation: f64, fv: f64) -> f64 {
    let k = (0.25 + 0.75 * activation) * m.vmax;
    let c2 = 2.0 + 2.0 / m.af;
    let short = |f: f64| k * (f - 1.0) / (1.0 + f / m.af);
    let long = |f: f64| k * (m.flen - 1.0) * (1.0 - f) / ((f - m.flen) * c2);
    let hi = 0.95 * m.flen;
    if fv < 0.0 {
        short(0.0) + k * (1.0 + 1.0 / m.af) * fv
    } else if fv <= 1.0 {
        short(fv)
    } else if fv <= hi {
        long(fv)
    } else {
        let slope = k * (m.flen - 1.0).powi(2) / ((hi - m.flen).powi(2) * c2);
        long(hi) + slope * (fv - hi)
    }
}

/// A compliant-tendon Thelen muscle: tendon length and force for a fibre length.
fn fibre_geometry(m: &MuscleDef, lm: f64, lmt: f64) -> (f64, f64, f64) {
    let h = m.lopt * m.alpha0.sin();
    let lm = lm.max(h * 1.0001);
    let cos_a = (1.0 - (h / lm).powi(2)).sqrt().max(m.max_pennation.cos());
    let lt = lmt - lm * cos_a;
    let ft = tendon_curve(m.e0t, (lt - m.lts) / m.lts);
    (lm, cos_a, ft)
}

/// Fibre lengthening speed (m/s) from force balance at fibre length `lm`.
pub fn fibre_velocity(m: &MuscleDef, activation: f64, lm: f64, lmt: f64) -> f64 {
    let (lm, cos_a, ft) = fibre_geometry(m, lm, lmt);
    let ln = lm / m.lopt;
    let fl = (-(ln - 1.0).powi(2) / m.gamma).exp().max(0.05);
    let fpe = passive(m, ln);
    let fv = (ft / cos_a - fpe) / (activation * fl);
    inverse_force_velocity(m, activation, fv) * m.lopt
}

fn passive(m: &MuscleDef, ln: f64) -> f64 {
    if ln > 1.0 {
        ((m.kpe * (ln - 1.0) / m.e0m).exp() - 1.0) * m.inv_exp_kpe_m1
    } else {
        0.0
    }
}

/// Advance the fibre length over `dt` by implicit Euler: the force-velocity damper in series
/// with the tendon is stiff, explicit steps would blow up. The residual
/// `g(l) = l - lm0 - dt * v(l)` rises monotonically with `l` (a shorter fibre stretches the
/// tendon and lengthens), negative at `0.2 lopt` and positive at `3 lopt`, so the root is
/// bracketed; the Illinois variant of regula falsi, started from the explicit-Euler guess,
/// converges superlinearly and cannot leave the bracket. (Newton with a finite-difference
/// derivative cost two evaluations per iteration; a plain secant diverged on the tendon's kinks.)
/// Returns the new fibre length and the tendon force (N, before strength scaling).
pub fn fibre_step(m: &MuscleDef, activation: f64, lm0: f64, lmt: f64, dt: f64) -> (f64, f64) {
    let (lo, hi) = (0.2 * m.lopt, 3.0 * m.lopt);
    // 1e-7 lopt (~10 nm): far below any physical effect; tighter costs ~20% of the runner's time.
    let tol = 1e-7 * m.lopt;
    let g = |l: f64| l - lm0 - dt * fibre_velocity(m, activation, l, lmt);
    let g0 = g(lm0);
    let mut root = lm0;
    if g0.abs() > tol {
        let guess = (lm0 - g0).clamp(lo, hi);
        let gg = g(guess);
        // Bracket [a, b] with g(a) < 0 < g(b).
        let ((mut a, mut ga), (mut b, mut gb)) = match (g0 < 0.0, gg < 0.0) {
            (true, false) => ((lm0, g0), (guess, gg)),
            (false, true) => ((guess, gg), (lm0, g0)),
            (true, true) => ((guess, gg), (hi, g(hi))),
            (false, false) => ((lo, g(lo)), (guess, gg)),
        };
        root = if gg.abs() < g0.abs() { guess } else { lm0 };
        let mut side = 0i8;
        for _ in 0..30 {
            if gb <= 0.0 || ga >= 0.0 || b - a <= 1e-12 * m.lopt {
                // The bracket ends are the root to rounding (or g is not monotone here).
                root = if ga.abs() < gb.abs() { a } else { b };
                break;
            }
            let c = (a - ga * (b - a) / (gb - ga)).clamp(a, b);
            let gc = g(c);
            root = c;
            if gc.abs() <= tol {
                break;
            }
            if gc < 0.0 {
                (a, ga) = (c, gc);
                if side == -1 {
                    gb *= 0.5; // Illinois: halve the stale end so it cannot stall
                }
                side = -1;
            } else {
                (b, gb) = (c, gc);
                if side == 1 {
                    ga *= 0.5;
                }
                side = 1;
            }
        }
    }
    let (_, _, ft) = fibre_geometry(m, root, lmt);
    (root, ft * m.fmax)
}

/// Fibre length in static equilibrium (zero fibre velocity) for a path length and activation.
pub fn equilibrium_fibre_length(m: &MuscleDef, activation: f64, lmt: f64) -> f64 {
    // Bisection on the force imbalance, which falls as the fibre lengthens (tendon slackens).
    let imbalance = |l: f64| {
        let (lm, cos_a, ft) = fibre_geometry(m, l, lmt);
        let ln = lm / m.lopt;
        let fl = (-(ln - 1.0).powi(2) / m.gamma).exp();
        ft - (activation * fl + passive(m, ln)) * cos_a
    };
    let (mut lo, mut hi) = (m.lopt * m.alpha0.sin() * 1.001, (lmt - m.lts).max(0.0) + m.lopt * 2.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if imbalance(mid) > 0.0 { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}
