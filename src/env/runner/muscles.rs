//! Thelen-2003 muscles (compliant tendon, implicit fibre update): activation dynamics, the
//! tendon and fibre curves, and the fibre step. Their paths: [`super::muscle_path`].

use super::model::{MuscleDef, TENDON_FTOE, TENDON_KTOE};
pub use super::muscle_path::{LegFrames, path_length, path_points};
use serde::{Deserialize, Serialize};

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

/// OpenSim's first-order activation dynamics (Thelen 2003, `MuscleFirstOrderActivationDynamicModel`)
/// integrated exactly over `dt`: excitation and activation clamped to `[min_activation, 1]`,
/// `da/dt = (u - a) / tau(a)` with `tau = tau_act (0.5 + 1.5 a)` while rising and
/// `tau_deact / (0.5 + 1.5 a)` while falling, the time constant following `a` within the
/// step. Returns the end-of-step activation and its mean over the step.
///
/// Falling, `b = a - u` obeys `db/dt = -(alpha b + 1.5 b^2) / tau_deact` (`alpha = 0.5 + 1.5 u`),
/// solved in closed form. Rising, the time to reach `a` is
/// `tau_act [1.5 (a0 - a) + (0.5 + 1.5 u) ln((u - a0) / (u - a))]`, solved for `a` by Newton in
/// `ln(u - a)` (convex and decreasing there, so it converges from either side).
pub fn activation_step_continuous(m: &MuscleDef, a: f64, u: f64, dt: f64) -> (f64, f64) {
    let lo = m.min_activation;
    let (a0, u) = (a.clamp(lo, 1.0), u.clamp(lo, 1.0));
    let alpha = 0.5 + 1.5 * u;
    if u < a0 {
        let (b0, tau) = (a0 - u, m.tau_deact);
        let e = (-alpha * dt / tau).exp();
        let d = alpha + 1.5 * b0 * (1.0 - e);
        let b = alpha * b0 * e / d;
        let mean_b = tau / 1.5 * (d / alpha).ln() / dt;
        return (u + b, u + mean_b);
    }
    if u == a0 {
        return (a0, a0);
    }
    let (w0, tau) = (u - a0, m.tau_act);
    let target = dt / tau;
    let h = |y: f64| 1.5 * (y.exp() - w0) + alpha * (w0.ln() - y) - target;
    let mut y = w0.ln();
    for _ in 0..30 {
        let step = h(y) / (1.5 * y.exp() - alpha);
        y -= step;
        if step.abs() <= 1e-13 {
            break;
        }
    }
    let w1 = y.exp().min(w0);
    // The mean: tau_act / dt times the integral of a (0.5 + 1.5 a) / (u - a) over a.
    let (c1, c2) = (u * alpha, 0.5 + 3.0 * u);
    let integral = c1 * (w0 / w1).ln() + c2 * (w1 - w0) - 0.75 * (w1 * w1 - w0 * w0);
    (u - w1, (tau * integral / dt).clamp(a0, u - w1))
}

