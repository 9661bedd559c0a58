//! The harvester and the pattern library: known counts from synthetic actor outputs, folding,
//! statistics, merge laws (proptest), file validation, and harvesting real runs and CSVs.
use musclepat::harvest::{self, Expansion, HarvestConfig, Pattern, PatternLibrary, Source, View};
use proptest::prelude::*;
use std::path::PathBuf;

fn names() -> Vec<String> {
    musclepat::env::runner::muscle_names()
}

fn source(id: &str) -> Source {
    Source::new(id, "actions", id)
}

/// Outputs that binarize to `p`, saturated except for muscle 17 (0.3 or 0.7).
fn outputs(p: Pattern, soft_last: bool) -> Vec<f32> {
    let mut v: Vec<f32> = p.excitations().iter().map(|&x| if x > 0.5 { 0.99 } else { 0.01 }).collect();
    if soft_last {
        v[17] = if p.get(17) { 0.7 } else { 0.3 };
    }
    v
}

const P1: &str = "110100001101001110";
const P5: &str = "101001110110100001";
const P2: &str = "110100001100000110";
const P9: &str = "000000001101001001";

#[test]
fn synthetic_outputs_give_known_counts_and_statistics() {
    let mut lib = PatternLibrary::new(names(), 0.5).unwrap();
    lib.add_source(source("a")).unwrap();
    lib.add_source(source("b")).unwrap();
    let plan = [(P1, 50u64, "a"), (P5, 30, "b"), (P2, 15, "a"), (P9, 1, "b")];
    for (text, n, src) in plan {
        let p: Pattern = text.parse().unwrap();
        for k in 0..n {
            let got = lib.record(src, (k % 3) as u32, &outputs(p, k % 2 == 0)).unwrap();
            assert_eq!(got, p);
        }
    }
    assert_eq!(lib.total_steps(), 96);
    assert_eq!(lib.count(&P1.parse().unwrap()), 50);
    assert_eq!(lib.entry(&P2.parse().unwrap()).unwrap().sources["a"].episodes.len(), 3);
    let st = lib.stats();
    assert_eq!((st.unique, st.singletons), (4, 1));
    // The paper's patterns 1 and 5 are mirrors: folded, they are one pattern of 80 steps.
    assert_eq!(st.folded_unique, 3);
    let folded = lib.ranked(View::Folded);
    assert_eq!((folded[0].pattern.as_str(), folded[0].count), (P1, 80));
    assert!((folded[0].percent - 100.0 * 80.0 / 96.0).abs() < 1e-9);
    // Per-leg halves of the four patterns: 110100001, 101001110, 100000110, 000000001, 101001001.
    assert_eq!(st.legs_unique, 5);
    assert!((st.top8_share - 1.0).abs() < 1e-12);
    assert!((lib.top_share(View::Raw, 1) - 50.0 / 96.0).abs() < 1e-12);
    let ranked = lib.ranked(View::Raw);
    assert_eq!(ranked.iter().map(|r| r.count).collect::<Vec<_>>(), vec![50, 30, 15, 1]);
    assert!((ranked.last().unwrap().cumulative_percent - 100.0).abs() < 1e-9);
    // Saturation: muscle 17 was soft on every other step, the other 17 always saturated.
    let sat = lib.saturation().unwrap();
    let soft = [50u64, 30, 15, 1].iter().map(|n| n.div_ceil(2)).sum::<u64>();
    assert_eq!(sat.near_binary[17], 96 - soft);
    assert!(sat.near_binary[..17].iter().all(|&c| c == 96));
    assert!((st.saturation.unwrap() - (17.0 * 96.0 + (96 - soft) as f64) / (18.0 * 96.0)).abs() < 1e-12);
    assert_eq!(lib.sources()["a"].steps, 65);
}

