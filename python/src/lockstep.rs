//! Runners stepped in lockstep: the calling thread steps the first shard of envs while helper
//! threads step the others. Helpers spin for a moment between steps rather than sleep: on a VM
//! waking a sleeping thread costs more than a whole runner step, and each step waits on it.

use musclepat::env::{Env, RunEnv, Step};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long an idle helper spins before it parks.
const SPIN: Duration = Duration::from_millis(2);

/// What Python reads of one env's step.
#[derive(Default, Clone, Copy)]
pub struct Outcome {
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    pub distance: f64,
    pub fell: bool,
    pub blew_up: bool,
    pub shaping: f64,
}

impl Outcome {
    pub fn of(s: &Step) -> Self {
        Self {
            reward: s.reward,
            terminated: s.terminated,
            truncated: s.truncated,
            distance: s.info.distance.unwrap_or(0.0),
            fell: s.info.fell,
            blew_up: s.info.blew_up,
            shaping: s.info.shaping,
        }
    }
}

/// A contiguous run of envs with their inputs and outputs of the current step.
struct Shard {
    first: usize,
    envs: Vec<RunEnv>,
    needs_reset: Vec<bool>,
    actions: Vec<f32>,
    obs: Vec<f32>,
    out: Vec<Outcome>,
    error: Option<anyhow::Error>,
}

impl Shard {
    /// Step every env (Gymnasium's `NEXT_STEP` autoreset: an env whose episode ended resets).
    fn step(&mut self, width: usize, obs_size: usize) {
        self.error = None;
        let rows = self.actions.chunks(width).zip(self.obs.chunks_mut(obs_size));
        for (i, ((env, reset), (a, row))) in self.envs.iter_mut().zip(&mut self.needs_reset).zip(rows).enumerate() {
            if *reset {
                row.copy_from_slice(&env.reset(None));
                *reset = false;
                self.out[i] = Outcome::default();
                continue;
            }
            match env.step(a) {
                Ok(s) => {
                    self.out[i] = Outcome::of(&s);
                    *reset = s.terminated || s.truncated;
                    row.copy_from_slice(&s.observation);
                }
                Err(e) => {
                    self.error = Some(e.context(format!("env {}", self.first + i)));
                    return;
                }
            }
        }
    }
}

#[derive(Default)]
struct Signal {
    generation: AtomicU64,
    done: AtomicUsize,
    stop: AtomicBool,
}

/// `n` runners and the threads that step them.
pub struct Lockstep {
    shards: Vec<Arc<Mutex<Shard>>>,
    helpers: Vec<JoinHandle<()>>,
    signal: Arc<Signal>,
    n: usize,
    width: usize,
    obs_size: usize,
}

fn lock(s: &Mutex<Shard>) -> MutexGuard<'_, Shard> {
    // A helper never panics while holding its shard (it catches), so poison carries no torn state.
    s.lock().unwrap_or_else(|p| p.into_inner())
}

impl Lockstep {
    /// Split `envs` into `threads` shards (at most one per env); the caller's thread is one.
    pub fn new(envs: Vec<RunEnv>, threads: usize) -> Self {
        let n = envs.len();
        let width = envs[0].action_space().size();
        let obs_size = envs[0].observation_size();
        let threads = threads.clamp(1, n);
        let per = n.div_ceil(threads);
        let mut shards = Vec::new();
        let mut it = envs.into_iter();
        let mut first = 0;
        while first < n {
            let envs: Vec<RunEnv> = it.by_ref().take(per).collect();
            let k = envs.len();
            shards.push(Arc::new(Mutex::new(Shard {
                first,
                envs,
                needs_reset: vec![false; k],
                actions: vec![0.0; k * width],
                obs: vec![0.0; k * obs_size],
                out: vec![Outcome::default(); k],
                error: None,
            })));
            first += k;
        }
        let signal = Arc::new(Signal::default());
        let helpers = shards[1..]
            .iter()
            .map(|shard| {
                let (shard, signal) = (shard.clone(), signal.clone());
                std::thread::spawn(move || helper(&shard, &signal, width, obs_size))
            })
            .collect();
        Self {
            shards,
            helpers,
            signal,
            n,
            width,
            obs_size,
        }
    }

    pub fn len(&self) -> usize {
        self.n
    }

    pub fn threads(&self) -> usize {
        self.shards.len()
    }

    pub fn observation_size(&self) -> usize {
        self.obs_size
    }

    /// Reset every env (`seeds[i]` for env `i`), on the calling thread; observations row by row.
    pub fn reset(&mut self, seeds: &[Option<u64>]) -> Vec<f32> {
        let mut obs = Vec::with_capacity(self.n * self.obs_size);
        let mut seeds = seeds.iter();
        for shard in &self.shards {
            let mut s = lock(shard);
            s.needs_reset.fill(false);
            for env in &mut s.envs {
                obs.extend(env.reset(*seeds.next().unwrap_or(&None)));
            }
        }
        obs
    }

    /// Step every env with its row of `actions` (`n x width`): observations row by row and
    /// each env's outcome. An env's error names it.
    pub fn step(&mut self, actions: &[f32]) -> anyhow::Result<(Vec<f32>, Vec<Outcome>)> {
        let (width, obs_size) = (self.width, self.obs_size);
        for shard in &self.shards {
            let mut s = lock(shard);
            let (a, k) = (s.first * width, s.envs.len() * width);
            s.actions.copy_from_slice(&actions[a..a + k]);
        }
        self.signal.done.store(0, Ordering::Release);
        self.signal.generation.fetch_add(1, Ordering::AcqRel);
        for h in &self.helpers {
            h.thread().unpark();
        }
        lock(&self.shards[0]).step(width, obs_size);
        let mut spins = 0u32;
        while self.signal.done.load(Ordering::Acquire) < self.helpers.len() {
            spins += 1;
            if spins < 1 << 16 {
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
        let mut obs = Vec::with_capacity(self.n * obs_size);
        let mut out = Vec::with_capacity(self.n);
        for shard in &self.shards {
            let mut s = lock(shard);
            if let Some(e) = s.error.take() {
                return Err(e);
            }
            obs.extend_from_slice(&s.obs);
            out.extend_from_slice(&s.out);
        }
        Ok((obs, out))
    }
}

fn helper(shard: &Mutex<Shard>, signal: &Signal, width: usize, obs_size: usize) {
    let mut seen = 0;
    loop {
        let idle = Instant::now();
        loop {
            if signal.stop.load(Ordering::Acquire) {
                return;
            }
            let g = signal.generation.load(Ordering::Acquire);
            if g != seen {
                seen = g;
                break;
            }
            if idle.elapsed() < SPIN {
                std::hint::spin_loop();
            } else {
                std::thread::park_timeout(Duration::from_millis(5));
            }
        }
        let mut s = lock(shard);
        if catch_unwind(AssertUnwindSafe(|| s.step(width, obs_size))).is_err() {
            s.error = Some(anyhow::anyhow!("env {}: the runner panicked", s.first));
        }
        drop(s);
        signal.done.fetch_add(1, Ordering::AcqRel);
    }
}

impl Drop for Lockstep {
    fn drop(&mut self) {
        self.signal.stop.store(true, Ordering::Release);
        for h in self.helpers.drain(..) {
            h.thread().unpark();
            let _ = h.join();
        }
    }
}
