//! Safetensors checkpoints: a run's weights (`eval`, `harvest`, `--init-from` load them) and
//! its replay (`--resume`), as raw bytes or as well-formed files whose tensors have arbitrary
//! names, dtypes and shapes. A bad one is an error naming the file; nothing panics.
#![no_main]
use libfuzzer_sys::fuzz_target;
use safetensors::{Dtype, tensor::TensorView};
mod common;

const NAMES: [&str; 8] = ["actor.l0.w", "actor.l0.b", "critic.l0.w", "updates", "obs", "act", "meta", "done"];
const DTYPES: [Dtype; 6] = [Dtype::F32, Dtype::F64, Dtype::F16, Dtype::U8, Dtype::I64, Dtype::BOOL];

/// A well-formed safetensors file built from the fuzz bytes: up to 4 tensors of up to 64 elements.
fn structured(data: &[u8]) -> Vec<u8> {
    let mut tensors = Vec::new();
    let mut it = data.chunks(4);
    let mut buffers = Vec::new();
    while let (Some(h), true) = (it.next(), buffers.len() < 4) {
        let h = [
            h.first().copied().unwrap_or(0),
            h.get(1).copied().unwrap_or(1),
            h.get(2).copied().unwrap_or(1),
            h.get(3).copied().unwrap_or(0),
        ];
        let dtype = DTYPES[h[0] as usize % DTYPES.len()];
        let shape = vec![(h[1] % 8) as usize, (h[2] % 8) as usize];
        let n = shape.iter().product::<usize>() * dtype.bitsize() / 8;
        buffers.push((NAMES[h[3] as usize % NAMES.len()].to_string(), dtype, shape, vec![h[3]; n]));
    }
    // Names unique: safetensors' own writer cannot hold a name twice (a file can: raw mode).
    buffers.sort_by(|a, b| a.0.cmp(&b.0));
    buffers.dedup_by(|a, b| a.0 == b.0);
    for (name, dtype, shape, bytes) in &buffers {
        tensors.push((name.clone(), TensorView::new(*dtype, shape.clone(), bytes).unwrap()));
    }
    safetensors::serialize(tensors, None).unwrap_or_default()
}

fuzz_target!(|data: &[u8]| {
    let Some((&which, rest)) = data.split_first() else { return };
    let t = common::templates();
    let tmp = tempfile::tempdir().unwrap();
    let run = common::copy_run(&t.ddpg, tmp.path());
    let bytes = if which & 1 == 0 { rest.to_vec() } else { structured(rest) };
    let file = if which & 2 == 0 {
        "model.safetensors"
    } else {
        "replay.safetensors"
    };
    let path = run.join("checkpoint").join(file);
    std::fs::write(&path, &bytes).unwrap();
    let result = if file == "model.safetensors" {
        musclepat::ddpg::train::load_agent(&run).map(|_| ())
    } else {
        musclepat::run::ReplayBuffer::load(&path, 3, 1).map(|_| ())
    };
    if let Err(e) = result {
        assert!(format!("{e:#}").contains(file), "{e:#}");
    }
});
