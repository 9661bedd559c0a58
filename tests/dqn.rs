//! The DQN stage: Q over a library (split vs naive), DQN on CartPole, n-step/double targets,
//! resume, init from a DDPG critic, critic-guided exploration and ACE.
use candle_core::{Device, Tensor};
use musclepat::actions::LibraryQ;
use musclepat::dqn::{self, DqnAgent, DqnConfig, DqnTrainConfig};
use musclepat::nn::{Activation, Head, Mlp, MlpConfig};
use musclepat::util::rng;
use rand::Rng;

fn critic(obs: usize, act: usize, ln: bool) -> Mlp {
    let cfg = MlpConfig {
        hidden: vec![64, 64],
        activation: Activation::Relu,
        layer_norm: ln,
        layer_norm_primitives: false,
        head: Head::Linear,
        final_init: 0.3,
    };
    Mlp::new(obs + act, 1, &cfg, &mut rng(1, 0)).unwrap()
}

#[test]
fn split_first_layer_q_equals_naive_concatenation() {
    for ln in [false, true] {
        let c = critic(41, 18, ln);
        let mut r = rng(2, 0);
        let pats: Vec<Vec<f32>> = (0..214)
            .map(|_| (0..18).map(|_| if r.random::<bool>() { 1.0 } else { 0.0 }).collect())
            .collect();
        let lq = LibraryQ::new(&c, 41, &pats).unwrap();
        let obs: Vec<f32> = (0..64 * 41).map(|_| r.random_range(-1.0..1.0)).collect();
        let x = Tensor::from_vec(obs, (64, 41), &Device::Cpu).unwrap();
        let a = lq.q(&c, &x).unwrap().to_vec2::<f32>().unwrap();
        let b = lq.q_naive(&c, &x).unwrap().to_vec2::<f32>().unwrap();
        // The fused path (plain ReLU critic) and its fallback (layer norm) agree too.
        let fused = lq.q_rows(&c, &x.flatten_all().unwrap().to_vec1::<f32>().unwrap(), 64).unwrap();
        for (i, v) in fused.iter().enumerate() {
            let want = b[i / 214][i % 214];
            assert!((v - want).abs() < 1e-4 * (1.0 + want.abs()), "fused {v} vs naive {want}");
        }
        for (ra, rb) in a.iter().zip(&b) {
            for (u, v) in ra.iter().zip(rb) {
                assert!((u - v).abs() < 1e-4 * (1.0 + v.abs()), "split {u} vs naive {v}");
            }
        }
        // One row by hand: Q(s, p_7) from a plain forward pass.
        let mut row: Vec<f32> = x.get(3).unwrap().to_vec1().unwrap();
        row.extend(&pats[7]);
        let q = c.forward_row(&row).unwrap()[0];
        assert!((q - a[3][7]).abs() < 1e-4);
        let (best, qs) = lq.best(&c, &x.get(3).unwrap().to_vec1::<f32>().unwrap()).unwrap();
        assert_eq!(qs.len(), 214);
        assert!(qs.iter().all(|&v| v <= qs[best]));
    }
}

#[test]
fn library_q_without_hidden_layers_and_without_states() {
    // A critic with no hidden layer takes the tensor path; zero states give zero values.
    let cfg = MlpConfig {
        hidden: vec![],
        activation: Activation::Relu,
        layer_norm: false,
        layer_norm_primitives: false,
        head: Head::Linear,
        final_init: 0.3,
    };
    let c = Mlp::new(5 + 3, 1, &cfg, &mut rng(3, 0)).unwrap();
    let pats = vec![vec![0.0, 1.0, 1.0], vec![1.0, 0.0, 1.0]];
    let lq = LibraryQ::new(&c, 5, &pats).unwrap();
    let obs = [0.1f32, -0.2, 0.3, 0.4, -0.5];
    let q = lq.q_rows(&c, &obs, 1).unwrap();
    let x = Tensor::from_slice(&obs, (1, 5), &Device::Cpu).unwrap();
    let naive = lq.q_naive(&c, &x).unwrap().to_vec2::<f32>().unwrap();
    assert_eq!(q.len(), 2);
    for (u, v) in q.iter().zip(&naive[0]) {
        assert!((u - v).abs() < 1e-5, "{u} vs {v}");
    }
    let c64 = critic(41, 18, false);
    let lq64 = LibraryQ::new(&c64, 41, &[vec![1.0; 18]]).unwrap();
    assert!(lq64.q_rows(&c64, &[], 0).unwrap().is_empty());
}

#[test]
fn library_q_rejects_mismatched_shapes() {
    let c = critic(41, 18, false);
    let err = LibraryQ::new(&c, 41, &[vec![1.0; 9]]).unwrap_err().to_string();
    assert!(err.contains("9 entries") && err.contains("59 inputs"), "{err}");
    assert!(LibraryQ::new(&c, 41, &[]).is_err());
    assert!(LibraryQ::new(&c, 41, &[vec![1.0; 18], vec![1.0; 17]]).is_err());
}

#[test]
fn double_dqn_target_learns_a_two_armed_bandit() {
    // One state, two actions with rewards 1 and 0, episodes of one step (terminated): Q must
    // approach (1, 0) and the greedy action be 0.
    let cfg = DqnConfig {
        lr: 1e-2,
        ..Default::default()
    };
    let mut agent = DqnAgent::new(1, &[vec![1.0, 0.0], vec![0.0, 1.0]], &cfg, &mut rng(0, 0)).unwrap();
    let b = musclepat::run::Batch {
        obs: vec![1.0; 32],
        act: (0..32).flat_map(|i| [(i % 2) as f32, 1.0]).collect(),
        rew: (0..32).map(|i| if i % 2 == 0 { 1.0 } else { 0.0 }).collect(),
        next_obs: vec![1.0; 32],
        done: vec![1.0; 32],
        n: 32,
        ..Default::default()
    };
    for _ in 0..300 {
        agent.update(&b, None, None).unwrap();
    }
    let (best, q) = agent.lib.best(&agent.q, &[1.0]).unwrap();
    assert_eq!(best, 0);
    assert!((q[0] - 1.0).abs() < 0.05 && q[1].abs() < 0.05, "{q:?}");
}

#[test]
fn large_margin_loss_puts_the_demonstrators_choice_on_top() {
    // Three actions, all worth 0 (terminal, reward 0): TD alone leaves the greedy choice to
    // chance; the margin loss must make the labelled action 2 win by about the margin.
    let cfg = DqnConfig {
        lr: 1e-2,
        margin: 0.5,
        margin_weight: 1.0,
        ..Default::default()
    };
    let acts = [vec![1.0, 0.0, 0.0], vec![0.0, 1.0, 0.0], vec![0.0, 0.0, 1.0]];
    let mut agent = DqnAgent::new(2, &acts, &cfg, &mut rng(3, 0)).unwrap();
    let b = musclepat::run::Batch {
        obs: (0..32).flat_map(|i| [(i % 4) as f32 * 0.5, 1.0]).collect(),
        act: (0..32).flat_map(|i| [(i % 3) as f32, 1.0]).collect(),
        rew: vec![0.0; 32],
        next_obs: vec![0.0; 64],
        done: vec![1.0; 32],
        n: 32,
        ..Default::default()
    };
    let labels = vec![2usize; 32];
    for _ in 0..400 {
        agent.update(&b, Some(&labels), None).unwrap();
    }
    for s in 0..4 {
        let (best, q) = agent.lib.best(&agent.q, &[s as f32 * 0.5, 1.0]).unwrap();
        assert_eq!(best, 2, "state {s}: {q:?}");
        assert!(q[2] - q[0].max(q[1]) > 0.4, "state {s}: margin {q:?}");
    }
}

