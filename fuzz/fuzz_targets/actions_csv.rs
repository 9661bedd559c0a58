//! Recorded excitations (`harvest --from-actions`, `env rollout --actions`): any bytes give a
//! library or an error naming the file; nothing panics.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fuzzed-actions.csv");
    std::fs::write(&path, data).unwrap();
    let names_file = |e: anyhow::Error| assert!(format!("{e:#}").contains("fuzzed-actions.csv"), "{e:#}");
    if let Err(e) = musclepat::util::read_number_rows(&path) {
        names_file(e);
    }
    if let Err(e) = musclepat::harvest::harvest_actions(&[path.clone()], 0.5) {
        names_file(e);
    }
});