/// OpenSim 4.6's `Thelen2003Muscle` activation as measured against it (`assets/opensim-agents`):
/// the excitation `u` is clamped to `[0, 1]` only, so a muscle switched off falls towards 0 (at
/// `a (0.5 + 1.5 a) / tau_deact`, ~0.013 after 100 ms from 0.05, where [`activation_step_continuous`]
/// gives ~0.020); the state `s` goes on below the minimum activation at the constant rate of
/// its floor, and the activation the muscle uses is `max(s, min_activation)`. Integrated exactly
/// over `dt`. Returns the end-of-step state and the mean activation used over the step.
pub fn activation_step_floored(m: &MuscleDef, s: f64, u: f64, dt: f64) -> (f64, f64) {
    let lo = m.min_activation;
    let u = u.clamp(0.0, 1.0);
    let rate_at_floor = |u: f64| {
        let tau = if u > lo {
            m.tau_act * (0.5 + 1.5 * lo)
        } else {
            m.tau_deact / (0.5 + 1.5 * lo)
        };
        (u - lo) / tau
    };
    if s < lo {
        let rate = rate_at_floor(u);
        let t_up = if rate > 0.0 { (lo - s) / rate } else { f64::INFINITY };
        if t_up >= dt {
            return (s + rate * dt, lo);
        }
        // Back at the floor within the step, then Thelen's rise from it.
        let (end, mean) = activation_step_continuous(m, lo, u, dt - t_up);
        return (end, (lo * t_up + mean * (dt - t_up)) / dt);
    }
    if u >= s || u >= lo {
        // Rising, or falling towards an excitation at or above the floor: Thelen's exact step
        // (its clamp of `u` to the floor changes nothing here).
        return activation_step_continuous(m, s.min(1.0), u, dt);
    }
    // Falling below the floor's excitation: Thelen's closed form until the activation meets the
    // floor at t*, then the floor's constant rate.
    let (b0, bl, alpha, tau) = (s - u, lo - u, 0.5 + 1.5 * u, m.tau_deact);
    let e_star = bl * (alpha + 1.5 * b0) / (b0 * (alpha + 1.5 * bl));
    let t_star = -tau * e_star.ln() / alpha;
    let fall = |t: f64| {
        let e = (-alpha * t / tau).exp();
        let d = alpha + 1.5 * b0 * (1.0 - e);
        (u + alpha * b0 * e / d, u + tau / 1.5 * (d / alpha).ln() / t.max(1e-300))
    };
    if t_star >= dt {
        return fall(dt);
    }
    let (_, mean_before) = if t_star > 0.0 { fall(t_star) } else { (lo, lo) };
    let end = lo + rate_at_floor(u) * (dt - t_star);
    (end, (mean_before * t_star + lo * (dt - t_star)) / dt)
}

/// Thelen-2003 tendon force-length (normalised by the maximum isometric force), strain `e`.
pub fn tendon_curve(m: &MuscleDef, strain: f64) -> f64 {
    tendon_curve_and_slope(m, strain).0
}

/// The tendon curve and its slope with respect to strain.
#[inline(always)]
fn tendon_curve_and_slope(m: &MuscleDef, strain: f64) -> (f64, f64) {
    let (etoe, klin) = (m.consts.tendon_toe_strain, m.consts.tendon_linear_stiffness);
    if strain <= 0.0 {
        (0.0, 0.0)
    } else if strain <= etoe {
        let e = (TENDON_KTOE * strain / etoe).exp();
        let c = TENDON_FTOE / (TENDON_KTOE.exp() - 1.0);
        (c * (e - 1.0), c * e * TENDON_KTOE / etoe)
    } else {
        (klin * (strain - etoe) + TENDON_FTOE, klin)
    }
}

/// Thelen's force-velocity relation inverted: normalised fibre velocity (optimal lengths per
/// second, lengthening positive) for a force-velocity multiplier `fv`, with linear extrapolation
/// below 0 and above `0.95 Flen` (as OpenSim's `fv_linear_extrap_threshold`), where the
/// inverse is singular. Returns the velocity and its slope `d v / d fv`.
#[inline(always)]
pub fn inverse_force_velocity(m: &MuscleDef, activation: f64, fv: f64) -> (f64, f64) {
    let k = (0.25 + 0.75 * activation) * m.vmax;
    let c2 = 2.0 + 2.0 / m.af;
    let short = |f: f64| k * (f - 1.0) / (1.0 + f / m.af);
    let long = |f: f64| k * (m.flen - 1.0) * (1.0 - f) / ((f - m.flen) * c2);
    let long_slope = |f: f64| k * (m.flen - 1.0).powi(2) / ((f - m.flen).powi(2) * c2);
    let hi = 0.95 * m.flen;
    if fv < 0.0 {
        let slope = k * (1.0 + 1.0 / m.af);
        (short(0.0) + slope * fv, slope)
    } else if fv <= 1.0 {
        (short(fv), k * (1.0 + 1.0 / m.af) / (1.0 + fv / m.af).powi(2))
    } else if fv <= hi {
        (long(fv), long_slope(fv))
    } else {
        let slope = long_slope(hi);
        (long(hi) + slope * (fv - hi), slope)
    }
}