fn cartpole(seed: u64, steps: u64) -> musclepat::dqn::DqnTrainConfig {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets/dqn-cartpole.toml");
    let mut c = musclepat::dqn::DqnTrainConfig::load(&p).unwrap();
    c.seed = seed;
    c.total_steps = steps;
    c
}

/// CI-sized: 20k steps already balance far beyond a random policy (~22).
#[test]
fn dqn_learns_cartpole_at_small_scale() {
    musclepat::init_threads();
    let dir = tempfile::tempdir().unwrap();
    musclepat::dqn::train(&cartpole(1, 20_000), dir.path(), false, false, musclepat::agent::DOOR).unwrap();
    let s = musclepat::dqn::evaluate(dir.path(), 10).unwrap();
    assert!(s.mean_return >= 100.0, "mean return {} after 20k steps", s.mean_return);
    let log = std::fs::read_to_string(dir.path().join("train.csv")).unwrap();
    assert!(log.starts_with(musclepat::dqn::CSV_HEADER));
    // `best/` is an agent folder, as a DDPG run's: it evaluates as the kept weights do.
    let best = dir.path().join("best");
    assert!(best.join("config.toml").exists() && best.join("checkpoint/model.safetensors").exists());
    let (a, b) = (
        musclepat::dqn::evaluate(&best, 3).unwrap(),
        musclepat::dqn::evaluate_best(dir.path(), 3).unwrap(),
    );
    assert_eq!((a.mean_return, a.episodes, a.falls), (b.mean_return, b.episodes, b.falls));
}

/// An ensemble of one member acts as that member; of two, by their summed Q; a member with no
/// action set (DecQN) or no Q (DDPG) is refused, the error naming it.
#[test]
fn an_ensemble_of_dqn_agents_acts_on_their_mean_q() {
    musclepat::init_threads();
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("seed_0"), dir.path().join("seed_1"));
    musclepat::dqn::train(&cartpole(0, 3_000), &a, false, false, musclepat::agent::DOOR).unwrap();
    musclepat::dqn::train(&cartpole(1, 3_000), &b, false, false, musclepat::agent::DOOR).unwrap();
    let env = musclepat::run::EvalEnv::default();
    let one = musclepat::evaluate::evaluate_ensemble(std::slice::from_ref(&a), 5, &env, false).unwrap();
    let alone = musclepat::dqn::evaluate(&a, 5).unwrap();
    assert_eq!(one.episode_scores, alone.episode_scores);
    let two = musclepat::evaluate::evaluate_ensemble(&[a.clone(), b.clone()], 5, &env, false).unwrap();
    assert_eq!(two.episodes, 5);
    let kept = musclepat::evaluate::evaluate_ensemble(&[a.clone(), b.clone()], 2, &env, true).unwrap();
    assert_eq!(kept.episodes, 2);
    // A DecQN agent has no action set to share.
    let other = dir.path().join("decqn");
    musclepat::dqn::train(&decqn_pendulum(300), &other, false, false, musclepat::agent::DOOR).unwrap();
    let err = musclepat::evaluate::evaluate_ensemble(&[a.clone(), other.clone()], 1, &env, false).unwrap_err();
    assert!(format!("{err:#}").contains(&other.display().to_string()), "{err:#}");
    // Nor does a DDPG agent.
    let ddpg = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("agents/quick/seed_4");
    let err = musclepat::evaluate::evaluate_ensemble(&[a, ddpg.clone()], 1, &env, false).unwrap_err();
    assert!(format!("{err:#}").contains("an ensemble's members are DQN agents"), "{err:#}");
}

/// The check (about 2 minutes): the preset's final weights, not only the kept ones,
/// solve CartPole-v1 (mean >= 475 over 100 episodes) on seeds 0-3.
/// `cargo test --release --test dqn -- --ignored`
#[test]
#[ignore]
fn dqn_solves_cartpole() {
    musclepat::init_threads();
    let dirs: Vec<_> = (0..4).map(|_| tempfile::tempdir().unwrap()).collect();
    let seeds: Vec<u64> = (0..4).collect();
    musclepat::util::per_core(&seeds, |&s| {
        musclepat::dqn::train(&cartpole(s, 50_000), dirs[s as usize].path(), false, false, musclepat::agent::DOOR)
    })
    .unwrap();
    for (s, dir) in dirs.iter().enumerate() {
        let r = musclepat::dqn::evaluate(dir.path(), 100).unwrap();
        assert!(r.mean_return >= 475.0, "seed {s}: final weights' mean return {}", r.mean_return);
    }
}

#[test]
fn dqn_resume_is_bit_for_bit_and_n_step_runs() {
    musclepat::init_threads();
    let mut cfg = cartpole(4, 3000);
    cfg.checkpoint_every = 1000;
    cfg.dqn.n_step = 3;
    cfg.dqn.train_freq = 4;
    cfg.dqn.gradient_steps = 1;
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    musclepat::dqn::train(&cfg, a.path(), false, false, musclepat::agent::DOOR).unwrap();
    // b: stopped at its first checkpoint after 1500 steps (epsilon decays over the whole run,
    // so the run is cut short rather than shortened), then resumed.
    // Cut without a TensorBoard log: a resume may turn it on (it is rebuilt from the CSVs);
    // and on one update thread: a resume may change that too (the same bits).
    let mut quiet = musclepat::dqn::DqnTrainConfig {
        tensorboard: false,
        ..cfg.clone()
    };
    quiet.dqn.update_threads = 1;
    let cut = musclepat::dqn::train_until(&quiet, b.path(), false, false, Some(1500), musclepat::agent::DOOR).unwrap();
    assert!(cut.steps >= 1500 && cut.steps < 3000, "stopped at {}", cut.steps);
    assert!(!b.path().join(musclepat::run::tensorboard::EVENT_FILE).exists());
    musclepat::dqn::train(&cfg, b.path(), true, false, musclepat::agent::DOOR).unwrap();
    assert_eq!(
        std::fs::read_to_string(a.path().join("config.toml")).unwrap(),
        std::fs::read_to_string(b.path().join("config.toml")).unwrap(),
        "the resumed folder's config says its new logging"
    );
    let events = |d: &std::path::Path| {
        musclepat::run::tensorboard::read_scalars(&d.join(musclepat::run::tensorboard::EVENT_FILE))
            .unwrap()
            .len()
    };
    assert_eq!(
        events(a.path()),
        events(b.path()),
        "the event file covers the steps before the resume too"
    );
    for f in ["checkpoint/model.safetensors", "checkpoint/replay.safetensors"] {
        assert!(
            std::fs::read(a.path().join(f)).unwrap() == std::fs::read(b.path().join(f)).unwrap(),
            "{f} differs after resume"
        );
    }
    // The log too, but for the wall-clock column (sps).
    let rows = |d: &std::path::Path| musclepat::run::offpolicy::without_sps_column(&std::fs::read_to_string(d.join("train.csv")).unwrap());
    assert_eq!(rows(a.path()), rows(b.path()));
    // A config change is refused on resume.
    let mut other = cfg.clone();
    other.dqn.lr = 0.5;
    let err = musclepat::dqn::train(&other, b.path(), true, false, musclepat::agent::DOOR)
        .unwrap_err()
        .to_string();
    assert!(err.contains("config differs"), "{err}");
}

