//! A pattern library file: any bytes load as a library or fail with an error naming the file;
//! a library that loads survives stats, every view, a merge with itself and a save round trip.
#![no_main]
use libfuzzer_sys::fuzz_target;
use musclepat::harvest::{PatternLibrary, View};

fuzz_target!(|data: &[u8]| {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fuzzed-library.json");
    std::fs::write(&path, data).unwrap();
    match PatternLibrary::load(&path) {
        Err(e) => assert!(
            format!("{e:#}").contains("fuzzed-library.json"),
            "error does not name the file: {e:#}"
        ),
        Ok(lib) => {
            let _ = lib.stats();
            for view in [View::Raw, View::Folded, View::Legs] {
                let _ = lib.view_counts(view);
            }
            let _ = lib.merge(&lib);
            let again = dir.path().join("again.json");
            lib.save(&again).unwrap();
            let back = PatternLibrary::load(&again).unwrap();
            assert_eq!(back.stats().total_steps, lib.stats().total_steps);
        }
    }
});