/// Constant-thickness pennation: the fibre length (floored just above the muscle's thickness)
/// and the pennation cosine (floored at the maximum pennation), each with its derivative with
/// respect to the requested fibre length (zero where a floor holds).
#[inline(always)]
fn pennation(m: &MuscleDef, l: f64) -> (f64, f64, f64, f64) {
    let h = m.consts.thickness;
    let floor = h * 1.0001;
    let (lm, dlm) = if l > floor { (l, 1.0) } else { (floor, 0.0) };
    let c = (1.0 - (h / lm).powi(2)).sqrt();
    let c_min = m.consts.cos_max_pennation;
    let (cos_a, dcos) = if c > c_min { (c, h * h / (lm * lm * lm * c)) } else { (c_min, 0.0) };
    (lm, dlm, cos_a, dcos)
}

/// A compliant-tendon Thelen muscle: tendon length and force for a fibre length.
fn fibre_geometry(m: &MuscleDef, lm: f64, lmt: f64) -> (f64, f64, f64) {
    let (lm, _, cos_a, _) = pennation(m, lm);
    let lt = lmt - lm * cos_a;
    let ft = tendon_curve(m, (lt - m.lts) / m.lts);
    (lm, cos_a, ft)
}

/// The normalised tendon force (of the maximum isometric force) at fibre length `lm` and
/// musculotendon length `lmt`: what OpenSim's `getTendonForce` divides by `Fmax`.
pub fn tendon_force_norm(m: &MuscleDef, lm: f64, lmt: f64) -> f64 {
    fibre_geometry(m, lm, lmt).2
}

/// Fibre lengthening speed (m/s) from force balance at fibre length `lm`. The slope's
/// arithmetic is dead here and compiled away ([`fibre_velocity_and_slope`] is always inlined),
/// so the regula falsi pays for the value alone.
pub fn fibre_velocity(m: &MuscleDef, activation: f64, lm: f64, lmt: f64) -> f64 {
    fibre_velocity_and_slope(m, activation, lm, lmt).0
}

/// Fibre lengthening speed (m/s) from force balance at fibre length `l`, and its exact
/// derivative with respect to `l` (1/s), for the Newton solve in [`fibre_step_newton`]. Every
/// factor is differentiated where it is smooth (pennation, tendon strain, active and passive
/// force-length, the inverted force-velocity curve); a clamp contributes a zero derivative.
#[inline(always)]
pub fn fibre_velocity_and_slope(m: &MuscleDef, activation: f64, l: f64, lmt: f64) -> (f64, f64) {
    let (v, dv_dl, _) = fibre_velocity_partials(m, activation, l, lmt);
    (v, dv_dl)
}

/// The fibre velocity with its partial derivatives with respect to the fibre length `l` and
/// the musculotendon length `lmt`. Always inlined, so each caller pays for the outputs it uses
/// (the same arithmetic, so the same bits, whichever it is).
#[inline(always)]
fn fibre_velocity_partials(m: &MuscleDef, activation: f64, l: f64, lmt: f64) -> (f64, f64, f64) {
    let (lm, dlm, cos_a, dcos) = pennation(m, l);
    // Tendon length lt = lmt - lm cos(alpha): a longer fibre slackens the tendon.
    let dlt = -(cos_a + lm * dcos);
    let (ft, dft_de) = tendon_curve_and_slope(m, (lmt - lm * cos_a - m.lts) / m.lts);
    let dft = dft_de * dlt / m.lts;
    let ln = lm / m.lopt;
    let e = (-(ln - 1.0).powi(2) / m.gamma).exp();
    let (fl, dfl) = if e > 0.05 {
        (e, -2.0 * e * (ln - 1.0) / (m.gamma * m.lopt))
    } else {
        (0.05, 0.0)
    };
    let (fpe, dfpe_dln) = passive_and_slope(m, ln);
    let dfpe = dfpe_dln / m.lopt;
    let den = activation * fl;
    let fv = (ft / cos_a - fpe) / den;
    let dfv = (dft / cos_a - ft * dcos / (cos_a * cos_a) - dfpe) / den - fv * dfl / fl;
    let (v, dv_dfv) = inverse_force_velocity(m, activation, fv);
    let dfv_dlmt = dft_de / m.lts / cos_a / den;
    (v * m.lopt, dv_dfv * dfv * m.lopt * dlm, dv_dfv * dfv_dlmt * m.lopt)
}

