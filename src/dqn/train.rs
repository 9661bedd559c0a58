//! DQN training: what DQN does inside the shared off-policy loop ([`crate::run::offpolicy::train`]), how
//! it acts (epsilon-greedy over the action set; a demonstrator first, or guiding each episode's start
//! as JSRL's jump start), stores n-step returns and learns. A config with `dqn.decoupled` trains
//! DecQN ([`super::decqn`]) instead.

use super::shared::{LossState, NStepWindow, epsilon_at, run_loop, update_at};
use super::{Demonstrator, DqnAgent, DqnSummary, DqnTrainConfig, EXPLORE_HOLD_MAX, agent_for, decqn};
use crate::actions::ActionSet;
use crate::env::{Env, Step};
use crate::harvest::PatternLibrary;
use crate::run::ReplayBuffer;
use crate::run::agent::{Door, Open};
use crate::run::ckpt_dir;
use crate::run::offpolicy::Learner;
use crate::util::{Rng, write_atomic};
use anyhow::{Context, Result, bail};
use rand::Rng as _;
use std::path::Path;

/// Train one DQN agent into `dir`; with `resume`, continue bit-for-bit from its checkpoint.
/// `door` (`musclepat::agent::DOOR`) opens the agents a config names: its demonstrator
/// (`demo`, any learner) and its first critic (`init_critic`).
///
/// Over a pattern library (`library`, its patterns the only actions) on the runner, or over
/// CartPole's two actions:
///
/// ```
/// use musclepat::dqn::{self, DqnTrainConfig};
///
/// let dir = tempfile::tempdir()?;
/// let cfg = DqnTrainConfig { env: "cartpole".into(), total_steps: 600, checkpoint_every: 300, ..Default::default() };
/// let summary = dqn::train(&cfg, dir.path(), false, false, musclepat::agent::DOOR)?;
/// assert_eq!((summary.steps, summary.actions), (600, 2));
/// assert!(dqn::evaluate(dir.path(), 3)?.mean_return > 0.0);
/// # Ok::<(), anyhow::Error>(())
/// ```
pub fn train(cfg: &DqnTrainConfig, dir: &Path, resume: bool, progress: bool, door: Door) -> Result<DqnSummary> {
    train_until(cfg, dir, resume, progress, None, door)
}

