//! Every figure, generated from small real inputs: the file decodes, has the expected size and
//! is not blank; bad inputs are errors.
use musclepat::figures;
use musclepat::harvest::{self, HarvestConfig, PatternLibrary, View};
use std::path::{Path, PathBuf};

/// Share of pixels that are not (near) white.
fn ink(path: &Path, w: u32, h: u32) -> f64 {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{} does not decode: {e}", path.display()))
        .to_rgb8();
    assert_eq!(img.dimensions(), (w, h), "{}", path.display());
    let dark = img.pixels().filter(|p| p.0.iter().any(|&c| c < 200)).count();
    dark as f64 / (w * h) as f64
}

fn runner_run(root: &Path) -> PathBuf {
    musclepat::init_threads();
    let run = root.join("run");
    let mut t = musclepat::ddpg::TrainConfig {
        env: "runner".into(),
        total_steps: 300,
        checkpoint_every: 100,
        ..Default::default()
    };
    t.ddpg.learning_starts = 100;
    musclepat::ddpg::train_many(&t, &[0, 1], &run, false, false).unwrap();
    run
}

#[test]
fn library_figures_pareto_and_table() {
    let dir = tempfile::tempdir().unwrap();
    let lib = harvest::paper_top8().unwrap();
    for view in [View::Raw, View::Folded, View::Legs] {
        let png = dir.path().join(format!("pareto_{view:?}.png"));
        figures::pareto::plot(&lib, view, &png).unwrap();
        let share = ink(&png, 1400, 560);
        assert!(share > 0.02, "{view:?}: only {share} of the pixels drawn");
    }
    let svg = dir.path().join("pareto.svg");
    figures::pareto::plot(&lib, View::Raw, &svg).unwrap();
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg") && text.contains("Rank-frequency"));
    let (md, csv) = figures::table::write(&lib, View::Raw, Some(3), &dir.path().join("t.md")).unwrap();
    let md = std::fs::read_to_string(md).unwrap();
    assert!(
        md.contains("| 1 | `110100001101001110` | 8.1 | 8.1 |") && !md.contains("| 4 |"),
        "{md}"
    );
    assert_eq!(std::fs::read_to_string(csv).unwrap().lines().count(), 4);
    // Bad input: an empty library, an unknown extension.
    let empty = PatternLibrary::new(musclepat::env::runner::muscle_names(), 0.5).unwrap();
    assert!(
        figures::pareto::plot(&empty, View::Raw, &dir.path().join("e.png"))
            .unwrap_err()
            .to_string()
            .contains("empty")
    );
    assert!(figures::table::write(&empty, View::Raw, None, &dir.path().join("e.md")).is_err());
    let err = format!(
        "{:#}",
        figures::pareto::plot(&lib, View::Raw, &dir.path().join("p.jpg")).unwrap_err()
    );
    assert!(err.contains("p.jpg"), "{err}");
    assert!(!dir.path().join("e.png").exists(), "no empty picture is left behind");
}