/// How the tendon force that an implicit-Euler fibre step over `dt` ends at (fibre length `l`,
/// the step's root) changes with the musculotendon length `lmt`: `dT/dlmt` (N/m, before
/// strength scaling), with the fibre's own response included (implicit function theorem on
/// `g(l, lmt) = l - lm0 - dt v(l, lmt) = 0`). The tendon alone would give its own stiffness;
/// the fibre, which lengthens when pulled harder, makes it softer. This is the muscle's
/// stiffness that [`super::MuscleCoupling::Implicit`] hands to rapier's implicit joint springs.
pub fn tension_stiffness(m: &MuscleDef, activation: f64, l: f64, lmt: f64, dt: f64) -> f64 {
    let (_, dv_dl, dv_dlmt) = fibre_velocity_partials(m, activation, l, lmt);
    force_and_stiffness(m, l, lmt, dt, dv_dl, dv_dlmt).1
}

/// The normalised tendon force at fibre length `l` (as [`fibre_geometry`] computes it) and
/// the [`tension_stiffness`] there, from one pennation and tendon-curve evaluation.
#[inline(always)]
fn force_and_stiffness(m: &MuscleDef, l: f64, lmt: f64, dt: f64, dv_dl: f64, dv_dlmt: f64) -> (f64, f64) {
    let (lm, dlm, cos_a, dcos) = pennation(m, l);
    let (ft, dft_de) = tendon_curve_and_slope(m, (lmt - lm * cos_a - m.lts) / m.lts);
    let dl_dlmt = dt * dv_dlmt / (1.0 - dt * dv_dl);
    let dlt_dl = -(cos_a + lm * dcos) * dlm;
    (ft, (m.fmax * dft_de / m.lts * (1.0 + dlt_dl * dl_dlmt)).max(0.0))
}

fn passive(m: &MuscleDef, ln: f64) -> f64 {
    passive_and_slope(m, ln).0
}

/// Passive force-length (normalised) and its slope with respect to the normalised length.
#[inline(always)]
fn passive_and_slope(m: &MuscleDef, ln: f64) -> (f64, f64) {
    if ln > 1.0 {
        let x = (m.kpe * (ln - 1.0) / m.e0m).exp();
        ((x - 1.0) * m.inv_exp_kpe_m1, x * m.inv_exp_kpe_m1 * m.kpe / m.e0m)
    } else {
        (0.0, 0.0)
    }
}

/// How the runner solves each fibre's implicit-Euler step (`[runner] fibre_solver`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FibreSolver {
    /// Illinois regula falsi ([`fibre_step_regula_falsi`]): no derivatives, ~5.6 evaluations
    /// per solve. The solver of every run saved before Newton became the default, and of the
    /// `paper` preset before 2026-12-18: a learned gait is chaotic, so the two solvers' tiny
    /// root difference can turn a kept gait into a fall (docs/locomotion.md).
    RegulaFalsi,
    /// Newton with the exact derivative ([`fibre_step_newton`]), the default: the same root
    /// in fewer evaluations (faster; docs/runner.md), and the fibre's stiffness
    /// that [`crate::env::MuscleCoupling::Implicit`] needs comes from its last evaluation.
    #[default]
    Newton,
}