/// [`train`], but stop at the first checkpoint at or after agent step `stop_after` (a time
/// slice of a longer run, e.g. a batch job's wall-clock limit); `resume` continues it.
pub fn train_until(
    cfg: &DqnTrainConfig,
    dir: &Path,
    resume: bool,
    progress: bool,
    stop_after: Option<u64>,
    door: Door,
) -> Result<DqnSummary> {
    let d = &cfg.dqn;
    cfg.validate()?;
    if d.decoupled {
        return decqn::train_until(cfg, dir, resume, progress, stop_after);
    }
    let (mut agent, mut env, set) = agent_for(cfg)?;
    if let Some(src) = &cfg.init_critic {
        let source = door(src, &Open::default()).with_context(|| format!("init_critic {}", src.display()))?;
        super::init_critic(&mut agent, source.as_ref(), cfg)?;
    }
    let obs_dim = env.observation_size();
    // The library's patterns again, read once for the demonstrator's labels and the counts.
    let lib = match &cfg.library {
        Some(l) if cfg.demo.is_some() || d.explore_by_count => {
            let lib = PatternLibrary::load(l)?;
            let pats = lib.action_set(cfg.top, cfg.expansion)?;
            Some((lib, pats))
        }
        _ => None,
    };
    let demo = match (&cfg.demo, &lib) {
        (Some(dir), Some((lib, pats))) => {
            let teacher = door(dir, &Open::default()).with_context(|| format!("demo {}", dir.display()))?;
            Some(Demonstrator::new(teacher, lib, pats, cfg)?)
        }
        (Some(dir), None) => bail!("demo {}: a demonstrator needs a pattern library (library)", dir.display()),
        (None, _) => None,
    };
    // A resumed run's weights come from its checkpoint.
    if d.advantage_fit > 0 && !crate::run::resumable(dir, resume)? {
        let teacher = demo.as_ref().context("dqn.advantage_fit needs a demonstrator (demo)")?;
        let fit = super::demo::fit_advantage(&mut agent, teacher, &set, cfg)?;
        if progress {
            eprintln!(
                "[{}] advantage fitted to the demonstrator on {} states: loss {:.4}, greedy = its pattern on {:.1}%",
                dir.display(),
                fit.states,
                fit.loss,
                100.0 * fit.agreement
            );
        }
    }
    let counts = lib
        .as_ref()
        .filter(|_| d.explore_by_count)
        .map(|(lib, pats)| pats.iter().map(|p| lib.count(p)).collect());
    let names = serde_json::to_string_pretty(&set.names)?.into_bytes();
    let explore = Exploration::new(d, counts, set.env_actions.len())?;
    let mut learner = Dqn {
        explore,
        cfg,
        agent,
        // Replay action rows are [index, k]: the action's index and the rewards summed (n-step).
        replay: ReplayBuffer::new(obs_dim, 2, d.buffer_size),
        set,
        demo,
        window: NStepWindow::new(),
        action: 0,
        episode_step: 0,
        guided: 0,
        eps: d.exploration_initial_eps,
        loss: f32::NAN,
        obs_dim,
    };
    let s = run_loop(
        &mut learner,
        &mut env,
        cfg,
        dir,
        (resume, progress, stop_after),
        vec![("actions.json", names)],
    )?;
    Ok(DqnSummary {
        steps: s.steps,
        episodes: s.episodes,
        recent_return: s.recent_return,
        sps: s.sps,
        actions: learner.set.env_actions.len(),
    })
}

/// How a DQN picks its exploratory actions: uniformly or by the library's counts
/// (`dqn.explore_by_count`), each for one decision or held (`dqn.explore_hold`).
struct Exploration {
    /// Cumulative weights of the actions (None: uniform).
    cumulative: Option<Vec<f64>>,
    /// Cumulative probabilities of holding for 1, 2, ... decisions (None: one decision).
    hold: Option<Vec<f64>>,
    /// The action being held and the decisions it still has.
    held: Option<(usize, usize)>,
}

impl Exploration {
    /// `counts`: the harvest count of each of the `n_act` actions (`dqn.explore_by_count`).
    fn new(d: &super::DqnConfig, counts: Option<Vec<u64>>, n_act: usize) -> Result<Self> {
        let cumulative = match (counts, d.explore_by_count) {
            (Some(c), true) => {
                if c.len() != n_act {
                    bail!("dqn.explore_by_count: {} counts for {n_act} actions", c.len());
                }
                Some(cumsum(c.iter().map(|&n| n.max(1) as f64)))
            }
            (None, true) => bail!("dqn.explore_by_count = true: the counts come from a pattern library (library, or --library)"),
            (_, false) => None,
        };
        let hold = (d.explore_hold > 0.0).then(|| cumsum((1..=EXPLORE_HOLD_MAX).map(|n| (n as f64).powf(-d.explore_hold))));
        Ok(Exploration {
            cumulative,
            hold,
            held: None,
        })
    }

    /// An exploratory action, a new one or the one held.
    fn action(&mut self, n_act: usize, rng: &mut Rng) -> usize {
        if let Some((a, left)) = self.held.take() {
            if left > 1 {
                self.held = Some((a, left - 1));
            }
            return a;
        }
        let a = match &self.cumulative {
            Some(c) => draw(c, rng),
            None => rng.random_range(0..n_act),
        };
        if let Some(h) = &self.hold {
            let n = draw(h, rng) + 1;
            if n > 1 {
                self.held = Some((a, n - 1));
            }
        }
        a
    }

    /// Whether an action is being held (the next decision is exploratory whatever epsilon).
    fn holding(&self) -> bool {
        self.held.is_some()
    }
}

