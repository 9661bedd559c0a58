//! Musculotendon lengths and moment arms against OpenSim 4.6's samples (embedded reference).
use musclepat::env::runner::model::{MODEL_JSON, Model};
use musclepat::env::runner::muscles::{LegFrames, path_length};

fn coord_index(name: &str) -> Option<usize> {
    let base = name.trim_end_matches("_r").trim_end_matches("_l");
    match base {
        "hip_flexion" => Some(0),
        "knee_angle" => Some(1),
        "ankle_angle" => Some(2),
        _ => None,
    }
}

#[test]
fn lengths_within_2mm_and_moment_arms_within_3mm_of_opensim() {
    let v: serde_json::Value = serde_json::from_str(MODEL_JSON).unwrap();
    let m = Model::get();
    let mut worst_l: f64 = 0.0;
    let mut worst_r: f64 = 0.0;
    let mut n = 0;
    for (mi, mus) in m.muscles.iter().enumerate() {
        let samples = &v["moment_arms"]["samples_all_coordinates"][&mus.name];
        for (coord, s) in samples.as_object().unwrap() {
            let angles = s["angles_rad"].as_array().unwrap();
            for (k, a) in angles.iter().enumerate() {
                let a = a.as_f64().unwrap();
                let r_ref = s["moment_arm_m"][k].as_f64().unwrap();
                let l_ref = s["mtu_length_m"][k].as_f64().unwrap();
                let mut q = [0.0; 3];
                let own_leg = coord.ends_with(if mus.side == 0 { "_r" } else { "_l" });
                let ci = coord_index(coord);
                if let (Some(ci), true) = (ci, own_leg) {
                    q[ci] = a;
                }
                let (l, dl) = path_length(mus, &LegFrames::new(m, q));
                // pelvis_tilt and the other leg's coordinates do not change this muscle's path.
                let r = match (ci, own_leg) {
                    (Some(ci), true) => -dl[ci],
                    _ => 0.0,
                };
                let (el, er) = ((l - l_ref).abs(), (r - r_ref).abs());
                assert!(el < 0.002, "{} {coord}={a:.3}: length {l:.5} vs OpenSim {l_ref:.5}", mus.name);
                assert!(er < 0.003, "{} {coord}={a:.3}: moment arm {r:.5} vs OpenSim {r_ref:.5}", mus.name);
                worst_l = worst_l.max(el);
                worst_r = worst_r.max(er);
                n += 1;
            }
        }
        assert_eq!(mi, m.muscles.iter().position(|x| x.name == mus.name).unwrap());
    }
    assert!(n >= 18 * 7 * 5, "checked {n} samples");
    eprintln!(
        "{n} samples: worst length error {:.3} mm, worst moment-arm error {:.3} mm",
        worst_l * 1e3,
        worst_r * 1e3
    );
}

#[test]
fn default_pose_lengths_match_the_model_file() {
    let v: serde_json::Value = serde_json::from_str(MODEL_JSON).unwrap();
    let m = Model::get();
    for (i, mus) in m.muscles.iter().enumerate() {
        let l_ref = v["muscles_in_action_order"][i]["mtu_length_at_default_pose_m"].as_f64().unwrap();
        let (l, _) = path_length(mus, &LegFrames::new(m, [0.0; 3]));
        assert!((l - l_ref).abs() < 1e-3, "{}: {l} vs {l_ref}", mus.name);
    }
}

#[test]
fn merged_mass_is_the_model_total() {
    let m = Model::get();
    let total = m.pelvis.mass + 2.0 * (m.femur.mass + m.tibia.mass + m.foot.mass);
    assert!((total - m.total_mass).abs() < 1e-9, "{total} vs {}", m.total_mass);
    assert!((m.total_mass - 79.6646).abs() < 1e-3);
}