/// The runner end to end at toy scale: DDPG agents -> library -> DQN from a DDPG critic,
/// critic-guided exploration, ACE; and the errors a user meets.
#[test]
fn runner_library_stages_at_toy_scale() {
    musclepat::init_threads();
    let root = tempfile::tempdir().unwrap();
    let run = root.path().join("ddpg");
    let mut t = musclepat::ddpg::TrainConfig {
        env: "runner".into(),
        total_steps: 400,
        checkpoint_every: 200,
        ..Default::default()
    };
    t.ddpg.learning_starts = 100;
    t.ddpg.action_repeat = 2;
    musclepat::ddpg::train_many(&t, &[0, 1], &run, false, false).unwrap();
    let h = musclepat::harvest::harvest_runs(
        std::slice::from_ref(&run),
        &musclepat::harvest::HarvestConfig {
            episodes: 2,
            ..Default::default()
        },
        musclepat::agent::DOOR,
    )
    .unwrap();
    let lib_path = root.path().join("lib.json");
    h.library.save(&lib_path).unwrap();

    // DQN over the library, critic from seed 0's DDPG critic.
    let mut d = musclepat::dqn::DqnTrainConfig {
        env: "runner".into(),
        total_steps: 300,
        checkpoint_every: 300,
        library: Some(lib_path.clone()),
        init_critic: Some(run.join("seed_0")),
        ..Default::default()
    };
    d.dqn.action_repeat = 2;
    d.dqn.learning_starts = 50;
    let (mut agent, _, set) = musclepat::dqn::agent_for(&d).unwrap();
    let source = musclepat::agent::open_agent(&run.join("seed_0"), false).unwrap();
    musclepat::dqn::init_critic(&mut agent, source.as_ref(), &d).unwrap();
    assert_eq!(set.env_actions.len(), h.library.len());
    let (ddpg_agent, _) = musclepat::ddpg::train::load_agent(&run.join("seed_0")).unwrap();
    let obs = vec![0.1f32; 41];
    let q_ddpg = ddpg_agent.q(&obs, &set.env_actions[0]).unwrap();
    let q_dqn = agent.lib.best(&agent.q, &obs).unwrap().1[0];
    assert!(
        (q_ddpg - q_dqn).abs() < 1e-5,
        "critic not initialised from DDPG: {q_ddpg} vs {q_dqn}"
    );
    let dqn_dir = root.path().join("dqn");
    let s = musclepat::dqn::train(&d, &dqn_dir, false, false, musclepat::agent::DOOR).unwrap();
    assert_eq!(s.steps, 300);
    let e = musclepat::dqn::evaluate(&dqn_dir, 2).unwrap();
    assert!(e.mean_distance.is_some());
    // A critic of another shape is refused, naming the run.
    let mut wide = d.clone();
    wide.dqn.hidden = vec![32];
    let init = |c: &musclepat::dqn::DqnTrainConfig| {
        let (mut agent, _, _) = musclepat::dqn::agent_for(c)?;
        musclepat::dqn::init_critic(&mut agent, source.as_ref(), c)
    };
    let err = init(&wide).err().unwrap().to_string();
    assert!(err.contains("seed_0") && err.contains("[64, 64]"), "{err}");
    // So is a critic, a demonstrator or a DDPG start trained on other physics, naming the
    // agent's config and the switches that select its physics.
    let mut held = d.clone();
    held.runner.substeps = 2;
    let agents_physics = "(`--set runner.substeps=1` runs on the agent's)";
    let err = format!("{:#}", init(&held).err().unwrap());
    assert!(err.contains("seed_0/config.toml") && err.contains(agents_physics), "{err}");
    // Through the door as `dqn --init-critic` takes it, too.
    let err = format!(
        "{:#}",
        musclepat::dqn::train(&held, &root.path().join("held"), false, false, musclepat::agent::DOOR)
            .err()
            .unwrap()
    );
    assert!(err.contains("seed_0/config.toml") && err.contains(agents_physics), "{err}");
    let demo = musclepat::dqn::DqnTrainConfig {
        init_critic: None,
        demo: Some(run.join("seed_0")),
        ..held.clone()
    };
    let err = format!(
        "{:#}",
        musclepat::dqn::train(&demo, &root.path().join("demo"), false, false, musclepat::agent::DOOR)
            .err()
            .unwrap()
    );
    assert!(err.contains("seed_0/config.toml") && err.contains(agents_physics), "{err}");
    let mut from = t.clone();
    from.runner.substeps = 2;
    from.init_from = Some(run.join("seed_0"));
    let err = format!(
        "{:#}",
        musclepat::ddpg::train_many(&from, &[0], &root.path().join("from"), false, false)
            .err()
            .unwrap()
    );
    assert!(err.contains("seed_0/config.toml") && err.contains(agents_physics), "{err}");
    // A library of the wrong width is refused, naming the file.
    let narrow = root.path().join("narrow.json");
    musclepat::harvest::PatternLibrary::new((0..4).map(|i| format!("m{i}")).collect(), 0.5)
        .unwrap()
        .save(&narrow)
        .unwrap();
    let err = format!(
        "{:#}",
        musclepat::dqn::agent_for(&musclepat::dqn::DqnTrainConfig {
            library: Some(narrow),
            init_critic: None,
            ..d.clone()
        })
        .err()
        .unwrap()
    );
    assert!(err.contains("narrow.json") && err.contains("4 muscles"), "{err}");

    // Scenario A: continue both agents 200 steps, exploring with the library.
    let ex = musclepat::ddpg::ExploreConfig {
        library: Some(lib_path.clone()),
        prob: 1.0,
        prob_final: 1.0,
        ..Default::default()
    };
    let out = root.path().join("explore");
    let source_before = folder_bytes(&run);
    let res = musclepat::explore::explore(&run, &out, 200, &ex, musclepat::explore::ExploreStart::Checkpoint, &[], false).unwrap();
    assert_eq!(res.len(), 2);
    for (dir, r) in &res {
        assert_eq!(r.steps, 600, "{}", dir.display());
        assert_eq!(r.library_actions, 200, "every step explored with the library");
        let cfg = musclepat::ddpg::TrainConfig::load(&dir.join("config.toml")).unwrap();
        assert_eq!(cfg.explore.from_step, 400);
    }
    assert!(
        folder_bytes(&run) == source_before,
        "the source run is left as it was, byte for byte"
    );

    // ACE: A1C0 is the plain actor; A2C2 with the library picks among 2 + |library|.
    let plain = musclepat::ddpg::evaluate(&run.join("seed_0"), 2).unwrap();
    let cfg = |actors, critics, library: Option<std::path::PathBuf>| musclepat::ace::AceConfig {
        actors,
        critics,
        library,
        top: None,
        expansion: musclepat::harvest::Expansion::None,
        episodes: 2,
        conditions: None,
    };
    let (a1c0, counts) = musclepat::ace::evaluate_ace(std::slice::from_ref(&run), &cfg(1, 0, None)).unwrap();
    assert_eq!(a1c0.mean_return, plain.mean_return);
    assert_eq!(counts.pattern, 0);
    let (_, counts) = musclepat::ace::evaluate_ace(std::slice::from_ref(&run), &cfg(2, 2, Some(lib_path))).unwrap();
    assert!(counts.actor + counts.pattern > 0 && counts.mean == 0);
    assert!(musclepat::ace::evaluate_ace(&[run], &cfg(3, 1, None)).is_err(), "only 2 agents");
}