#[test]
fn rank_frequency_fit_recovers_a_zipf_exponent() {
    let mut lib = PatternLibrary::new(names(), 0.5).unwrap();
    lib.add_source(source("z")).unwrap();
    for rank in 1..=60u32 {
        let n = (5000.0 * (rank as f64).powf(-1.3)).round() as u64;
        let p = Pattern::new(rank, 18).unwrap();
        for _ in 0..n.max(1) {
            lib.record("z", 0, &outputs(p, false)).unwrap();
        }
    }
    let fit = lib.power_law_fit(View::Raw).unwrap();
    assert!((fit.exponent - 1.3).abs() < 0.05, "exponent {}", fit.exponent);
    assert!(fit.r_squared > 0.99, "R^2 {}", fit.r_squared);
    let st = lib.stats();
    assert!((st.pareto_exponent.unwrap() - fit.exponent).abs() < 1e-12);
}

#[test]
fn action_sets_widen_by_mirrors_and_leg_products() {
    let mut lib = PatternLibrary::new(names(), 0.5).unwrap();
    lib.add_source(source("s")).unwrap();
    for t in [P1, P1, P5, P2] {
        lib.record("s", 0, &outputs(t.parse().unwrap(), false)).unwrap();
    }
    let base = lib.action_set(None, Expansion::None).unwrap();
    assert_eq!(base[0].to_string(), P1, "most frequent first");
    assert_eq!(base.len(), 3);
    // P1 and P5 are each other's mirrors; only P2's mirror is new.
    assert_eq!(lib.action_set(None, Expansion::Mirrors).unwrap().len(), 4);
    // Leg halves: 110100001, 101001110, 100000110 -> 3 x 3 combinations.
    let prod = lib.action_set(None, Expansion::LegProduct).unwrap();
    assert_eq!(prod.len(), 9);
    assert_eq!(lib.action_set(Some(1), Expansion::None).unwrap().len(), 1);
    let empty = PatternLibrary::new(names(), 0.5).unwrap();
    assert!(empty.action_set(None, Expansion::None).is_err());
}

