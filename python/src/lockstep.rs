//! Runners stepped in lockstep: the calling thread and each helper thread step their own shard
//! of envs (which stay warm in that core's cache), then take what is left of the others' (an env
//! that resets costs several steps, so fixed shards alone would wait on the slower one). Helpers spin for a moment between steps rather than sleep: on a VM waking a
//! sleeping thread costs more than a whole runner step, and each step would wait on it.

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

/// One env with its input and output of the current step.
struct Slot {
    env: RunEnv,
    needs_reset: bool,
    action: Vec<f32>,
    obs: Vec<f32>,
    out: Outcome,
    error: Option<anyhow::Error>,
}

impl Slot {
    /// Step the env (Gymnasium's `NEXT_STEP` autoreset: an env whose episode ended resets).
    fn step(&mut self) {
        self.error = None;
        if self.needs_reset {
            self.obs = self.env.reset(None);
            self.needs_reset = false;
            self.out = Outcome::default();
            return;
        }
        match self.env.step(&self.action) {
            Ok(s) => {
                self.out = Outcome::of(&s);
                self.needs_reset = s.terminated || s.truncated;
                self.obs = s.observation;
            }
            Err(e) => self.error = Some(e),
        }
    }
}

struct Signal {
    generation: AtomicU64,
    /// Per shard, how many of its envs have been taken this step.
    taken: Vec<AtomicUsize>,
    done: AtomicUsize,
    stop: AtomicBool,
}

/// `n` runners and the threads that step them.
pub struct Lockstep {
    slots: Arc<Vec<Mutex<Slot>>>,
    helpers: Vec<JoinHandle<()>>,
    signal: Arc<Signal>,
    width: usize,
    obs_size: usize,
}

fn lock(s: &Mutex<Slot>) -> MutexGuard<'_, Slot> {
    // A runner never panics while its slot is held (helpers catch), so poison leaves no torn state.
    s.lock().unwrap_or_else(|p| p.into_inner())
}

/// Step thread `t`'s shard, then whatever the other shards still hold.
fn work(slots: &[Mutex<Slot>], signal: &Signal, t: usize) {
    let shards = signal.taken.len();
    let per = slots.len().div_ceil(shards);
    for k in 0..shards {
        let shard = (t + k) % shards;
        let end = ((shard + 1) * per).min(slots.len());
        loop {
            let i = shard * per + signal.taken[shard].fetch_add(1, Ordering::AcqRel);
            if i >= end {
                break;
            }
            let mut s = lock(&slots[i]);
            if catch_unwind(AssertUnwindSafe(|| s.step())).is_err() {
                s.error = Some(anyhow::anyhow!("the runner panicked"));
            }
        }
    }
}

impl Lockstep {
    /// `threads` threads in all (at most one per env), the caller's among them.
    pub fn new(envs: Vec<RunEnv>, threads: usize) -> Self {
        let width = envs[0].action_space().size();
        let obs_size = envs[0].observation_size();
        let threads = threads.clamp(1, envs.len());
        let slots: Arc<Vec<Mutex<Slot>>> = Arc::new(
            envs.into_iter()
                .map(|env| {
                    Mutex::new(Slot {
                        env,
                        needs_reset: false,
                        action: vec![0.0; width],
                        obs: vec![0.0; obs_size],
                        out: Outcome::default(),
                        error: None,
                    })
                })
                .collect(),
        );
        let signal = Arc::new(Signal {
            generation: AtomicU64::new(0),
            taken: (0..threads).map(|_| AtomicUsize::new(0)).collect(),
            done: AtomicUsize::new(0),
            stop: AtomicBool::new(false),
        });
        let helpers = (1..threads)
            .map(|t| {
                let (slots, signal) = (slots.clone(), signal.clone());
                std::thread::spawn(move || helper(&slots, &signal, t))
            })
            .collect();
        Self {
            slots,
            helpers,
            signal,
            width,
            obs_size,
        }
    }

    pub fn len(&self) -> usize {
        self.slots.len()
    }

    pub fn threads(&self) -> usize {
        self.helpers.len() + 1
    }

    pub fn observation_size(&self) -> usize {
        self.obs_size
    }

    /// Reset every env (`seeds[i]` for env `i`), on the calling thread; observations row by row.
    pub fn reset(&mut self, seeds: &[Option<u64>]) -> Vec<f32> {
        let mut obs = Vec::with_capacity(self.len() * self.obs_size);
        for (slot, seed) in self.slots.iter().zip(seeds) {
            let mut s = lock(slot);
            s.needs_reset = false;
            obs.extend(s.env.reset(*seed));
        }
        obs
    }

    /// Step every env with its row of `actions` (`n x width`): observations row by row and
    /// each env's outcome. An env's error names it.
    pub fn step(&mut self, actions: &[f32]) -> anyhow::Result<(Vec<f32>, Vec<Outcome>)> {
        for (slot, a) in self.slots.iter().zip(actions.chunks(self.width)) {
            lock(slot).action.copy_from_slice(a);
        }
        for taken in &self.signal.taken {
            taken.store(0, Ordering::Release);
        }
        self.signal.done.store(0, Ordering::Release);
        self.signal.generation.fetch_add(1, Ordering::AcqRel);
        for h in &self.helpers {
            h.thread().unpark();
        }
        work(&self.slots, &self.signal, 0);
        let mut spins = 0u32;
        while self.signal.done.load(Ordering::Acquire) < self.helpers.len() {
            spins += 1;
            if spins < 1 << 16 {
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
        let mut obs = Vec::with_capacity(self.len() * self.obs_size);
        let mut out = Vec::with_capacity(self.len());
        for (i, slot) in self.slots.iter().enumerate() {
            let mut s = lock(slot);
            if let Some(e) = s.error.take() {
                return Err(e.context(format!("env {i}")));
            }
            obs.extend_from_slice(&s.obs);
            out.push(s.out);
        }
        Ok((obs, out))
    }
}

fn helper(slots: &[Mutex<Slot>], signal: &Signal, t: usize) {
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
        work(slots, signal, t);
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