/// Running sums of `w`.
fn cumsum(w: impl Iterator<Item = f64>) -> Vec<f64> {
    w.scan(0.0, |t, x| {
        *t += x;
        Some(*t)
    })
    .collect()
}

/// An index drawn with the probabilities of cumulative weights `c`.
fn draw(c: &[f64], rng: &mut Rng) -> usize {
    let x = rng.random::<f64>() * c[c.len() - 1];
    c.partition_point(|&t| t <= x).min(c.len() - 1)
}

/// DQN's part of the off-policy loop: Q over the action set, n-step returns, a target network.
struct Dqn<'a> {
    cfg: &'a DqnTrainConfig,
    /// Exploratory actions.
    explore: Exploration,
    agent: DqnAgent,
    replay: ReplayBuffer,
    set: ActionSet,
    demo: Option<Demonstrator>,
    /// The episode's last steps, for n-step returns.
    window: NStepWindow<usize>,
    /// The index of the action just taken.
    action: usize,
    /// Decisions taken in this episode (the jump start's clock).
    episode_step: u64,
    /// The jump start's horizon for this episode, fixed at its start.
    guided: u64,
    /// Epsilon at the last step.
    eps: f64,
    loss: f32,
    obs_dim: usize,
}

impl Learner for Dqn<'_> {
    type State = LossState;
    const COLUMNS: &'static str = ",qf_loss,epsilon";

    fn begin_episode(&mut self, step: u64, _rng: &mut Rng) -> Result<()> {
        self.window.clear();
        self.episode_step = 0;
        self.guided = if self.demo.is_some() {
            super::config::jump_start_at(self.cfg, step)
        } else {
            0
        };
        // A held action ends with its episode (checkpoints fall between episodes).
        self.explore.held = None;
        Ok(())
    }

    fn act(&mut self, obs: &[f32], step: u64, rng: &mut Rng) -> Result<Vec<f32>> {
        // Uniform before learning starts, then epsilon-greedy on Q over the set.
        let d = &self.cfg.dqn;
        self.eps = epsilon_at(self.cfg, step);
        let n_act = self.set.env_actions.len();
        self.episode_step += 1;
        self.action = match &self.demo {
            // JSRL: the guide takes the episode's first decisions, greedily.
            Some(dm) if self.episode_step <= self.guided => dm.choose(obs)?,
            // The demonstrator acts first, epsilon-greedy around its own choice.
            Some(dm) if step < d.demo_steps => {
                if rng.random::<f64>() < self.eps {
                    rng.random_range(0..n_act)
                } else {
                    dm.choose(obs)?
                }
            }
            _ if self.explore.holding() => self.explore.action(n_act, rng),
            _ if step < d.learning_starts || rng.random::<f64>() < self.eps => self.explore.action(n_act, rng),
            _ => self.agent.act(obs)?,
        };
        Ok(self.set.env_actions[self.action].clone())
    }

    fn observe(&mut self, obs: &[f32], _action: &[f32], s: &Step, _step: u64, done: bool) -> Result<()> {
        let d = &self.cfg.dqn;
        let reward = ((s.reward + s.info.shaping) * d.reward_scale) as f32;
        let replay = &mut self.replay;
        self.window.push(
            (obs.to_vec(), self.action, reward),
            d.n_step,
            d.gamma as f32,
            done,
            |o0, a0, k, ret| replay.push(&o0, &[a0 as f32, k as f32], ret, &s.observation, s.terminated),
        );
        Ok(())
    }

    fn learn(&mut self, step: u64, rng: &mut Rng) -> Result<()> {
        let d = &self.cfg.dqn;
        if let Some(lr) = update_at(self.cfg, step, self.replay.len()) {
            if let Some(lr) = lr {
                self.agent.set_lr(lr);
            }
            for _ in 0..d.gradient_steps {
                let batch = self.replay.sample(d.batch_size, rng);
                let (labels, next_labels) = match &self.demo {
                    Some(dm) => (
                        (d.margin_weight > 0.0).then(|| dm.choose_batch(&batch.obs, batch.n)).transpose()?,
                        d.demo_targets.then(|| dm.choose_batch(&batch.next_obs, batch.n)).transpose()?,
                    ),
                    None => (None, None),
                };
                self.loss = self.agent.update(&batch, labels.as_deref(), next_labels.as_deref())?;
                if !self.loss.is_finite() {
                    bail!(
                        "step {step}: the DQN loss is {} (training diverged; lower dqn.lr = {} or dqn.reward_scale = {})",
                        self.loss,
                        d.lr,
                        d.reward_scale
                    );
                }
            }
        }
        if step.is_multiple_of(d.target_update_interval) {
            self.agent.sync_target()?;
        }
        Ok(())
    }

    fn policy(&mut self, obs: &[f32]) -> Result<Vec<f32>> {
        Ok(self.set.env_actions[self.agent.act(obs)?].clone())
    }

    fn log_values(&self) -> String {
        format!(",{},{:.4}", self.loss, self.eps)
    }

    fn progress_message(&self) -> String {
        format!("qf_loss {:.3} eps {:.2}", self.loss, self.eps)
    }

    fn log_line(&self) -> String {
        format!(" charts/epsilon {:.3}", self.eps)
    }

    fn save_checkpoint(&self, tmp: &Path) -> Result<()> {
        self.agent.save(&tmp.join("model.safetensors"))?;
        self.replay.save(&tmp.join("replay.safetensors"))
    }

    fn load_checkpoint(&mut self, ck: &Path) -> Result<()> {
        self.agent.load(&ck.join("model.safetensors"), true)?;
        self.replay = ReplayBuffer::load(&ck.join("replay.safetensors"), self.obs_dim, 2)?;
        Ok(())
    }

    fn save_best(&self, best: &Path) -> Result<()> {
        // `best/` is an agent folder, as DDPG's: every tool takes `--run .../best`.
        self.agent.save(&ckpt_dir(best).join("model.safetensors"))?;
        write_atomic(&best.join("config.toml"), toml::to_string_pretty(self.cfg)?.as_bytes())?;
        write_atomic(
            &best.join("actions.json"),
            serde_json::to_string_pretty(&self.set.names)?.as_bytes(),
        )
    }

    fn state(&self) -> LossState {
        LossState::of(self.loss)
    }

    fn restore(&mut self, state: LossState) {
        self.loss = state.loss();
    }
}