/// Every file under `dir` with its bytes, sorted by path.
fn folder_bytes(dir: &std::path::Path) -> Vec<(std::path::PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((p.clone(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    assert!(out.len() > 4, "{}: expected a run folder", dir.display());
    out
}

#[test]
fn q_pairs_have_the_bits_of_q_rows_and_slopes_are_the_critics_gradient() {
    let c = critic(41, 18, false);
    let mut r = rng(7, 0);
    let pats: Vec<Vec<f32>> = (0..300)
        .map(|_| (0..18).map(|_| if r.random::<bool>() { 1.0 } else { 0.0 }).collect())
        .collect();
    let lq = LibraryQ::new(&c, 41, &pats).unwrap();
    let b = 9;
    let obs: Vec<f32> = (0..b * 41).map(|_| r.random_range(-1.0..1.0)).collect();
    let all = lq.q_rows(&c, &obs, b).unwrap();
    // Scattered pairs, repeats included, across more than one 1024-row block.
    let pairs: Vec<(u32, u32)> = (0..1500)
        .map(|_| (r.random_range(0..b as u32), r.random_range(0..300u32)))
        .collect();
    let some = lq.q_pairs(&c, &obs, b, &pairs).unwrap();
    for (&(i, k), v) in pairs.iter().zip(&some) {
        assert_eq!(v.to_bits(), all[i as usize * 300 + k as usize].to_bits(), "pair ({i}, {k})");
    }
    assert!(lq.q_pairs(&c, &obs, b, &[(b as u32, 0)]).is_err());
    assert!(lq.q_pairs(&c, &obs, b, &[(0, 300)]).is_err());
    // dQ/da at anchors (any action vectors) equals autograd's gradient of the critic.
    let anchors: Vec<f32> = (0..b * 18).map(|_| r.random_range(0.0..1.0)).collect();
    let slopes = lq.action_slopes(&obs, b, &anchors).unwrap().unwrap();
    let mut x = Vec::new();
    for i in 0..b {
        x.extend_from_slice(&obs[i * 41..(i + 1) * 41]);
        x.extend_from_slice(&anchors[i * 18..(i + 1) * 18]);
    }
    let xv = candle_core::Var::from_tensor(&Tensor::from_vec(x, (b, 59), &Device::Cpu).unwrap()).unwrap();
    let g = c.forward(xv.as_tensor()).unwrap().sum_all().unwrap().backward().unwrap();
    let g: Vec<Vec<f32>> = g.get(xv.as_tensor()).unwrap().to_vec2().unwrap();
    for i in 0..b {
        for j in 0..18 {
            let (want, got) = (g[i][41 + j], slopes[i * 18 + j]);
            assert!(
                (want - got).abs() < 1e-5 * (1.0 + want.abs()),
                "state {i}, muscle {j}: {got} vs {want}"
            );
        }
    }
}

/// A pattern agent's batch over `p` random patterns, with demonstrator labels.
fn pattern_batch(p: usize, seed: u64) -> (Vec<Vec<f32>>, musclepat::run::Batch, Vec<usize>) {
    let mut r = rng(seed, 0);
    let pats: Vec<Vec<f32>> = (0..p)
        .map(|_| (0..18).map(|_| if r.random::<bool>() { 1.0 } else { 0.0 }).collect())
        .collect();
    let n = 32;
    let b = musclepat::run::Batch {
        obs: (0..n * 41).map(|_| r.random_range(-1.0..1.0)).collect(),
        act: (0..n).flat_map(|_| [r.random_range(0..p) as f32, 1.0]).collect(),
        rew: (0..n).map(|_| r.random_range(-3.0..3.0)).collect(),
        next_obs: (0..n * 41).map(|_| r.random_range(-1.0..1.0)).collect(),
        done: (0..n).map(|i| (i % 5 == 0) as u8 as f32).collect(),
        n,
        ..Default::default()
    };
    let labels = (0..n).map(|_| r.random_range(0..p)).collect();
    (pats, b, labels)
}

#[test]
fn dense_dqn_update_matches_candles_autograd() {
    // Branching advantage (centred too), margin loss, Huber, clipping that bites: the dense
    // update and the autograd one move the same weights the same way, up to float rounding.
    let (pats, b, labels) = pattern_batch(50, 11);
    let cases = [
        (true, true, false, 1.0),
        (false, false, false, 1.0),
        (true, false, true, 1.0),
        (true, true, false, 0.3),
    ];
    for (branch, huber, centered, huber_delta) in cases {
        let cfg = DqnConfig {
            branch_advantage: branch,
            branch_centered: centered,
            huber,
            huber_delta,
            lr: 1e-3,
            max_grad_norm: 0.5,
            margin: 0.8,
            margin_weight: 2.0,
            ..Default::default()
        };
        let mut dense = DqnAgent::new(41, &pats, &cfg, &mut rng(5, 0)).unwrap();
        let mut reference = DqnAgent::new(41, &pats, &cfg, &mut rng(5, 0)).unwrap();
        for step in 0..5 {
            let l1 = dense.update(&b, Some(&labels), None).unwrap();
            let l2 = reference.update_autograd(&b, Some(&labels), None).unwrap();
            assert!((l1 - l2).abs() < 1e-4 * (1.0 + l2.abs()), "step {step}: loss {l1} vs {l2}");
        }
        let q1 = dense.q_all(&b.obs, b.n, false).unwrap();
        let q2 = reference.q_all(&b.obs, b.n, false).unwrap();
        for (u, v) in q1.iter().zip(&q2) {
            assert!((u - v).abs() < 1e-4 * (1.0 + v.abs()), "Q {u} vs {v} (branch {branch})");
        }
    }
}

#[test]
fn a_shortlist_as_long_as_the_library_is_full_scoring() {
    // shortlist >= P scores every pattern: the same updates, bit for bit; a short one still
    // picks valid patterns and, on a random critic, mostly full scoring's.
    let (pats, b, labels) = pattern_batch(40, 12);
    let base = DqnConfig {
        branch_advantage: true,
        margin_weight: 1.0,
        ..Default::default()
    };
    let run = |shortlist: usize| {
        let cfg = DqnConfig { shortlist, ..base.clone() };
        let mut a = DqnAgent::new(41, &pats, &cfg, &mut rng(6, 0)).unwrap();
        let losses: Vec<u32> = (0..3).map(|_| a.update(&b, Some(&labels), None).unwrap().to_bits()).collect();
        (a, losses)
    };
    let (full, l_full) = run(0);
    let (long, l_long) = run(40);
    assert_eq!(l_full, l_long);
    let (short, _) = run(8);
    let exact = short.greedy_exact(&b.next_obs, b.n).unwrap();
    let picked = short.greedy_update(&b.next_obs, b.n).unwrap();
    assert!(picked.iter().all(|&a| a < 40));
    let agree = exact.iter().zip(&picked).filter(|(a, b)| a == b).count();
    assert!(agree * 10 >= b.n * 8, "{agree} of {} agree", b.n);
    assert_eq!(full.greedy_update(&b.obs, b.n).unwrap(), full.greedy_exact(&b.obs, b.n).unwrap());
    assert_eq!(long.greedy_update(&b.obs, b.n).unwrap(), long.greedy_exact(&b.obs, b.n).unwrap());
}

fn decqn_pendulum(steps: u64) -> DqnTrainConfig {
    let mut c = DqnTrainConfig {
        env: "pendulum".into(),
        total_steps: steps,
        checkpoint_every: 3000,
        ..Default::default()
    };
    let d = &mut c.dqn;
    (d.decoupled, d.lr, d.gamma, d.buffer_size, d.learning_starts, d.tau) = (true, 1e-3, 0.98, 100_000, 1000, 0.01);
    (d.exploration_fraction, d.exploration_initial_eps, d.exploration_final_eps) = (0.3, 1.0, 0.05);
    (d.n_step, d.reward_scale, d.action_repeat, d.huber) = (3, 0.1, 1, true);
    (d.batch_size, d.train_freq, d.target_update_interval, d.hidden) = (64, 1, 1, vec![64, 64]);
    c
}

/// DecQN (`dqn.decoupled`): bang-bang torque (-2 or +2) learns Pendulum's swing-up, a run
/// resumes bit for bit, and the tools refuse what does not fit (a library of another width,
/// an action-set loader).
#[test]
fn decqn_learns_bang_bang_pendulum_and_resumes_bit_for_bit() {
    musclepat::init_threads();
    let dir = tempfile::tempdir().unwrap();
    let cfg = decqn_pendulum(12_000);
    let s = dqn::train(&cfg, dir.path(), false, false, musclepat::agent::DOOR).unwrap();
    assert_eq!((s.steps, s.actions), (12_000, 2));
    let e = dqn::evaluate(dir.path(), 5).unwrap();
    // Random torques score about -1200; a swing-up better than -400.
    assert!(e.mean_return > -400.0, "DecQN eval mean return {} after 12k steps", e.mean_return);
    // Resume: stopped at 3000 steps, then on to 6000, against 6000 straight.
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let full = decqn_pendulum(6000);
    dqn::train(&full, a.path(), false, false, musclepat::agent::DOOR).unwrap();
    dqn::train_until(&full, b.path(), false, false, Some(3000), musclepat::agent::DOOR).unwrap();
    dqn::train(&full, b.path(), true, false, musclepat::agent::DOOR).unwrap();
    let m = |d: &std::path::Path, f: &str| std::fs::read(d.join(f)).unwrap();
    let rows = |d: &std::path::Path| musclepat::run::offpolicy::without_sps_column(&String::from_utf8(m(d, "train.csv")).unwrap());
    assert_eq!(rows(a.path()), rows(b.path()), "resumed DecQN log differs");
    assert!(
        m(a.path(), "checkpoint/replay.safetensors") == m(b.path(), "checkpoint/replay.safetensors"),
        "resumed DecQN replay differs"
    );
    assert!(
        m(a.path(), "checkpoint/model.safetensors") == m(b.path(), "checkpoint/model.safetensors"),
        "resumed DecQN weights differ"
    );
    // A library must be as wide as the env's sub-actions (the runner's 18, not Pendulum's 1).
    let mut bad = decqn_pendulum(100);
    bad.library = Some("patterns/paper-top8.json".into());
    let err = format!(
        "{:#}",
        dqn::train(&bad, tempfile::tempdir().unwrap().path(), false, false, musclepat::agent::DOOR).unwrap_err()
    );
    assert!(
        err.contains("patterns/paper-top8.json: a library for 1 sub-actions") && err.contains("18 entries for 1 muscles"),
        "{err}"
    );
    let err = dqn::load_agent(dir.path()).err().unwrap().to_string();
    assert!(err.contains("DecQN"), "{err}");
}

/// A DecQN agent on the runner goes through every tool as any agent does: `harvest` counts
/// exactly its greedy patterns, a ladder rung scores it as `eval` does, and an episode trace
/// (the figures' input) records its bang-bang outputs with Q over a library below its own greedy
/// value.
#[test]
fn decqn_runner_agent_goes_through_harvest_ladder_and_figures() {
    use musclepat::env::Env;
    use musclepat::harvest::{HARVEST_SEED_BASE, HarvestConfig, binarize, harvest_runs};
    musclepat::init_threads();
    let root = tempfile::tempdir().unwrap();
    let ddpg_run = root.path().join("ddpg");
    let mut t = musclepat::ddpg::TrainConfig {
        env: "runner".into(),
        total_steps: 300,
        checkpoint_every: 300,
        ..Default::default()
    };
    (t.ddpg.learning_starts, t.ddpg.action_repeat) = (100, 2);
    musclepat::ddpg::train_many(&t, &[0], &ddpg_run, false, false).unwrap();
    let hcfg = HarvestConfig {
        episodes: 2,
        threads: Some(1),
        ..Default::default()
    };
    let lib = harvest_runs(std::slice::from_ref(&ddpg_run), &hcfg, musclepat::agent::DOOR)
        .unwrap()
        .library;

    let dir = root.path().join("decqn");
    let mut c = DqnTrainConfig {
        env: "runner".into(),
        total_steps: 400,
        checkpoint_every: 400,
        eval_every: 200,
        eval_episodes: 1,
        ..Default::default()
    };
    let d = &mut c.dqn;
    (d.decoupled, d.action_repeat, d.learning_starts, d.batch_size) = (true, 2, 100, 16);
    dqn::train(&c, &dir, false, false, musclepat::agent::DOOR).unwrap();

    // Harvest: the counts are the greedy patterns of the same episodes, replayed here.
    let h = harvest_runs(std::slice::from_ref(&dir), &hcfg, musclepat::agent::DOOR).unwrap();
    let (agent, cfg) = dqn::decqn::load_agent(&dir, false).unwrap();
    let mut env = dqn::build_env(&cfg).unwrap();
    let mut counts = std::collections::HashMap::new();
    for e in 0..2u64 {
        let mut obs = env.reset(Some(HARVEST_SEED_BASE + e));
        loop {
            let bits = agent.act(&obs).unwrap();
            *counts.entry(binarize(&bits, 0.5).unwrap()).or_insert(0u64) += 1;
            let s = env.step(&bits).unwrap();
            obs = s.observation;
            if s.terminated || s.truncated {
                break;
            }
        }
    }
    assert_eq!(h.library.total_steps(), counts.values().sum::<u64>());
    assert_eq!(h.library.len(), counts.len());
    for (p, n) in &counts {
        assert_eq!(h.library.count(p), *n, "pattern {p}");
    }
    assert_eq!(
        h.library.saturation().map(|s| s.fraction()),
        Some(1.0),
        "bang-bang outputs are saturated"
    );

    // The ladder: a DecQN rung for the final and the kept weights, each as `eval` scores it.
    let lib_path = root.path().join("lib.json");
    lib.save(&lib_path).unwrap();
    let cfg_l = musclepat::ladder::LadderConfig {
        episodes: 2,
        ..Default::default()
    };
    let rungs = musclepat::ladder::ladder(&ddpg_run.join("seed_0"), &lib_path, std::slice::from_ref(&dir), &cfg_l).unwrap();
    let names: Vec<&str> = rungs.iter().map(|r| r.rung.as_str()).collect();
    assert_eq!(names, ["continuous", "binarized", "nearest", "critic", "decqn", "decqn-best"]);
    let env_changes = musclepat::run::EvalEnv::default();
    assert_eq!(
        rungs[4].stats.episode_scores,
        dqn::evaluate_in(&dir, 2, &env_changes).unwrap().episode_scores
    );
    assert_eq!(
        rungs[5].stats.episode_scores,
        dqn::evaluate_best_in(&dir, 2, &env_changes).unwrap().episode_scores
    );

    // The figures' episode: bang-bang outputs, and the library's best Q no higher than the
    // greedy pattern's (the greedy choice ranges over every pattern).
    let tr = musclepat::figures::episode::trace(&dir, 0, Some(&lib), false).unwrap();
    assert!(!tr.outputs.is_empty());
    assert!(tr.outputs.iter().flatten().all(|&x| x == 0.0 || x == 1.0));
    assert_eq!((tr.q_max.len(), tr.q_min.len()), (tr.outputs.len(), tr.outputs.len()));
    for i in 0..tr.outputs.len() {
        assert!(tr.q_min[i] <= tr.q_max[i] && tr.q_max[i] <= tr.q_actor[i] + 1e-4, "decision {i}");
    }
    assert_eq!(tr.distance, Some(rungs[4].stats.episode_scores[0]));
}

fn decqn_over_library(steps: u64, grow_after: u64) -> DqnTrainConfig {
    let mut c = DqnTrainConfig {
        env: "runner".into(),
        total_steps: steps,
        checkpoint_every: 300,
        eval_every: 300,
        eval_episodes: 1,
        library: Some(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("patterns/paper-top8.json")),
        ..Default::default()
    };
    let d = &mut c.dqn;
    (d.decoupled, d.action_repeat, d.learning_starts, d.batch_size, d.grow_after) = (true, 2, 100, 16, grow_after);
    (d.exploration_fraction, d.train_freq) = (0.2, 1);
    c
}

/// DecQN over a library (the per-muscle network as a DQN over patterns) acts only on the
/// library's patterns; with `dqn.grow_after` the library grows by patterns outside it that
/// the per-muscle greedy choice prefers, each recorded with its step, the weights carry the
/// grown library, and a stopped run resumes to the same bytes.
#[test]
fn decqn_over_a_growing_library() {
    use musclepat::harvest::{HarvestConfig, Pattern, PatternLibrary, harvest_runs};
    musclepat::init_threads();
    let top8 = PatternLibrary::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("patterns/paper-top8.json")).unwrap();
    let base: Vec<Pattern> = top8.patterns();
    let hcfg = HarvestConfig {
        episodes: 3,
        threads: Some(1),
        ..Default::default()
    };
    // Fixed library: every executed pattern is one of the eight.
    let fixed = tempfile::tempdir().unwrap();
    let s = dqn::train(&decqn_over_library(600, 0), fixed.path(), false, false, musclepat::agent::DOOR).unwrap();
    assert_eq!(s.actions, 8);
    assert!(!fixed.path().join("library_growth.csv").exists());
    let h = harvest_runs(&[fixed.path().to_path_buf()], &hcfg, musclepat::agent::DOOR).unwrap();
    assert!(
        h.library.patterns().iter().all(|p| base.contains(p)),
        "a pattern outside the library was executed"
    );

    // Growing: the joined patterns lie outside the eight, in step order, and the agent's
    // weights choose among all of them.
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let cfg = decqn_over_library(900, 2);
    let s = dqn::train(&cfg, a.path(), false, false, musclepat::agent::DOOR).unwrap();
    let csv = std::fs::read_to_string(a.path().join("library_growth.csv")).unwrap();
    let rows: Vec<(u64, Pattern, usize)> = csv
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[1].parse().unwrap(), f[2].parse().unwrap())
        })
        .collect();
    assert!(!rows.is_empty(), "nothing joined in 900 decisions at grow_after = 2");
    assert_eq!(s.actions, 8 + rows.len());
    for (i, (step, p, size)) in rows.iter().enumerate() {
        assert!(
            !base.contains(p) && *size == 9 + i && *step >= 100 && *step < 900,
            "{i}: {step} {p} {size}"
        );
        assert!(i == 0 || rows[i - 1].0 <= *step);
    }
    let (agent, _) = dqn::decqn::load_agent(a.path(), false).unwrap();
    let grown = agent.patterns().unwrap();
    assert_eq!(grown.len(), s.actions);
    let grown: Vec<String> = grown
        .iter()
        .map(|p| musclepat::harvest::binarize(p, 0.5).unwrap().to_string())
        .collect();
    assert!(rows.iter().all(|(_, p, _)| grown.contains(&p.to_string())));

    // Resume: stopped at 300 decisions, then on to 900, against 900 straight.
    dqn::train_until(&cfg, b.path(), false, false, Some(300), musclepat::agent::DOOR).unwrap();
    dqn::train(&cfg, b.path(), true, false, musclepat::agent::DOOR).unwrap();
    for f in ["checkpoint/model.safetensors", "checkpoint/state.json", "library_growth.csv"] {
        assert!(
            std::fs::read(a.path().join(f)).unwrap() == std::fs::read(b.path().join(f)).unwrap(),
            "resumed growing DecQN: {f} differs"
        );
    }

    // grow_after needs a DecQN agent over a library.
    let mut bad = decqn_over_library(100, 3);
    bad.library = None;
    let err = bad.validate().unwrap_err().to_string();
    assert!(err.contains("dqn.grow_after"), "{err}");
}

