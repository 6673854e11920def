//! Motion inputs: built-ins, PERSONA's per-frame json folders, AMASS-style npz, and files that
//! do not parse (the error names the file, the key or frame, and what was expected).
use persona_engine::animation::builtin::{builtin, BUILTIN};
use persona_engine::animation::files::{load_motion, read_amass, read_persona_folder};
use persona_engine::io::npz::{Array, Npz};
use std::path::PathBuf;

fn dir(name: &str) -> PathBuf {
    // In Cargo's scratch folder for integration tests, emptied by the next run.
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("motion-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn frame_json(root_y: f64) -> String {
    let list = |n: usize, v: f64| format!("[{}]", vec![format!("{v}"); n].join(", "));
    let rows = |r: usize, v: f64| format!("[{}]", vec![list(3, v); r].join(", "));
    format!(
        "{{\"root_pose\": [0.0, {root_y}, 0.0], \"body_pose\": {}, \"jaw_pose\": {}, \"leye_pose\": {}, \"reye_pose\": {}, \"lhand_pose\": {}, \"rhand_pose\": {}, \"expr\": {}, \"trans\": [0.1, 0.2, 0.3]}}",
        rows(21, 0.01), list(3, 0.0), list(3, 0.0), list(3, 0.0), rows(15, 0.02), rows(15, -0.02), list(50, 0.0)
    )
}

#[test]
fn builtins_are_finite_and_move() {
    for name in BUILTIN {
        let m = builtin(name, 24).unwrap();
        assert_eq!(m.len(), 24);
        assert!(m.frames.iter().all(|f| f.full_pose.len() == 165 && f.full_pose.iter().all(|x| x.is_finite())));
        assert!(m.frames[0] != m.frames[6], "{name} moves");
    }
    assert!(builtin("moonwalk", 10).is_none());
    let e = load_motion("moonwalk", 10).unwrap_err().to_string();
    assert!(e.contains("dance") && e.contains("moonwalk"), "{e}");
}

#[test]
fn persona_json_folders_read_in_frame_order() {
    let d = dir("json");
    for (i, y) in [(10, 0.3), (2, 0.1), (5, 0.2)] {
        std::fs::write(d.join(format!("{i}.json")), frame_json(y)).unwrap();
    }
    let m = read_persona_folder(&d).unwrap();
    assert_eq!(m.len(), 3);
    assert_eq!(m.frames.iter().map(|f| f.full_pose[1]).collect::<Vec<_>>(), vec![0.1, 0.2, 0.3]);
    assert_eq!(m.frames[0].transl, [0.1, 0.2, 0.3]);
    assert_eq!(m.frames[0].full_pose[3 * 25], 0.02);
    assert_eq!(m.frames[0].full_pose[3 * 40], -0.02);
    std::fs::write(d.join("7.json"), frame_json(0.0).replace("\"trans\": [0.1, 0.2, 0.3]", "\"trans\": [0.1, 0.2]")).unwrap();
    let e = read_persona_folder(&d).unwrap_err().to_string();
    assert!(e.contains("7.json") && e.contains("trans") && e.contains("expected 3"), "{e}");
    std::fs::write(d.join("7.json"), "{ not json").unwrap();
    let e = read_persona_folder(&d).unwrap_err().to_string();
    assert!(e.contains("7.json") && e.contains("not JSON"), "{e}");
}

#[test]
fn amass_npz_smplh_and_smplx() {
    let d = dir("amass");
    for width in [156usize, 165] {
        let mut z = Npz::new("m");
        let poses: Vec<f64> = (0..4 * width).map(|i| (i % width) as f64 * 1e-3).collect();
        z.insert("poses", Array::from_f64(&[4, width], &poses));
        z.insert("trans", Array::from_f64(&[4, 3], &[0.5; 12]));
        z.insert("betas", Array::from_f64(&[16], &[0.1; 16]));
        let p = d.join(format!("m{width}.npz"));
        z.write(&p).unwrap();
        let m = read_amass(&p).unwrap();
        assert_eq!((m.len(), m.betas.len()), (4, 16));
        let f = &m.frames[1].full_pose;
        if width == 156 {
            assert_eq!(f[66..75], [0.0; 9], "no jaw or eyes in SMPL-H");
            assert_eq!(f[75], 66e-3, "hands follow the body");
        } else {
            assert_eq!(f[70], 70e-3);
        }
    }
    let mut bad = Npz::new("b");
    bad.insert("poses", Array::from_f64(&[2, 100], &[0.0; 200]));
    bad.insert("trans", Array::from_f64(&[2, 3], &[0.0; 6]));
    let p = d.join("bad.npz");
    bad.write(&p).unwrap();
    let e = read_amass(&p).unwrap_err().to_string();
    assert!(e.contains("bad.npz") && e.contains("poses") && e.contains("[T,165]"), "{e}");
}
