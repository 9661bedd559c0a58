//! The one door (`musclepat::agent::open_agent`): every shipped agent opens through it whatever
//! its learner, new configs name their learner, and a bad folder is an error naming its file.

use musclepat::agent::{Open, TrainedAgent, open_agent, open_agent_with};
use musclepat::env::Env;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every shipped agent folder: `agents/NAME` or `agents/NAME/seed_S`.
fn shipped() -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(root().join("agents")).unwrap() {
        let p = e.unwrap().path();
        if p.join("config.toml").exists() {
            out.push(p);
        } else if p.is_dir() {
            out.extend(musclepat::run::agent_dirs(&p).unwrap());
        }
    }
    out.sort();
    out
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let dst = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &dst);
        } else {
            std::fs::copy(&p, &dst).unwrap();
        }
    }
}

#[test]
fn every_shipped_agent_opens_and_acts_through_the_door() {
    let agents = shipped();
    assert!(agents.len() >= 20, "{} shipped agents", agents.len());
    let mut learners = std::collections::BTreeSet::new();
    for dir in &agents {
        let agent = open_agent(dir, false).unwrap_or_else(|e| panic!("{}: {e:#}", dir.display()));
        let mut env = agent.env().build().unwrap();
        let obs = env.reset(Some(0));
        let d = agent.decide(&obs).unwrap();
        assert_eq!(d.action.len(), 18, "{}", dir.display());
        assert_eq!(agent.act(&obs).unwrap(), d.action);
        // The recogniser agrees with the tables the folder was saved with.
        let text = std::fs::read_to_string(dir.join("config.toml")).unwrap();
        let expected = if text.contains("\n[ppo]") {
            "ppo"
        } else if text.contains("\n[dqn]") {
            "dqn"
        } else {
            "ddpg"
        };
        assert_eq!(agent.learner(), expected, "{}", dir.display());
        learners.insert(agent.variant());
        if musclepat::run::kept_agent(dir).is_some() || musclepat::run::best_weights(dir).is_some() {
            open_agent(dir, true).unwrap_or_else(|e| panic!("{} best: {e:#}", dir.display()));
        }
    }
    assert_eq!(learners.into_iter().collect::<Vec<_>>(), ["ddpg", "dqn", "ppo"]);
}

#[test]
fn what_an_agent_lacks_is_a_named_error() {
    let ppo = open_agent(&root().join("agents/sprint/seed_0"), false).unwrap();
    assert!(ppo.critic().is_none() && ppo.sampler().is_some() && !ppo.continuous_outputs());
    let e = ppo.require_critic("plot qrange").err().unwrap().to_string();
    assert!(e.contains("agents/sprint/seed_0") && e.contains("a ppo agent has no critic"), "{e}");
    let e = open_agent_with(
        &root().join("agents/sprint/seed_0"),
        &Open {
            best: false,
            target_actor: true,
        },
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("a PPO agent has no target actor"), "{e}");
    let ddpg = open_agent(&root().join("agents/quick/seed_4"), false).unwrap();
    assert!(ddpg.critic().and_then(|c| c.network()).is_some() && ddpg.sampler().is_none() && ddpg.continuous_outputs());
    let e = ddpg.require_sampler("a sampled rung").err().unwrap().to_string();
    assert!(e.contains("a ddpg agent has no sampled policy"), "{e}");
    let e = open_agent(&root().join("agents/quick/seed_4"), true).err().unwrap().to_string();
    assert!(e.contains("no best weights"), "{e}");
}

#[test]
fn a_dqn_critic_values_its_own_set_and_a_library() {
    let dqn = open_agent(&root().join("agents/dqn-paper/seed_0"), false).unwrap();
    let set = dqn.action_set().unwrap().to_vec();
    let mut env = dqn.env().build().unwrap();
    let obs = env.reset(Some(3));
    let d = dqn.decide(&obs).unwrap();
    let critic = dqn.critic().unwrap();
    let q = critic.q_values(&obs, None).unwrap();
    assert_eq!(q.len(), set.len());
    assert_eq!(set[d.index.unwrap()], d.action);
    assert_eq!(critic.q_of(&obs, &d).unwrap(), q[musclepat::util::argmax(&q)]);
}