#[test]
fn episode_figures_qrange_raster_gait_and_curves() {
    let dir = tempfile::tempdir().unwrap();
    let run = runner_run(dir.path());
    let h = harvest::harvest_runs(
        std::slice::from_ref(&run),
        &HarvestConfig {
            episodes: 2,
            ..Default::default()
        },
        musclepat::agent::DOOR,
    )
    .unwrap();
    let agent = run.join("seed_0");
    let t = figures::episode::trace(&agent, 0, Some(&h.library), true).unwrap();
    assert_eq!(t.q_max.len(), t.outputs.len());
    assert!(t.q_max.iter().zip(&t.q_min).all(|(a, b)| a >= b));
    assert_eq!(t.frames.len(), t.outputs.len() + 1, "a pose per control step plus the start");

    let q = dir.path().join("q.png");
    figures::qrange::plot(&t, &q).unwrap();
    assert!(ink(&q, 1200, 520) > 0.01);
    let r = dir.path().join("r.png");
    figures::raster::plot(&t, Some(&h.library), &figures::raster::RasterOptions::default(), &r).unwrap();
    assert!(ink(&r, 1400, 620) > 0.05);
    let rb = dir.path().join("rb.svg");
    figures::raster::plot(
        &t,
        None,
        &figures::raster::RasterOptions {
            binary: Some(0.5),
            max_steps: Some(20),
        },
        &rb,
    )
    .unwrap();
    assert!(std::fs::read_to_string(&rb).unwrap().contains("hamstrings_r"));
    let g = dir.path().join("g.png");
    figures::gait::strip(&t, 4, &g).unwrap();
    assert!(ink(&g, 880, 460) > 0.01);
    let gif = dir.path().join("g.gif");
    figures::gait::gif(&t, 2, &gif).unwrap();
    let frames = image::codecs::gif::GifDecoder::new(std::fs::File::open(&gif).unwrap()).unwrap();
    use image::AnimationDecoder;
    assert_eq!(frames.into_frames().count(), t.frames.len().div_ceil(2));

    let c = dir.path().join("c.png");
    figures::curves::plot(std::slice::from_ref(&run), &c).unwrap();
    assert!(ink(&c, 1400, 520) > 0.01, "return and distance panels");
    // With validations in every seed a third panel draws their mean distance, step by step.
    for (seed, d) in [(0, 1.5), (1, 2.5)] {
        let v = format!(
            "step,mean_return,mean_distance,falls,episodes\n100,0.5,{d},1,1\n200,0.7,{},1,1\n",
            d + 1.0
        );
        std::fs::write(run.join(format!("seed_{seed}/validation.csv")), v).unwrap();
    }
    let curves = figures::curves::load(&run, 10).unwrap();
    let at = |step: f64| {
        let k = curves.steps.iter().rposition(|&s| s <= step).unwrap();
        curves.validation.as_ref().unwrap()[k]
    };
    assert_eq!(at(150.0), (2.0, 1.5, 2.5), "mean, min, max of the latest validations");
    assert_eq!(at(300.0), (3.0, 2.5, 3.5));
    figures::curves::plot(std::slice::from_ref(&run), &c).unwrap();
    assert!(ink(&c, 2100, 520) > 0.01, "return, distance and validation panels");
    // Validations without distance (an env that reports none) draw no third panel.
    std::fs::write(
        run.join("seed_1/validation.csv"),
        "step,mean_return,mean_distance,falls,episodes\n100,0.5,,1,1\n",
    )
    .unwrap();
    assert!(figures::curves::load(&run, 10).unwrap().validation.is_none());
    figures::curves::plot(std::slice::from_ref(&run), &c).unwrap();
    assert!(ink(&c, 1400, 520) > 0.01);
    // Without a library there is no Q range; a run without a log is an error.
    let plain = figures::episode::trace(&agent, 0, None, false).unwrap();
    assert!(figures::qrange::plot(&plain, &dir.path().join("x.png")).is_err());
    std::fs::remove_file(run.join("seed_1/train.csv")).unwrap();
    let err = format!("{:#}", figures::curves::plot(&[run], &dir.path().join("y.png")).unwrap_err());
    assert!(err.contains("train.csv"), "{err}");
}

#[test]
fn rarefaction_figure_draws_every_source_and_refuses_a_partial_library() {
    let dir = tempfile::tempdir().unwrap();
    let lib = PatternLibrary::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("patterns/paper-pipeline.json")).unwrap();
    let svg = dir.path().join("r.svg");
    figures::rarefaction::plot(&lib, &svg).unwrap();
    let text = std::fs::read_to_string(&svg).unwrap();
    for label in ["pooled", "seed_0/best", "seed_3/best", "paper: 214 patterns"] {
        assert!(text.contains(label), "legend lacks {label}");
    }
    let png = dir.path().join("r.png");
    figures::rarefaction::plot(&lib, &png).unwrap();
    assert!(ink(&png, 1000, 640) > 0.02);
    let err = figures::rarefaction::plot(&harvest::paper_top8().unwrap(), &dir.path().join("p.png")).unwrap_err();
    assert!(err.to_string().contains("partial"), "{err}");
}