/// DecQN starts over under a restart judge as DDPG does: an attempt below its score by the
/// deadline gets fresh weights (another RNG stream), `restarts.csv` lists it, and a run
/// stopped after a restart resumes to the same bytes. A DQN over a library refuses the table.
#[test]
fn decqn_restarts_and_resumes_across_a_restart() {
    musclepat::init_threads();
    let mut cfg = decqn_over_library(900, 0);
    // Every attempt fails the check (distance is never 100 m) until the third, which passes.
    cfg.restart = musclepat::run::RestartConfig {
        check_after: 250,
        window: 100,
        min_score: 100.0,
        max_attempts: 3,
        ..Default::default()
    };
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    dqn::train(&cfg, a.path(), false, false, musclepat::agent::DOOR).unwrap();
    let restarts = std::fs::read_to_string(a.path().join("restarts.csv")).unwrap();
    let rows: Vec<&str> = restarts.lines().skip(1).collect();
    assert_eq!(rows.len(), 2, "{restarts}");
    assert!(
        rows[0].split(',').nth(1) == Some("0") && rows[1].split(',').nth(1) == Some("1"),
        "{restarts}"
    );
    // The last attempt's weights differ from a run without restarts.
    let plain = tempfile::tempdir().unwrap();
    dqn::train(&decqn_over_library(900, 0), plain.path(), false, false, musclepat::agent::DOOR).unwrap();
    let m = |d: &std::path::Path| std::fs::read(d.join("checkpoint/model.safetensors")).unwrap();
    assert!(m(a.path()) != m(plain.path()));
    // Stopped at 600 (after the second restart), then resumed: the same bytes.
    let at = rows[1].split(',').next().unwrap().parse::<u64>().unwrap();
    dqn::train_until(&cfg, b.path(), false, false, Some(at.max(600)), musclepat::agent::DOOR).unwrap();
    dqn::train(&cfg, b.path(), true, false, musclepat::agent::DOOR).unwrap();
    for f in ["checkpoint/model.safetensors", "checkpoint/state.json", "restarts.csv"] {
        assert!(
            std::fs::read(a.path().join(f)).unwrap() == std::fs::read(b.path().join(f)).unwrap(),
            "resumed restarting DecQN: {f} differs"
        );
    }
    let mut bad = cfg.clone();
    bad.dqn.decoupled = false;
    let err = bad.validate().unwrap_err().to_string();
    assert!(err.contains("restart.check_after"), "{err}");
}