#[test]
fn a_new_run_names_its_learner_and_a_foreign_one_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = musclepat::ddpg::TrainConfig {
        env: "pendulum".into(),
        total_steps: 60,
        checkpoint_every: 30,
        ..Default::default()
    };
    let run = tmp.path().join("ddpg");
    musclepat::ddpg::train(&cfg, &run, false, false).unwrap();
    let text = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(text.starts_with("learner = \"ddpg\"\n"), "{text}");
    assert_eq!(open_agent(&run, false).unwrap().learner(), "ddpg");
    // A config naming another learner than its tables: the learner reading it says which.
    std::fs::write(run.join("config.toml"), text.replacen("learner = \"ddpg\"", "learner = \"ppo\"", 1)).unwrap();
    let e = format!("{:#}", open_agent(&run, false).err().unwrap());
    assert!(e.contains("config.toml"), "{e}");
    std::fs::write(run.join("config.toml"), text.replacen("learner = \"ddpg\"", "learner = \"a2c\"", 1)).unwrap();
    let e = format!("{:#}", open_agent(&run, false).err().unwrap());
    assert!(
        e.contains("config.toml: learner = \"a2c\": must be one of ddpg, dqn, ppo, sac"),
        "{e}"
    );
    std::fs::write(run.join("config.toml"), text.replacen("learner = \"ddpg\"", "learner = 3", 1)).unwrap();
    let e = format!("{:#}", open_agent(&run, false).err().unwrap());
    assert!(e.contains("learner = 3 is not a string"), "{e}");
    // A mutated env name (found by fuzz/open_agent): named with its file and field.
    std::fs::write(
        run.join("config.toml"),
        text.replacen("env = \"pendulum\"", "env = \"perdulum\"", 1),
    )
    .unwrap();
    let e = format!("{:#}", open_agent(&run, false).err().unwrap());
    assert!(
        e.contains("config.toml") && e.contains("env = \"perdulum\": must be one of pendulum, cartpole, runner"),
        "{e}"
    );
    let e = format!("{:#}", open_agent(tmp.path(), false).err().unwrap());
    assert!(e.contains("not an agent folder (no config.toml)"), "{e}");
}

#[test]
fn a_config_without_a_learner_key_is_known_by_a_registered_learners_table() {
    use musclepat::agent::{learner_of_config, learners};
    for learner in learners() {
        let text = format!("env = \"runner\"\n[{learner}]\nseed = 0\n");
        assert_eq!(learner_of_config(&text, "c.toml").unwrap(), learner, "{text}");
    }
    // A DQN saved with a DDPG table beside its own (an explorer's) is a DQN; no table: DDPG.
    assert_eq!(learner_of_config("[ddpg]\n[dqn]\n", "c.toml").unwrap(), "dqn");
    assert_eq!(learner_of_config("env = \"runner\"\n", "c.toml").unwrap(), "ddpg");
    let e = format!("{:#}", learner_of_config("env = ", "c.toml").err().unwrap());
    assert!(e.starts_with("c.toml: not TOML"), "{e}");
}

#[test]
fn a_corrupt_folder_of_every_learner_names_its_file() {
    for (name, agent) in [
        ("ddpg", "agents/quick/seed_4"),
        ("dqn", "agents/dqn-paper/seed_0"),
        ("ppo", "agents/ppo-bernoulli/seed_0"),
    ] {
        for file in ["config.toml", "checkpoint/model.safetensors"] {
            let tmp = tempfile::tempdir().unwrap();
            let dir = tmp.path().join(name);
            copy_dir(&root().join(agent), &dir);
            let path = dir.join(file);
            let bytes = std::fs::read(&path).unwrap();
            // The config cut inside its first string; the weights inside their header.
            let keep = if file == "config.toml" {
                bytes.iter().position(|&b| b == b'"').unwrap() + 3
            } else {
                100
            };
            std::fs::write(&path, &bytes[..keep.min(bytes.len())]).unwrap();
            let e = format!(
                "{:#}",
                open_agent(&dir, false)
                    .err()
                    .unwrap_or_else(|| panic!("{name} {file} opened truncated"))
            );
            let base = Path::new(file).file_name().unwrap().to_str().unwrap();
            assert!(e.contains(base), "{name} {file}: {e}");
        }
    }
}

/// What a consumer asks of any agent, written once: the door's own trait object.
fn greedy_distance(agent: &dyn TrainedAgent, seed: u64) -> f64 {
    let mut env = agent.env().build().unwrap();
    let mut obs = env.reset(Some(seed));
    loop {
        let s = env.step(&agent.act(&obs).unwrap()).unwrap();
        obs = s.observation;
        if s.terminated || s.truncated {
            return s.info.distance.unwrap();
        }
    }
}

#[test]
fn the_door_runs_an_agent_as_eval_does() {
    let dir = root().join("agents/quick/seed_4");
    let agent = open_agent(&dir, false).unwrap();
    let opts = musclepat::evaluate::EvalOptions {
        episodes: 1,
        ..Default::default()
    };
    let (kind, stats) = musclepat::evaluate::evaluate(&dir, &opts).unwrap();
    assert_eq!(kind, "ddpg");
    let d = greedy_distance(agent.as_ref(), musclepat::run::EVAL_SEED_BASE);
    assert_eq!(stats.mean_distance.unwrap(), d);
}