fn arb_library(tag: &'static str) -> impl Strategy<Value = PatternLibrary> {
    (
        1usize..4,
        prop::collection::vec((0u32..40, 0u32..3, 0usize..3), 0..60),
        any::<bool>(),
    )
        .prop_map(move |(n_src, steps, partial)| {
            let mut lib = PatternLibrary::new(names(), 0.5).unwrap();
            let ids: Vec<String> = (0..n_src).map(|i| format!("{tag}{i}")).collect();
            for id in &ids {
                lib.add_source(source(id)).unwrap();
            }
            for (bits, ep, s) in steps {
                let p = Pattern::new(bits * 2654435761 % (1 << 18), 18).unwrap();
                lib.record(&ids[s % n_src], ep, &outputs(p, ep == 1)).unwrap();
            }
            if partial {
                let printed = PatternLibrary::from_counts(
                    names(),
                    0.5,
                    &[(P1.parse().unwrap(), 3)],
                    10,
                    source(&format!("{tag}-printed")),
                    tag,
                )
                .unwrap();
                lib = lib.merge(&printed).unwrap();
            }
            lib
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn merge_is_commutative_and_associative(a in arb_library("a"), b in arb_library("b"), c in arb_library("c")) {
        let ab = a.merge(&b).unwrap();
        prop_assert_eq!(&ab, &b.merge(&a).unwrap());
        let ab_c = ab.merge(&c).unwrap();
        let a_bc = a.merge(&b.merge(&c).unwrap()).unwrap();
        prop_assert_eq!(&ab_c, &a_bc);
        prop_assert_eq!(ab_c.total_steps(), a.total_steps() + b.total_steps() + c.total_steps());
        // ... and survives a save/load round trip unchanged.
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("m.json");
        ab_c.save(&f).unwrap();
        prop_assert_eq!(PatternLibrary::load(&f).unwrap(), ab_c);
    }
}

#[test]
fn merge_refuses_what_would_be_wrong() {
    let mut a = PatternLibrary::new(names(), 0.5).unwrap();
    a.add_source(source("x")).unwrap();
    let b = a.clone();
    assert!(a.merge(&b).unwrap_err().to_string().contains("count it twice"));
    let c = PatternLibrary::new(names(), 0.6).unwrap();
    assert!(a.merge(&c).unwrap_err().to_string().contains("binarized at"));
    let d = PatternLibrary::new((0..4).map(|i| i.to_string()).collect(), 0.5).unwrap();
    assert!(a.merge(&d).unwrap_err().to_string().contains("different muscles"));
}

#[test]
fn loading_names_the_file_and_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let good = harvest::paper_top8().unwrap();
    let f = dir.path().join("lib.json");
    good.save(&f).unwrap();
    assert_eq!(PatternLibrary::load(&f).unwrap(), good);
    let text = std::fs::read_to_string(&f).unwrap();
    let cases = [
        (
            text.replace("\"110100001101001110\"", "\"11010000110100111\""),
            "patterns[0].pattern",
        ),
        (
            text.replace("\"110100001101001110\"", "\"11010000110100111x\""),
            "patterns[0].pattern",
        ),
        (text.replace("musclepat-pattern-library", "something-else"), "format"),
        (text.replace("\"version\": 1", "\"version\": 7"), "version"),
        (text.replace("\"total_steps\": 1000", "\"total_steps\": 100"), "total_steps"),
        (text.replace("\"partial\": true", "\"partial\": false"), "total_steps"),
        (text.replace("\"hamstrings_r\",", ""), "muscles"),
        (
            text.replacen("\"paper:melnik2017-table\": {", "\"paper:other\": {", 1),
            "unknown source",
        ),
        (text[..text.len() / 2].to_string(), "not JSON"),
    ];
    for (i, (bad, field)) in cases.iter().enumerate() {
        assert_ne!(bad, &text, "case {i} did not change the file");
        let p = dir.path().join(format!("bad{i}.json"));
        std::fs::write(&p, bad).unwrap();
        let err = format!("{:#}", PatternLibrary::load(&p).unwrap_err());
        assert!(err.contains(&p.display().to_string()), "case {i}: {err}");
        assert!(err.contains(field), "case {i}: expected {field:?} in {err}");
    }
    let missing = format!("{:#}", PatternLibrary::load(&dir.path().join("nope.json")).unwrap_err());
    assert!(missing.contains("nope.json"), "{missing}");
}

#[test]
fn shipped_paper_top8_matches_the_paper() {
    let f = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("patterns/paper-top8.json");
    let lib = PatternLibrary::load(&f).unwrap();
    assert_eq!(lib, harvest::paper_top8().unwrap());
    assert!(lib.is_partial());
    let st = lib.stats();
    assert_eq!(st.unique, 8);
    assert!((st.top8_share - 0.31).abs() < 1e-9, "the paper's top 8 cover 31.0%");
    assert_eq!(lib.ranked(View::Raw)[0].pattern, P1);
    assert!((lib.ranked(View::Raw)[0].percent - 8.1).abs() < 1e-9);
}

#[test]
fn harvest_from_action_csvs() {
    let dir = tempfile::tempdir().unwrap();
    let f1 = dir.path().join("ep1.csv");
    let f2 = dir.path().join("ep2.csv");
    let row = |p: &str| {
        outputs(p.parse().unwrap(), false)
            .iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    std::fs::write(&f1, format!("{}\n{}\n{}\n", names().join(","), row(P1), row(P1))).unwrap();
    std::fs::write(&f2, format!("{}\n", row(P5))).unwrap();
    let lib = harvest::harvest_actions(&[f1.clone(), f2.clone()], 0.5).unwrap();
    assert_eq!(lib.total_steps(), 3);
    assert_eq!(lib.count(&P1.parse().unwrap()), 2);
    assert_eq!(lib.sources().len(), 2);
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, format!("{}\n0.1,0.2\n", row(P1))).unwrap();
    let err = format!("{:#}", harvest::harvest_actions(&[bad], 0.5).unwrap_err());
    assert!(
        err.contains("bad.csv") && err.contains("line 2 has 2 numbers") && err.contains("expected 18"),
        "{err}"
    );
    // A 2-column file is refused at its first row, not saved as a 2-muscle library.
    let narrow = dir.path().join("narrow.csv");
    std::fs::write(&narrow, "a,b\n0.1,0.9\n").unwrap();
    let err = format!("{:#}", harvest::harvest_actions(&[narrow], 0.5).unwrap_err());
    assert!(err.contains("narrow.csv: line 2 has 2 numbers, expected 18"), "{err}");
    let nan = dir.path().join("nan.csv");
    std::fs::write(&nan, format!("{}\n", row(P1).replacen("0.99", "NaN", 1))).unwrap();
    let err = format!("{:#}", harvest::harvest_actions(&[nan], 0.5).unwrap_err());
    assert!(err.contains("nan.csv") && err.contains("NaN"), "{err}");
}

/// A briefly trained runner agent is harvested; the library does not depend on how many
/// threads shared the episodes, and counts every decision.
#[test]
fn harvest_of_a_trained_runner_agent_is_thread_count_independent() {
    musclepat::init_threads();
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = musclepat::ddpg::TrainConfig {
        env: "runner".into(),
        total_steps: 300,
        checkpoint_every: 100,
        ..Default::default()
    };
    cfg.ddpg.learning_starts = 100;
    cfg.ddpg.action_repeat = 2;
    musclepat::ddpg::train(&cfg, dir.path(), false, false).unwrap();
    let run = |threads| {
        harvest::harvest_runs(
            &[dir.path().to_path_buf()],
            &HarvestConfig {
                episodes: 4,
                difficulty: Some(2),
                threads: Some(threads),
                ..Default::default()
            },
            musclepat::agent::DOOR,
        )
        .unwrap()
    };
    let one = run(1);
    let two = run(2);
    assert_eq!(one.library, two.library);
    assert_eq!(one.library.total_steps(), one.steps);
    assert!(one.steps >= 4, "at least one decision per episode");
    let src = one.library.sources().values().next().unwrap();
    assert_eq!((src.episodes, src.difficulty, src.action_repeat), (4, Some(2), Some(2)));
    assert!(one.library.saturation().is_some());
    // Counting is cheap next to the actor and the env.
    assert!(
        one.count_s < one.actor_s + one.env_s,
        "count {} s vs actor+env {} s",
        one.count_s,
        one.actor_s + one.env_s
    );
    let err = harvest::harvest_runs(&[dir.path().join("missing")], &HarvestConfig::default(), musclepat::agent::DOOR).unwrap_err();
    assert!(err.to_string().contains("missing"), "{err}");

    // Per-episode statistics: 4 episodes, their steps adding up to the library's.
    let lib = &one.library;
    let per = lib.per_episode_stats().expect("a new harvest keeps per-episode counts");
    assert_eq!(per.episodes, 4);
    assert!((per.steps.mean * 4.0 - lib.total_steps() as f64).abs() < 1e-9);
    assert!(per.unique.mean <= lib.len() as f64 && per.unique.mean >= 1.0);
    // They survive the file, and a file without them (an earlier version) has none.
    let path = dir.path().join("lib.json");
    lib.save(&path).unwrap();
    let back = PatternLibrary::load(&path).unwrap();
    assert_eq!(&back, lib);
    let text = std::fs::read_to_string(&path).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut old = v.clone();
    for p in old["patterns"].as_array_mut().unwrap() {
        for sc in p["sources"].as_object_mut().unwrap().values_mut() {
            sc.as_object_mut().unwrap().remove("per_episode");
        }
    }
    assert!(PatternLibrary::from_json(&old.to_string()).unwrap().per_episode_stats().is_none());
    // Counts that do not add up are refused, naming the field.
    let mut bad = v.clone();
    let sc = bad["patterns"][0]["sources"].as_object_mut().unwrap().values_mut().next().unwrap();
    let ep = sc["per_episode"].as_object().unwrap().keys().next().unwrap().clone();
    sc["per_episode"][&ep] = serde_json::json!(999_999);
    let err = format!("{:#}", PatternLibrary::from_json(&bad.to_string()).unwrap_err());
    assert!(err.contains("per_episode"), "{err}");

    // Per control step: every decision counts as the 2 control steps it is held.
    let ctl = harvest::harvest_runs(
        &[dir.path().to_path_buf()],
        &HarvestConfig {
            episodes: 4,
            difficulty: Some(2),
            per: musclepat::harvest::StepUnit::ControlStep,
            ..Default::default()
        },
        musclepat::agent::DOOR,
    )
    .unwrap()
    .library;
    assert_eq!(ctl.total_steps(), 2 * lib.total_steps());
    assert_eq!(ctl.len(), lib.len());
    let src = ctl.sources().values().next().unwrap();
    assert_eq!(src.unit, Some(musclepat::harvest::StepUnit::ControlStep));
    let a = ctl.at_steps(40, musclepat::harvest::StepUnit::ControlStep).unwrap();
    let b = lib.at_steps(40, musclepat::harvest::StepUnit::ControlStep).unwrap();
    assert_eq!((a.decisions, b.decisions), (40, 20));
    assert!(lib.merge(&ctl).unwrap_err().to_string().contains("per control step"));
}

/// Hurlbert's formula against brute force: every sample of n steps of a small library, without
/// replacement, enumerated as index subsets.
#[test]
fn rarefaction_matches_enumeration_of_every_sample() {
    use musclepat::harvest::rarefaction::{expected_top_share, expected_unique};
    let counts = [4u64, 2, 1, 1, 3];
    let steps: Vec<usize> = counts
        .iter()
        .enumerate()
        .flat_map(|(i, &c)| std::iter::repeat_n(i, c as usize))
        .collect();
    let total = steps.len();
    for n in 1..=total {
        let (mut sum, mut samples) = (0.0f64, 0u64);
        for mask in 0u32..(1 << total) {
            if mask.count_ones() as usize != n {
                continue;
            }
            let mut seen = [false; 5];
            for (j, &s) in steps.iter().enumerate() {
                if mask >> j & 1 == 1 {
                    seen[s] = true;
                }
            }
            sum += seen.iter().filter(|&&x| x).count() as f64;
            samples += 1;
        }
        let brute = sum / samples as f64;
        let exact = expected_unique(&counts, n as u64);
        assert!((brute - exact).abs() < 1e-9, "n = {n}: enumeration {brute}, formula {exact}");
    }
    // The whole library is its own only sample; a sample of one step has one pattern.
    assert_eq!(expected_top_share(&counts, total as u64, 8, 10).unwrap(), 1.0);
    assert_eq!(expected_top_share(&counts, 1, 8, 10).unwrap(), 1.0);
    // Top 1 of 2-step samples: 1/2 when the steps differ, 1 when they match.
    let pairs = (total * (total - 1) / 2) as f64;
    let same: f64 = counts.iter().map(|&c| (c * c.saturating_sub(1) / 2) as f64).sum();
    let want = (same + 0.5 * (pairs - same)) / pairs;
    let got = expected_top_share(&counts, 2, 1, 20_000).unwrap();
    assert!((got - want).abs() < 0.01, "top-1 share of 2 steps: {got} vs {want}");
}

#[test]
fn at_steps_converts_control_steps_by_the_action_repeat() {
    let lib =
        musclepat::harvest::PatternLibrary::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("patterns/paper-pipeline.json"))
            .unwrap();
    let a = lib.at_steps(1000, musclepat::harvest::StepUnit::ControlStep).unwrap();
    assert_eq!(a.decisions, 250, "the paper pipeline harvested with action repeat 4");
    let b = lib.at_steps(250, musclepat::harvest::StepUnit::Decision).unwrap();
    assert_eq!(a.unique_at_steps, b.unique_at_steps);
    assert!(a.unique_at_steps < lib.len() as f64 && a.unique_at_steps > 1.0);
    let top8 = musclepat::harvest::paper_top8().unwrap();
    assert!(
        top8.at_steps(1000, musclepat::harvest::StepUnit::ControlStep)
            .unwrap_err()
            .to_string()
            .contains("partial")
    );
}