/// A library DQN from scratch exploring by the library's counts with held actions
/// (`dqn.explore_by_count`, `dqn.explore_hold`) resumes to the same bytes: a hold ends with
/// its episode, and checkpoints fall between episodes.
#[test]
fn held_exploration_by_count_resumes_bit_for_bit() {
    musclepat::init_threads();
    let root = tempfile::tempdir().unwrap();
    let lib = root.path().join("top8.json");
    musclepat::harvest::paper_top8().unwrap().save(&lib).unwrap();
    let mut cfg = DqnTrainConfig {
        env: "runner".into(),
        total_steps: 600,
        checkpoint_every: 200,
        library: Some(lib),
        ..Default::default()
    };
    (cfg.dqn.action_repeat, cfg.dqn.learning_starts, cfg.dqn.batch_size) = (2, 100, 16);
    (cfg.dqn.explore_by_count, cfg.dqn.explore_hold, cfg.dqn.exploration_fraction) = (true, 2.0, 0.5);
    let (a, b) = (root.path().join("a"), root.path().join("b"));
    musclepat::dqn::train(&cfg, &a, false, false, musclepat::agent::DOOR).unwrap();
    let cut = musclepat::dqn::train_until(&cfg, &b, false, false, Some(300), musclepat::agent::DOOR).unwrap();
    assert!(cut.steps >= 300 && cut.steps < 600, "stopped at {}", cut.steps);
    musclepat::dqn::train(&cfg, &b, true, false, musclepat::agent::DOOR).unwrap();
    for f in [
        "checkpoint/model.safetensors",
        "checkpoint/replay.safetensors",
        "checkpoint/state.json",
    ] {
        assert!(
            std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(),
            "{f} differs after resume"
        );
    }
    let rows = |d: &std::path::Path| musclepat::run::offpolicy::without_sps_column(&std::fs::read_to_string(d.join("train.csv")).unwrap());
    assert_eq!(rows(&a), rows(&b));
    // The options change what the agent explores: another replay than uniform exploration's.
    let plain = root.path().join("plain");
    let mut uniform = cfg.clone();
    (uniform.dqn.explore_by_count, uniform.dqn.explore_hold) = (false, 0.0);
    musclepat::dqn::train(&uniform, &plain, false, false, musclepat::agent::DOOR).unwrap();
    assert!(
        std::fs::read(a.join("checkpoint/replay.safetensors")).unwrap()
            != std::fs::read(plain.join("checkpoint/replay.safetensors")).unwrap()
    );
}

