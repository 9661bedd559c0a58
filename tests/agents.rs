//! The shipped agents (`agents/`) reproduce the figures agents/README.md gives.
use std::path::Path;

#[test]
fn shipped_quick_agents_run_their_distances() {
    musclepat::init_threads();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("agents");
    // Difficulty 0: one deterministic episode, so one evaluation episode is the 100-episode mean.
    for (name, metres) in [("quick-seed0", 22.33), ("quick-seed3", 18.07)] {
        let s = musclepat::ddpg::evaluate(&root.join(name), 1).unwrap();
        let d = s.mean_distance.unwrap();
        assert!((d - metres).abs() < 0.005 && s.falls == 0, "{name}: {d:.3} m, {} falls", s.falls);
    }
}