#[test]
fn committed_libraries_hold_no_absolute_path_and_harvests_record_relative_ones() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("patterns");
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let lib = musclepat::harvest::PatternLibrary::load(&p).unwrap();
        for s in lib.sources().values() {
            for v in [Some(&s.id), Some(&s.path), s.checkpoint.as_ref()].into_iter().flatten() {
                let bare = v.split_once(':').map_or(v.as_str(), |(_, rest)| rest);
                assert!(!bare.starts_with('/'), "{}: absolute path {v:?}", p.display());
            }
        }
    }
    let cwd = std::env::current_dir().unwrap();
    assert_eq!(
        musclepat::harvest::portable(&cwd.join("runs/a/best")),
        std::path::Path::new("runs/a/best")
    );
    assert_eq!(
        musclepat::harvest::portable(std::path::Path::new("/elsewhere/x")),
        std::path::Path::new("/elsewhere/x")
    );
}

#[test]
fn source_shares_attribute_decisions_to_the_sources_holding_their_patterns() {
    let mut lib = PatternLibrary::new(names(), 0.5).unwrap();
    lib.add_source(source("a")).unwrap();
    lib.add_source(source("b")).unwrap();
    for (src, t) in [("a", P1), ("a", P2), ("b", P2), ("b", P5)] {
        lib.record(src, 0, &outputs(t.parse().unwrap(), false)).unwrap();
    }
    let p = |t: &str| t.parse::<Pattern>().unwrap();
    // 6 decisions on P1 (a only), 2 on P2 (both), 1 on P5 (b only), 1 on P9 (neither).
    let shares = lib.source_shares(&[(p(P1), 6), (p(P2), 2), (p(P5), 1), (p(P9), 1)]);
    let got: Vec<(&str, f64)> = shares.iter().map(|(k, v)| (k.as_str(), (v * 10.0).round() / 10.0)).collect();
    assert_eq!(got, [("a", 0.6), ("b", 0.1), ("not in library", 0.1), ("shared", 0.2)]);
}

/// `harvest --reset-noise`: at difficulty 0 the 2017 start repeats one trajectory, so two
/// episodes count every pattern twice; from perturbed starts they are two trajectories.
#[test]
fn harvest_from_perturbed_starts_meets_more_than_one_trajectory() {
    musclepat::init_threads();
    let agent = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("agents/quick/seed_1");
    let run = |noise| {
        harvest::harvest_runs(
            std::slice::from_ref(&agent),
            &HarvestConfig {
                episodes: 2,
                reset_noise_scale: noise,
                threads: Some(1),
                ..Default::default()
            },
            musclepat::agent::DOOR,
        )
    };
    let plain = run(None).unwrap().library;
    assert!(
        plain.patterns().iter().all(|p| plain.count(p) % 2 == 0),
        "the 2017 start twice: even counts"
    );
    let noisy = run(Some(0.005)).unwrap().library;
    assert!(
        noisy.patterns().iter().any(|p| noisy.count(p) % 2 == 1),
        "two perturbed starts: two trajectories"
    );
    let err = run(Some(-1.0)).unwrap_err().to_string();
    assert!(err.contains("harvest --reset-noise"), "{err}");
}