#[test]
fn the_margin_on_the_training_pass_is_dqfds_margin_over_its_candidates() {
    // dqn.margin_shortlist: the dense update and the autograd one agree; over every other
    // pattern its hinge is DQfD's margin over the whole library (full scoring's maximiser,
    // the same loss up to rounding).
    let (pats, b, labels) = pattern_batch(40, 13);
    let base = DqnConfig {
        branch_advantage: true,
        lr: 1e-3,
        margin: 0.8,
        margin_weight: 2.0,
        shortlist: 8,
        ..Default::default()
    };
    // Its candidates come from the shortlist's model: refused by name without one.
    let no_model = DqnConfig {
        shortlist: 0,
        margin_shortlist: 1,
        ..base.clone()
    };
    let err = no_model.validate().unwrap_err().to_string();
    assert!(err.contains("dqn.margin_shortlist") && err.contains("dqn.shortlist"), "{err}");
    assert!(
        DqnConfig {
            margin_shortlist: 1,
            ..base.clone()
        }
        .validate()
        .is_ok()
    );
    for margin_shortlist in [1, 3] {
        let cfg = DqnConfig {
            margin_shortlist,
            ..base.clone()
        };
        let mut dense = DqnAgent::new(41, &pats, &cfg, &mut rng(5, 0)).unwrap();
        let mut reference = DqnAgent::new(41, &pats, &cfg, &mut rng(5, 0)).unwrap();
        for step in 0..5 {
            let l1 = dense.update(&b, Some(&labels), None).unwrap();
            let l2 = reference.update_autograd(&b, Some(&labels), None).unwrap();
            assert!(
                (l1 - l2).abs() < 1e-4 * (1.0 + l2.abs()),
                "margin_shortlist {margin_shortlist}, step {step}: loss {l1} vs {l2}"
            );
        }
        let picked = dense.margin_maximisers(&b.obs, b.n, &labels, false).unwrap();
        assert!(picked.iter().all(|&a| a < 40));
    }
    // Every other pattern a candidate, next states scored in full (shortlist >= P).
    let every = DqnConfig {
        shortlist: 40,
        margin_shortlist: 39,
        ..base.clone()
    };
    let exact = DqnConfig { shortlist: 0, ..base };
    let mut a = DqnAgent::new(41, &pats, &every, &mut rng(7, 0)).unwrap();
    let mut e = DqnAgent::new(41, &pats, &exact, &mut rng(7, 0)).unwrap();
    for step in 0..3 {
        assert_eq!(
            a.margin_maximisers(&b.obs, b.n, &labels, false).unwrap(),
            a.margin_maximisers(&b.obs, b.n, &labels, true).unwrap(),
            "step {step}"
        );
        let (la, le) = (
            a.update(&b, Some(&labels), None).unwrap(),
            e.update(&b, Some(&labels), None).unwrap(),
        );
        assert!((la - le).abs() < 1e-5 * (1.0 + le.abs()), "step {step}: loss {la} vs {le}");
    }
}

#[test]
fn an_update_on_two_threads_has_one_threads_bits() {
    // dqn.update_threads = 2: the same losses every update and the same saved weights as one
    // thread, for the plain critic, the pattern agent's margin (exact and on the training
    // pass) and the demonstrator's next actions; the split of the targets moves meanwhile.
    let err = DqnConfig {
        update_threads: 65,
        ..Default::default()
    }
    .validate()
    .unwrap_err()
    .to_string();
    assert!(err.contains("dqn.update_threads = 65"), "{err}");
    let (pats, b, labels) = pattern_batch(60, 17);
    let next: Vec<usize> = labels.iter().map(|&l| (l + 3) % 60).collect();
    let pattern = DqnConfig {
        branch_advantage: true,
        lr: 1e-3,
        margin_weight: 2.0,
        shortlist: 8,
        tau: 0.05,
        ..Default::default()
    };
    let cases = [
        (
            DqnConfig {
                lr: 1e-3,
                ..Default::default()
            },
            false,
            false,
        ),
        (pattern.clone(), true, false),
        (
            DqnConfig {
                margin_shortlist: 2,
                ..pattern.clone()
            },
            true,
            false,
        ),
        (DqnConfig { shortlist: 0, ..pattern }, true, true),
    ];
    let dir = tempfile::tempdir().unwrap();
    for (case, (cfg, with_labels, with_next)) in cases.into_iter().enumerate() {
        let mut saved = Vec::new();
        let mut losses = Vec::new();
        for threads in [1, 2] {
            let cfg = DqnConfig {
                update_threads: threads,
                ..cfg.clone()
            };
            let mut agent = DqnAgent::new(41, &pats, &cfg, &mut rng(9, 0)).unwrap();
            let mut l = Vec::new();
            for _ in 0..40 {
                l.push(
                    agent
                        .update(&b, with_labels.then_some(&labels[..]), with_next.then_some(&next[..]))
                        .unwrap()
                        .to_bits(),
                );
                agent.sync_target().unwrap();
            }
            let path = dir.path().join(format!("case{case}_t{threads}.safetensors"));
            agent.save(&path).unwrap();
            saved.push(std::fs::read(&path).unwrap());
            losses.push(l);
        }
        assert_eq!(losses[0], losses[1], "case {case}: losses");
        assert!(saved[0] == saved[1], "case {case}: weights differ");
    }
}

