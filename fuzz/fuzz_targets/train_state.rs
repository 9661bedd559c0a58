//! A checkpoint's `state.json`, as `train --resume` and `dqn --resume` read it: a corrupted
//! state is refused with an error naming the file, or the run resumes and finishes; nothing
//! panics.
#![no_main]
use libfuzzer_sys::fuzz_target;
mod common;

fuzz_target!(|data: &[u8]| {
    let Some((&which, state)) = data.split_first() else { return };
    let t = common::templates();
    let tmp = tempfile::tempdir().unwrap();
    let result = if which % 2 == 0 {
        let run = common::copy_run(&t.ddpg, tmp.path());
        std::fs::write(run.join("checkpoint/state.json"), state).unwrap();
        musclepat::ddpg::train(&t.ddpg_cfg, &run, true, false).map(|_| ())
    } else {
        let run = common::copy_run(&t.dqn, tmp.path());
        std::fs::write(run.join("checkpoint/state.json"), state).unwrap();
        musclepat::dqn::train(&t.dqn_cfg, &run, true, false, musclepat::agent::DOOR).map(|_| ())
    };
    if let Err(e) = result {
        assert!(format!("{e:#}").contains("state.json"), "{e:#}");
    }
});