/// Train several seeds, one per core, into `out/seed_{s}`.
pub fn train_many(
    cfg: &DqnTrainConfig,
    seeds: &[u64],
    out: &Path,
    resume: bool,
    progress: bool,
    door: Door,
) -> Result<Vec<(u64, DqnSummary)>> {
    crate::util::per_core(seeds, |&seed| {
        let c = DqnTrainConfig { seed, ..cfg.clone() };
        train(&c, &out.join(format!("seed_{seed}")), resume, progress, door).map(|r| (seed, r))
    })
}

#[cfg(test)]
mod exploration_tests {
    use super::*;

    fn config(lib: Option<&Path>, by_count: bool, hold: f64) -> DqnTrainConfig {
        let mut c = DqnTrainConfig {
            env: "runner".into(),
            library: lib.map(Path::to_path_buf),
            ..Default::default()
        };
        c.dqn.explore_by_count = by_count;
        c.dqn.explore_hold = hold;
        c
    }

    #[test]
    fn exploration_by_count_draws_patterns_as_often_as_the_library_counted_them() -> Result<()> {
        let dir = tempfile::tempdir()?;
        let path = dir.path().join("top8.json");
        let lib = crate::harvest::paper_top8()?;
        lib.save(&path)?;
        let pats = lib.action_set(None, Default::default())?;
        let counts: Vec<u64> = pats.iter().map(|p| lib.count(p)).collect();
        let total = counts.iter().sum::<u64>() as f64;
        let mut ex = Exploration::new(&config(Some(&path), true, 0.0).dqn, Some(counts.clone()), pats.len())?;
        let mut rng = crate::util::rng(7, 0);
        let draws = 40_000;
        let mut seen = vec![0usize; pats.len()];
        for _ in 0..draws {
            seen[ex.action(pats.len(), &mut rng)] += 1;
        }
        for (s, c) in seen.iter().zip(&counts) {
            let (got, want) = (*s as f64 / draws as f64, *c as f64 / total);
            assert!((got - want).abs() < 0.01, "drawn {got:.4}, counted {want:.4}");
        }
        // Uniform without the option, from the same stream as before it existed.
        let mut ex = Exploration::new(&config(Some(&path), false, 0.0).dqn, None, pats.len())?;
        let (mut r1, mut r2) = (crate::util::rng(3, 0), crate::util::rng(3, 0));
        for _ in 0..100 {
            assert_eq!(ex.action(pats.len(), &mut r1), r2.random_range(0..pats.len()));
        }
        Ok(())
    }