/// JSRL's jump start: with the guide's horizon past every episode's end, each training episode
/// is the demonstrator's own (a PPO sprinter snapped to the library's nearest pattern: one
/// trajectory at difficulty 0); with none, the DQN's random first decisions fall at once; the
/// horizon shrinks to 0 on its curriculum; without a demonstrator it is refused.
#[test]
fn jump_start_hands_each_episodes_first_decisions_to_the_guide() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let teacher = root.join("agents/sprint/seed_0/best");
    let opened = musclepat::agent::open_agent(&teacher, false).unwrap();
    let on = opened.env();
    let cfg = musclepat::dqn::DqnTrainConfig {
        env: "runner".into(),
        runner: musclepat::env::RunnerConfig {
            difficulty: 0,
            ..on.runner.clone()
        },
        library: Some(root.join("patterns/sprint0-r2.json")),
        demo: Some(teacher.clone()),
        total_steps: 500,
        checkpoint_every: 500,
        tensorboard: false,
        dqn: musclepat::dqn::DqnConfig {
            action_repeat: on.action_repeat,
            learning_starts: 100_000,
            jump_start: 1000,
            jump_start_until: 100_000,
            ..Default::default()
        },
        ..Default::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let distances = |cfg: &musclepat::dqn::DqnTrainConfig, name: &str| -> Vec<f64> {
        musclepat::dqn::train(cfg, &dir.path().join(name), false, false, musclepat::agent::DOOR).unwrap();
        let csv = std::fs::read_to_string(dir.path().join(name).join("seed_0/train.csv"))
            .or_else(|_| std::fs::read_to_string(dir.path().join(name).join("train.csv")))
            .unwrap();
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        let col = header.iter().position(|h| *h == "distance").unwrap();
        csv.lines()
            .skip(1)
            .map(|l| l.split(',').nth(col).unwrap().parse().unwrap())
            .collect()
    };
    let guided = distances(&cfg, "guided");
    assert!(guided.len() >= 2, "{guided:?}");
    assert!(
        guided.iter().all(|&d| d == guided[0] && d > 10.0),
        "every episode the sprinter's: {guided:?}"
    );
    let alone = distances(
        &musclepat::dqn::DqnTrainConfig {
            dqn: musclepat::dqn::DqnConfig {
                jump_start: 0,
                ..cfg.dqn.clone()
            },
            ..cfg.clone()
        },
        "alone",
    );
    assert!(alone.iter().take(3).all(|&d| d < 3.0), "random patterns fall: {alone:?}");
    // The curriculum: the full horizon at step 0, half way at half the run, none at its end.
    use musclepat::dqn::jump_start_at;
    assert_eq!(
        (jump_start_at(&cfg, 0), jump_start_at(&cfg, 50_000), jump_start_at(&cfg, 100_000)),
        (1000, 500, 0)
    );
    let err = musclepat::dqn::DqnTrainConfig { demo: None, ..cfg.clone() }.validate().unwrap_err();
    assert!(format!("{err}").contains("dqn.jump_start"), "{err}");
}

/// `dqn.advantage_fit`: the per-muscle advantage fitted to a PPO runner's choices before the
/// first decision makes the DQN's greedy pattern the runner's on most of its states (a fresh
/// DQN's almost never); training saves the fitted weights; it needs a demonstrator and the
/// advantage.
#[test]
fn advantage_fit_starts_the_greedy_pattern_at_the_teachers() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let teacher = root.join("agents/opensim-runner/seed_1/best");
    let opened = musclepat::agent::open_agent(&teacher, false).unwrap();
    let on = opened.env();
    let cfg = musclepat::dqn::DqnTrainConfig {
        env: "runner".into(),
        runner: on.runner.clone(),
        library: Some(root.join("patterns/opensim-race1-r2.json")),
        demo: Some(teacher.clone()),
        total_steps: 1,
        checkpoint_every: 1,
        tensorboard: false,
        dqn: musclepat::dqn::DqnConfig {
            action_repeat: on.action_repeat,
            learning_starts: 100_000,
            branch_advantage: true,
            batch_size: 64,
            advantage_fit: 1500,
            advantage_fit_episodes: 2,
            ..Default::default()
        },
        ..Default::default()
    };
    cfg.validate().unwrap();
    let lib = musclepat::harvest::PatternLibrary::load(cfg.library.as_ref().unwrap()).unwrap();
    let (mut agent, _, set) = musclepat::dqn::agent_for(&cfg).unwrap();
    let patterns = lib.action_set(None, Default::default()).unwrap();
    let demo = musclepat::dqn::Demonstrator::new(opened, &lib, &patterns, &cfg).unwrap();
    let fresh = {
        let (mut unfitted, _, _) = musclepat::dqn::agent_for(&cfg).unwrap();
        let none = musclepat::dqn::DqnTrainConfig {
            dqn: musclepat::dqn::DqnConfig {
                advantage_fit: 0,
                ..cfg.dqn.clone()
            },
            ..cfg.clone()
        };
        musclepat::dqn::demo::fit_advantage(&mut unfitted, &demo, &set, &none).unwrap()
    };
    let fit = musclepat::dqn::demo::fit_advantage(&mut agent, &demo, &set, &cfg).unwrap();
    assert!(fit.states > 300, "{fit:?}");
    assert!(fresh.agreement < 0.1 && fit.agreement > 0.6, "fresh {fresh:?}, fitted {fit:?}");
    assert!(fresh.loss.is_nan() && fit.loss < 0.5, "fresh {fresh:?} (no step), fitted {fit:?}");
    // Training fits the same weights before its first decision.
    let dir = tempfile::tempdir().unwrap();
    musclepat::dqn::train(&cfg, dir.path(), false, false, musclepat::agent::DOOR).unwrap();
    let (trained, _, _) = musclepat::dqn::load_agent(dir.path()).unwrap();
    let (obs, n) = demo_states(&cfg, &demo, &set);
    assert_eq!(trained.greedy_exact(&obs, n).unwrap(), agent.greedy_exact(&obs, n).unwrap());
    // Off, a config is written as before the fit existed (same bytes).
    let off = toml::to_string(&musclepat::dqn::DqnTrainConfig::default()).unwrap();
    assert!(!off.contains("advantage_fit"), "{off}");
    assert!(toml::to_string(&cfg).unwrap().contains("advantage_fit = 1500"));
    for (set_field, unset) in [("demo", true), ("dqn.branch_advantage", false)] {
        let mut bad = cfg.clone();
        if unset {
            bad.demo = None;
        } else {
            bad.dqn.branch_advantage = false;
        }
        let err = format!("{}", bad.validate().unwrap_err());
        assert!(err.contains("dqn.advantage_fit"), "without {set_field}: {err}");
    }
}

/// The observations of one demonstrator episode in `cfg`'s env, and their count.
fn demo_states(
    cfg: &musclepat::dqn::DqnTrainConfig,
    demo: &musclepat::dqn::Demonstrator,
    set: &musclepat::actions::ActionSet,
) -> (Vec<f32>, usize) {
    use musclepat::env::Env;
    let mut env = musclepat::dqn::build_env(cfg).unwrap();
    let mut obs = env.reset(Some(7));
    let (mut all, mut n) = (Vec::new(), 0);
    loop {
        all.extend_from_slice(&obs);
        n += 1;
        let step = env.step(&set.env_actions[demo.choose(&obs).unwrap()]).unwrap();
        if step.terminated || step.truncated {
            return (all, n);
        }
        obs = step.observation;
    }
}
