//! Agent folders through the door: each learner's (DDPG, DQN, PPO) `config.toml` or
//! `model.safetensors` replaced by the fuzz bytes, truncated, or mutated byte by byte, then
//! opened with `musclepat::agent::open_agent` (final and kept weights) and asked for one
//! action. A bad folder is an error naming the file; nothing panics.
#![no_main]
use libfuzzer_sys::fuzz_target;
mod common;

fuzz_target!(|data: &[u8]| {
    let Some((&which, rest)) = data.split_first() else { return };
    let t = common::templates();
    let tmp = tempfile::tempdir().unwrap();
    let from = match which % 3 {
        0 => &t.ddpg,
        1 => &t.dqn,
        _ => &t.ppo,
    };
    let run = common::copy_run(from, tmp.path());
    let file = if which & 4 == 0 { "config.toml" } else { "checkpoint/model.safetensors" };
    let path = run.join(file);
    let original = std::fs::read(&path).unwrap();
    let bytes = match (which >> 3) % 3 {
        0 => rest.to_vec(),
        1 => {
            let cut = rest.iter().fold(0usize, |a, &b| a.wrapping_mul(31).wrapping_add(b as usize));
            original[..cut % (original.len() + 1)].to_vec()
        }
        _ => {
            let mut m = original.clone();
            for c in rest.chunks_exact(3) {
                let at = (c[0] as usize) << 8 | c[1] as usize;
                let n = m.len();
                m[at % n] = c[2];
            }
            m
        }
    };
    std::fs::write(&path, &bytes).unwrap();
    for best in [false, true] {
        match musclepat::agent::open_agent(&run, best) {
            Ok(agent) => {
                // A folder that opens acts (an error is fine; a panic is not).
                if let Ok(mut env) = agent.env().build() {
                    let obs = musclepat::env::Env::reset(&mut env, Some(0));
                    let _ = agent.act(&obs);
                }
            }
            Err(e) => {
                let text = format!("{e:#}");
                assert!(
                    text.contains("config.toml") || text.contains("model.safetensors") || text.contains("no best weights"),
                    "{text}"
                );
            }
        }
    }
});
