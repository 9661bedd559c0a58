//! Run configs: a training or DQN config file (as `--config` and a run folder's saved
//! `config.toml` read them) and `--set` overrides. Bad input is an error naming the file, or
//! for `--set` the override; nothing panics.
#![no_main]
use libfuzzer_sys::fuzz_target;
use musclepat::ddpg::TrainConfig;
use musclepat::dqn::DqnTrainConfig;

fuzz_target!(|data: &[u8]| {
    let Some((&which, rest)) = data.split_first() else { return };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fuzzed-config.toml");
    std::fs::write(&path, rest).unwrap();
    let names_file = |e: anyhow::Error| assert!(format!("{e:#}").contains("fuzzed-config.toml"), "{e:#}");
    match which % 5 {
        0 => TrainConfig::load(&path).map(|_| ()).map_err(names_file).unwrap_or(()),
        1 => TrainConfig::load_saved(&path).map(|_| ()).map_err(names_file).unwrap_or(()),
        2 => DqnTrainConfig::load(&path).map(|_| ()).map_err(names_file).unwrap_or(()),
        3 => DqnTrainConfig::load_saved(&path).map(|_| ()).map_err(names_file).unwrap_or(()),
        _ => {
            // Each line one `--set key=value`.
            let sets: Vec<String> = String::from_utf8_lossy(rest).lines().map(str::to_string).collect();
            if let Err(e) = TrainConfig::default().with_overrides(&sets) {
                let text = format!("{e:#}");
                assert!(text.contains("override"), "{text}");
            }
            if let Err(e) = DqnTrainConfig::default().with_overrides(&sets) {
                assert!(format!("{e:#}").contains("override"), "{e:#}");
            }
        }
    }
});
