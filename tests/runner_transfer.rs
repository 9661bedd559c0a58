//! The runner against OpenSim on real agents' excitations: the open-loop rollouts of
//! `assets/opensim-agents/` (recorded by `python -m musclepat.opensim record` from one
//! difficulty-0 episode of each shipped agent; docs/opensim.md) replayed through `env compare`'s
//! divergence marks. The default physics is held to what it measured when the rollouts were
//! recorded; the goal for the physics that transfers is the ignored test.
use musclepat::env::RunnerConfig;
use musclepat::env::runner::divergence::{GOAL_RMS, RMS_STEPS};
use musclepat::env::runner::reference::{Comparison, compare_dir};
use std::path::Path;

fn compare(cfg: &RunnerConfig) -> Comparison {
    compare_dir(cfg, &Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/opensim-agents")).unwrap()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn every_agent_rollout_is_measured_on_every_mark() {
    let c = compare(&RunnerConfig::default());
    assert!(c.rollouts.len() >= 20, "{} rollouts", c.rollouts.len());
    // Sprinters, joggers, a first-stage PPO agent and DQNs over patterns.
    for kind in [
        "sprint_seed",
        "paper_seed",
        "ppo-bernoulli_seed",
        "dqn-paper_seed",
        "sprint-ddpg_seed",
    ] {
        assert!(c.rollouts.iter().any(|r| r.name.starts_with(kind)), "no {kind} rollout");
    }
    for r in &c.rollouts {
        let d = &r.divergence;
        assert!(d.steps >= RMS_STEPS, "{}: {} steps", r.name, d.steps);
        assert!(d.joint_rms_0_3s.is_finite() && d.joint_rms_0_3s > 0.0, "{}", r.name);
        // A rollout stops 11 steps after OpenSim's fall, so a fall mark is always decidable.
        if let Some(f) = d.fall_step[0] {
            assert!(d.steps >= f + 11 || d.steps == 300, "{}: fall {f}, {} steps", r.name, d.steps);
        }
    }
    let t = c.divergence_table();
    assert!(t.contains("every mark holds on") && t.contains("sprint_seed_0-best"), "{t}");
}

#[test]
fn the_default_physics_keeps_its_measured_divergence() {
    // Measured 2026-12-25 (docs/opensim.md): a change of the physics that widens the gap shows
    // here; one that closes it tightens these.
    let c = compare(&RunnerConfig::default());
    let rms: Vec<f64> = c.rollouts.iter().map(|r| r.divergence.joint_rms_0_3s).collect();
    let falls = c.rollouts.iter().filter(|r| r.divergence.fall_holds()).count();
    let every = c.rollouts.iter().filter(|r| r.divergence.holds()).count();
    assert!(median(rms.clone()) < MEDIAN_RMS_BOUND, "median RMS {}", median(rms));
    assert!(falls >= FALLS_AGREE_AT_LEAST, "falls agree on {falls}");
    assert!(every >= EVERY_MARK_AT_LEAST, "every mark holds on {every}");
    // The physics of 2026-12-24 parted further on every count (median 0.055 rad, falls 10, marks 0).
    let old = compare(&RunnerConfig::default().on_physics_of_2026_12_24());
    let old_median = median(old.rollouts.iter().map(|r| r.divergence.joint_rms_0_3s).collect());
    let old_every = old.rollouts.iter().filter(|r| r.divergence.holds()).count();
    assert!(
        old_median > 0.05 && old_every < every,
        "2026-12-24: median {old_median}, every mark on {old_every}"
    );
}

#[test]
fn the_heel_releasing_the_toe_closes_the_open_loop_speed_gap() {
    // Measured 2026-12-25 (docs/opensim.md, "The heel releases the toe"), at 4 substeps: each
    // sphere on its own runs 8% further in the first second than OpenSim (median of the
    // rollouts that stand to 1 s) and holds every mark on 13 of 29; Simbody's release, 0.6%
    // and 16 of 29.
    use musclepat::env::runner::FootRelease;
    let at = |release| {
        let c = compare(&RunnerConfig {
            substeps: 4,
            foot_release: release,
            ..RunnerConfig::default()
        });
        let ratios: Vec<f64> = c
            .rollouts
            .iter()
            .filter_map(|r| r.divergence.pelvis_x_1s)
            .filter(|[theirs, _]| *theirs != 0.0)
            .map(|[theirs, ours]| ours / theirs)
            .collect();
        let every = c.rollouts.iter().filter(|r| r.divergence.holds()).count();
        let falls = c.rollouts.iter().filter(|r| r.divergence.fall_holds()).count();
        (median(ratios), every, falls)
    };
    let (own_ratio, own_every, own_falls) = at(FootRelease::PerSphere);
    let (ratio, every, falls) = at(FootRelease::Simbody);
    assert!(own_ratio > 1.05, "per sphere: pelvis x at 1 s {own_ratio} of OpenSim's");
    assert!((ratio - 1.0).abs() < 0.02, "simbody: pelvis x at 1 s {ratio} of OpenSim's");
    assert!(
        every >= 15 && every > own_every && falls > own_falls,
        "every mark {every} (per sphere {own_every}), falls {falls} ({own_falls})"
    );
}

/// The default's median joint RMS over 0.3 s, 0.0333 rad (29 rollouts), with a margin.
const MEDIAN_RMS_BOUND: f64 = 0.036;
/// Rollouts whose falls agree within 10 steps on the default (13 of 29), less one.
const FALLS_AGREE_AT_LEAST: usize = 12;
/// Rollouts within every mark on the default (12 of 29), less one.
const EVERY_MARK_AT_LEAST: usize = 11;

#[test]
#[ignore = "the goal of issue 62 (the physics that transfers); fails today: cargo test --release --test runner_transfer -- --ignored"]
fn the_physics_transfers_on_every_agent_rollout() {
    let c = compare(&RunnerConfig::default());
    let failing: Vec<String> = c
        .rollouts
        .iter()
        .filter(|r| !r.divergence.holds())
        .map(|r| format!("{} (rms {:.3} rad, goal {GOAL_RMS})", r.name, r.divergence.joint_rms_0_3s))
        .collect();
    assert!(
        failing.is_empty(),
        "{} of {} rollouts miss a mark: {}",
        failing.len(),
        c.rollouts.len(),
        failing.join(", ")
    );
}
