//! The `persona` command as a user runs it: splat to npz/PNG/EXR, and bad input that exits
//! non-zero, names the key and writes nothing.
use persona_engine::io::npz::{Array, Dim, Npz};
use persona_tests::{fixture, good_scene};
use std::path::PathBuf;
use std::process::Command;

fn persona() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_persona"));
    c.env("PERSONA_VALIDATION", "1");
    c
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("persona-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn splat_writes_npz_png_and_exr() {
    let d = dir("splat");
    let scene = d.join("scene.npz");
    good_scene().write(&scene).unwrap();
    let out = persona()
        .args(["splat", scene.to_str().unwrap(), "--out", d.join("out.npz").to_str().unwrap()])
        .args(["--png", d.join("out.png").to_str().unwrap(), "--exr", d.join("out.exr").to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(!stderr.contains("validation"), "validation messages: {stderr}");
    let z = Npz::read(&d.join("out.npz")).unwrap();
    z.get("rgb", &[Dim::Exactly(24), Dim::Exactly(32), Dim::Exactly(3)]).unwrap();
    z.get("alpha", &[Dim::Exactly(24), Dim::Exactly(32)]).unwrap();
    z.get("depth", &[Dim::Exactly(24), Dim::Exactly(32)]).unwrap();
    assert!(std::fs::read(d.join("out.png")).unwrap().starts_with(b"\x89PNG"));
    assert!(std::fs::read(d.join("out.exr")).unwrap().starts_with(&[0x76, 0x2f, 0x31, 0x01]));
}

#[test]
fn splat_reproduces_a_fixture() {
    let Some(case) = fixture("splat/rotated_offcentre_120x90.npz") else { return };
    let d = dir("fixture");
    let out = persona().args(["splat", case.to_str().unwrap(), "--out", d.join("o.npz").to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (want, got) = (Npz::read(&case).unwrap(), Npz::read(&d.join("o.npz")).unwrap());
    for key in ["rgb", "alpha", "depth"] {
        let (a, b) = (want.arrays[key].to_f64(), got.arrays[key].to_f64());
        let e = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(e <= 1e-4, "{key}: {e}");
    }
}

#[test]
fn bad_input_exits_non_zero_and_writes_nothing() {
    let d = dir("bad");
    let mut z = good_scene();
    z.insert("sigmas", Array::from_f32(&[50], &[-1.0; 50]));
    let scene = d.join("bad.npz");
    z.write(&scene).unwrap();
    let outs = [d.join("o.npz"), d.join("o.png"), d.join("o.exr")];
    let out = persona()
        .args(["splat", scene.to_str().unwrap(), "--out", outs[0].to_str().unwrap()])
        .args(["--png", outs[1].to_str().unwrap(), "--exr", outs[2].to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("bad.npz") && stderr.contains("sigmas") && stderr.contains("sigma > 0"), "{stderr}");
    for o in &outs {
        assert!(!o.exists(), "{} was written", o.display());
    }
    assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1, "no temporary file is left behind");
}

#[test]
fn bench_prints_one_json_object() {
    let out = persona().args(["bench", "splat", "--gaussians", "2000", "--width", "64", "--height", "64", "--frames", "3", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = String::from_utf8_lossy(&out.stdout);
    let s = s.trim();
    assert!(s.starts_with('{') && s.ends_with('}') && s.lines().count() == 1, "{s}");
    for key in ["\"device\"", "\"gaussians\": 2000", "\"width\": 64", "\"height\": 64", "\"frames\": 3", "\"stages_ms\"", "\"rasterize_fwd\"", "\"total_ms\"", "\"fps\""] {
        assert!(s.contains(key), "{key} in {s}");
    }
}