    #[test]
    fn a_held_action_repeats_for_zeta_distributed_decisions_and_ends_with_the_episode() -> Result<()> {
        let mu = 2.0;
        let mut ex = Exploration::new(&config(None, false, mu).dqn, None, 1000)?;
        let mut rng = crate::util::rng(11, 0);
        // Runs of one action: the first decision, then the held ones.
        let mut lengths = Vec::new();
        for _ in 0..20_000 {
            let a = ex.action(1000, &mut rng);
            let mut n = 1;
            while ex.holding() {
                assert_eq!(ex.action(1000, &mut rng), a);
                n += 1;
            }
            lengths.push(n);
        }
        assert!(lengths.iter().all(|&n| (1..=EXPLORE_HOLD_MAX).contains(&n)));
        let z: f64 = (1..=EXPLORE_HOLD_MAX).map(|n| (n as f64).powf(-mu)).sum();
        let once = lengths.iter().filter(|&&n| n == 1).count() as f64 / lengths.len() as f64;
        assert!((once - 1.0 / z).abs() < 0.015, "P(hold 1) = {once:.3}, zeta's {:.3}", 1.0 / z);
        // An episode's start drops the hold.
        while !ex.holding() {
            ex.action(1000, &mut rng);
        }
        ex.held = None;
        assert!(!ex.holding());
        Ok(())
    }

    #[test]
    fn exploration_settings_out_of_range_are_refused_by_name() {
        // A preset may leave the library to the command line; training refuses the counts without it.
        assert!(config(None, true, 0.0).validate().is_ok());
        let err = Exploration::new(&config(None, true, 0.0).dqn, None, 8).err().unwrap().to_string();
        assert!(err.contains("dqn.explore_by_count") && err.contains("library"), "{err}");
        let mut decqn = config(None, true, 0.0);
        decqn.dqn.decoupled = true;
        let err = decqn.validate().unwrap_err().to_string();
        assert!(err.contains("dqn.explore_by_count"), "{err}");
        let err = config(None, false, 0.5).validate().unwrap_err().to_string();
        assert!(err.contains("dqn.explore_hold"), "{err}");
        assert!(config(None, false, 2.0).validate().is_ok());
        let mut decqn = config(None, false, 2.0);
        decqn.dqn.decoupled = true;
        let err = decqn.validate().unwrap_err().to_string();
        assert!(err.contains("dqn.explore_hold"), "{err}");
    }
}

#[cfg(test)]
mod loop_tests {
    #[test]
    fn the_csv_header_is_the_loops_columns_then_dqns() {
        use crate::run::offpolicy::{CSV_COLUMNS, Learner};
        assert_eq!(
            format!("{CSV_COLUMNS}{}", <super::Dqn as Learner>::COLUMNS),
            super::super::CSV_HEADER
        );
    }
}
