//! Shared by the targets that need a real run folder: tiny DDPG (Pendulum), DQN and PPO
//! (CartPole) runs, trained once per fuzzing process, that each input then corrupts a copy of.
use musclepat::ddpg::TrainConfig;
use musclepat::dqn::DqnTrainConfig;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

#[allow(dead_code)] // each target uses some of the runs
pub struct Templates {
    _root: tempfile::TempDir,
    pub ddpg: PathBuf,
    pub ddpg_cfg: TrainConfig,
    pub dqn: PathBuf,
    pub dqn_cfg: DqnTrainConfig,
    pub ppo: PathBuf,
}

pub fn templates() -> &'static Templates {
    static T: OnceLock<Templates> = OnceLock::new();
    T.get_or_init(|| {
        let root = tempfile::tempdir().unwrap();
        let mut ddpg_cfg = musclepat::presets::train("pendulum").unwrap();
        ddpg_cfg.total_steps = 60;
        ddpg_cfg.checkpoint_every = 30;
        ddpg_cfg.eval_every = 0;
        ddpg_cfg.ddpg.learning_starts = 20;
        ddpg_cfg.ddpg.batch_size = 8;
        ddpg_cfg.ddpg.buffer_size = 100;
        let ddpg = root.path().join("ddpg");
        musclepat::ddpg::train(&ddpg_cfg, &ddpg, false, false).unwrap();
        let mut dqn_cfg = musclepat::presets::dqn("dqn-cartpole").unwrap();
        dqn_cfg.total_steps = 60;
        dqn_cfg.checkpoint_every = 30;
        dqn_cfg.eval_every = 0;
        dqn_cfg.dqn.learning_starts = 20;
        dqn_cfg.dqn.batch_size = 8;
        dqn_cfg.dqn.buffer_size = 100;
        dqn_cfg.dqn.train_freq = 4;
        dqn_cfg.dqn.gradient_steps = 1;
        dqn_cfg.dqn.hidden = vec![16, 16];
        let dqn = root.path().join("dqn");
        musclepat::dqn::train(&dqn_cfg, &dqn, false, false, musclepat::agent::DOOR).unwrap();
        let mut ppo_cfg = musclepat::presets::ppo("ppo-cartpole").unwrap();
        ppo_cfg.total_steps = 256;
        ppo_cfg.checkpoint_every = 128;
        ppo_cfg.eval_every = 128;
        ppo_cfg.eval_episodes = 1;
        ppo_cfg.ppo.num_envs = 1;
        ppo_cfg.ppo.num_steps = 64;
        let ppo = root.path().join("ppo");
        musclepat::ppo::train(&ppo_cfg, &ppo, false, false).unwrap();
        Templates {
            _root: root,
            ddpg,
            ddpg_cfg,
            dqn,
            dqn_cfg,
            ppo,
        }
    })
}

/// A copy of a run folder (files and one level of subfolders) under `into`.
pub fn copy_run(from: &Path, into: &Path) -> PathBuf {
    let to = into.join("run");
    for entry in walk(from) {
        let rel = entry.strip_prefix(from).unwrap();
        let dst = to.join(rel);
        std::fs::create_dir_all(dst.parent().unwrap()).unwrap();
        std::fs::copy(&entry, &dst).unwrap();
    }
    to
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}