/// Advance the fibre length over `dt` by implicit Euler: the force-velocity damper in series
/// with the tendon is stiff, explicit steps would blow up. The residual
/// `g(l) = l - lm0 - dt * v(l)` rises monotonically with `l` (a shorter fibre stretches the
/// tendon and lengthens), negative at `0.2 lopt` and positive at `3 lopt`, so the root is
/// bracketed; the Illinois variant of regula falsi, started from the explicit-Euler guess,
/// converges superlinearly (~5.6 evaluations per solve on random gaits) and cannot leave the
/// bracket; a plain secant diverged on the tendon's kinks. [`FibreSolver::RegulaFalsi`];
/// the default [`fibre_step_newton`] is faster.
/// Returns the new fibre length and the tendon force (N, before strength scaling).
pub fn fibre_step_regula_falsi(m: &MuscleDef, activation: f64, lm0: f64, lmt: f64, dt: f64) -> (f64, f64) {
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

/// The implicit-Euler fibre step of [`fibre_step_regula_falsi`] by Newton with the exact
/// derivative, started from the previous substep's fibre speed `v0`, takes ~2.9 evaluations
/// on random gaits (the residual falls from ~1e-3 lopt to ~3e-6, then below the 1e-7 lopt
/// tolerance). A step that would leave the bracket, which shrinks with every evaluation's sign,
/// bisects instead, so the kinks of the tendon and force-velocity curves cannot make it
/// diverge. The same root to the tolerance as the regula falsi (~5.6 evaluations without
/// derivatives), at ~1.2x the runner's speed ([`FibreSolver::Newton`]).
/// Returns the new fibre length and the tendon force (N, before strength scaling).
pub fn fibre_step_newton(m: &MuscleDef, activation: f64, lm0: f64, v0: f64, lmt: f64, dt: f64) -> (f64, f64) {
    let (x, _) = newton_root(m, activation, lm0, v0, lmt, dt);
    let (_, _, ft) = fibre_geometry(m, x, lmt);
    (x, ft * m.fmax)
}

/// [`fibre_step_newton`] that also returns the step's [`tension_stiffness`], from the partial
/// derivatives of the solve's last evaluation (within the 1e-7 lopt tolerance of the root)
/// instead of another evaluation. Returns fibre length, tendon force and stiffness.
pub fn fibre_step_newton_with_stiffness(m: &MuscleDef, activation: f64, lm0: f64, v0: f64, lmt: f64, dt: f64) -> (f64, f64, f64) {
    let (x, (dv_dl, dv_dlmt)) = newton_root(m, activation, lm0, v0, lmt, dt);
    let (ft, k) = force_and_stiffness(m, x, lmt, dt, dv_dl, dv_dlmt);
    (x, ft * m.fmax, k)
}

/// The Newton iteration of [`fibre_step_newton`]: the root and the fibre velocity's partial
/// derivatives (by `l`, by `lmt`) at the last point evaluated.
#[inline(always)]
fn newton_root(m: &MuscleDef, activation: f64, lm0: f64, v0: f64, lmt: f64, dt: f64) -> (f64, (f64, f64)) {
    let (mut lo, mut hi) = (0.2 * m.lopt, 3.0 * m.lopt);
    // 1e-7 lopt (~10 nm): far below any physical effect.
    let tol = 1e-7 * m.lopt;
    let mut x = (lm0 + dt * v0).clamp(lo, hi);
    let mut partials = (0.0, 0.0);
    for _ in 0..50 {
        let (v, dv, dv_dlmt) = fibre_velocity_partials(m, activation, x, lmt);
        partials = (dv, dv_dlmt);
        let g = x - lm0 - dt * v;
        if g.abs() <= tol {
            break;
        }
        if g < 0.0 {
            lo = x;
        } else {
            hi = x;
        }
        if hi - lo <= 1e-12 * m.lopt {
            break;
        }
        let dg = 1.0 - dt * dv;
        let newton = x - g / dg;
        if dg > 0.0 && newton > lo && newton < hi {
            x = newton;
            // A Newton step this small leaves an error of about its square (times the
            // curvature, ~1/lopt here): accept it without another evaluation.
            if (g / dg).abs() <= tol {
                break;
            }
        } else {
            x = 0.5 * (lo + hi);
        }
    }
    (x, partials)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::runner::model::Model;
    use rand::Rng;

    /// States drawn over each muscle's working range: fibre 0.3-2 lopt, path lengths around the
    /// tendon's slack length, activations 0.01-1.
    fn states() -> Vec<(usize, f64, f64, f64)> {
        let m = Model::get();
        let mut rng = crate::util::rng(3, 0);
        (0..4000)
            .map(|k| {
                let i = k % m.muscles.len();
                let mus = &m.muscles[i];
                let l = mus.lopt * rng.random_range(0.3..2.0);
                let lmt = mus.lts * rng.random_range(0.95..1.08) + l * rng.random_range(0.8..1.0);
                (i, rng.random_range(0.01..1.0), l, lmt)
            })
            .collect()
    }

    /// The exact activation step against a fine RK4 integration of OpenSim's ODE (the time
    /// constant following the activation), rising and falling, from the floor to full.
    #[test]
    fn continuous_activation_is_opensims_ode_integrated_exactly() {
        let m = &Model::get().muscles[0];
        let dt = 0.01;
        let ode = |a: f64, u: f64| {
            let (a, u) = (a.clamp(m.min_activation, 1.0), u.clamp(m.min_activation, 1.0));
            let tau = if u > a {
                m.tau_act * (0.5 + 1.5 * a)
            } else {
                m.tau_deact / (0.5 + 1.5 * a)
            };
            (u - a) / tau
        };
        for (a0, u) in [
            (0.05, 1.0),
            (0.01, 0.5),
            (0.3, 0.31),
            (1.0, 0.0),
            (0.6, 0.05),
            (0.5, 0.5),
            (0.05, 0.0),
        ] {
            let n = 20_000;
            let h = dt / n as f64;
            let (mut a, mut integral) = (a0, 0.0);
            for _ in 0..n {
                let k1 = ode(a, u);
                let k2 = ode(a + 0.5 * h * k1, u);
                let k3 = ode(a + 0.5 * h * k2, u);
                let k4 = ode(a + h * k3, u);
                let next = a + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
                integral += 0.5 * h * (a + next);
                a = next;
            }
            let (end, mean) = activation_step_continuous(m, a0, u, dt);
            assert!((end - a).abs() < 1e-9, "a0 {a0} u {u}: {end} vs {a}");
            assert!(
                (mean - integral / dt).abs() < 1e-7,
                "a0 {a0} u {u}: mean {mean} vs {}",
                integral / dt
            );
        }
        // The excitation is clamped to the floor: without it, a muscle at rest would decay below.
        assert_eq!(activation_step_continuous(m, 0.01, 0.0, dt).0, 0.01);
    }

    #[test]
    fn fibre_velocity_slope_matches_central_differences() {
        let m = Model::get();
        let mut checked = 0;
        for (i, a, l, lmt) in states() {
            let mus = &m.muscles[i];
            let h = 1e-7 * mus.lopt;
            let (v, dv) = fibre_velocity_and_slope(mus, a, l, lmt);
            assert_eq!(v, fibre_velocity(mus, a, l, lmt));
            let (vp, vm) = (fibre_velocity(mus, a, l + h, lmt), fibre_velocity(mus, a, l - h, lmt));
            let fd = (vp - vm) / (2.0 * h);
            // A kink (tendon slack, force-velocity extrapolation, clamps) inside [l-h, l+h]
            // makes the two one-sided slopes differ: skip those points.
            let (right, left) = ((vp - v) / h, (v - vm) / h);
            if (right - left).abs() > 1e-3 * (1.0 + fd.abs()) {
                continue;
            }
            assert!(
                (dv - fd).abs() <= 1e-4 * (1.0 + fd.abs()),
                "{}: a {a} l {l} lmt {lmt}: slope {dv} vs {fd}",
                mus.name
            );
            checked += 1;
        }
        assert!(checked > 3000, "only {checked} smooth points");
    }

    #[test]
    fn newton_fibre_step_solves_implicit_euler_like_regula_falsi() {
        let m = Model::get();
        let dt = 0.005;
        let mut rng = crate::util::rng(4, 0);
        for (i, a, l0, lmt) in states() {
            let mus = &m.muscles[i];
            let v0 = rng.random_range(-3.0..3.0) * mus.lopt * mus.vmax;
            let (l, ft) = fibre_step_newton(mus, a, l0, v0, lmt, dt);
            let g = l - l0 - dt * fibre_velocity(mus, a, l, lmt);
            // The root, or a bracket end when the root lies outside [0.2, 3] lopt.
            let at_end = (l - 0.2 * mus.lopt).abs() < 1e-9 || (l - 3.0 * mus.lopt).abs() < 1e-9;
            assert!(g.abs() <= 1e-7 * mus.lopt || at_end, "{}: residual {g}", mus.name);
            assert!(ft.is_finite() && ft >= 0.0);
            // The root depends neither on the warm start nor on the method.
            let (l_cold, _) = fibre_step_newton(mus, a, l0, 0.0, lmt, dt);
            let (l_rf, ft_rf) = fibre_step_regula_falsi(mus, a, l0, lmt, dt);
            assert!((l - l_cold).abs() <= 1e-6 * mus.lopt, "{}: {l} vs {l_cold}", mus.name);
            assert!((l - l_rf).abs() <= 1e-6 * mus.lopt, "{}: {l} vs {l_rf}", mus.name);
            assert!((ft - ft_rf).abs() <= 1e-3 * (1.0 + ft_rf), "{}: {ft} vs {ft_rf}", mus.name);
        }
    }

    /// The implicit coupling's muscle stiffness is the derivative of the fibre step's tendon
    /// force by the path length: compared with central differences of whole steps (each
    /// solved afresh), and Newton's by-product with a fresh evaluation at the root.
    #[test]
    fn tension_stiffness_matches_central_differences_of_the_fibre_step() {
        let m = Model::get();
        let dt = 0.01;
        let (mut checked, mut taut) = (0, 0);
        for (i, a, l0, lmt) in states() {
            let mus = &m.muscles[i];
            let (l, ft, k_newton) = fibre_step_newton_with_stiffness(mus, a, l0, 0.0, lmt, dt);
            let k = tension_stiffness(mus, a, l, lmt, dt);
            assert!(k >= 0.0 && k.is_finite(), "{}: stiffness {k}", mus.name);
            assert!((k_newton - k).abs() <= 1e-3 * (1.0 + k), "{}: {k_newton} vs {k}", mus.name);
            let h = 1e-4;
            let force = |lmt: f64| fibre_step_newton(mus, a, l0, 0.0, lmt, dt).1;
            let (fp, fm) = (force(lmt + h), force(lmt - h));
            let fd = (fp - fm) / (2.0 * h);
            // Skip kinks (tendon going slack, clamps) inside the difference's span.
            let (right, left) = ((fp - ft) / h, (ft - fm) / h);
            if (right - left).abs() > 0.02 * (1.0 + fd.abs()) {
                continue;
            }
            assert!(
                (k - fd).abs() <= 0.01 * (1.0 + fd.abs()),
                "{}: a {a} lmt {lmt}: {k} vs {fd} N/m",
                mus.name
            );
            checked += 1;
            taut += usize::from(k > 100.0);
        }
        assert!(checked > 3000, "only {checked} smooth points");
        assert!(taut > 1000, "only {taut} points with a taut tendon");
    }
}
