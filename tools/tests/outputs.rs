//! A failed run damages no output: every output path is checked before any work, a command's
//! outputs land together or not at all, an output may not be an input, reruns leave no stale
//! frames, killed runs' temporaries are cleaned, and special files (devices, FIFOs, symlinks,
//! file modes) are honoured.
use persona_tests::good_scene;
mod common;
use common::{dir, persona};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    persona().args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Names in `d` that look like temporaries (`.NAME.tmpPID`).
fn temporaries(d: &Path) -> Vec<String> {
    std::fs::read_dir(d).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).filter(|n| n.starts_with('.') && n.contains(".tmp")).collect()
}

fn scene(d: &Path) -> PathBuf {
    let p = d.join("scene.npz");
    good_scene().write(&p).unwrap();
    p
}

#[test]
fn splat_writes_all_of_its_outputs_or_none() {
    let d = dir("splat");
    let scene = scene(&d);
    let out = d.join("a.npz");
    std::fs::write(&out, b"earlier result").unwrap();
    // A PNG into a missing folder: refused before rendering, the earlier npz untouched.
    let o = run(&["splat", s(&scene), "--out", s(&out), "--png", s(&d.join("missing/x.png"))]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("missing") && stderr(&o).contains("does not exist"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&out).unwrap(), b"earlier result");
    // An output equal to the input scene, or two outputs on one path.
    let before = std::fs::read(&scene).unwrap();
    let o = run(&["splat", s(&scene), "--out", s(&scene)]);
    assert!(!o.status.success() && stderr(&o).contains("is also an input"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&scene).unwrap(), before);
    let o = run(&["splat", s(&scene), "--out", s(&out), "--png", s(&out)]);
    assert!(!o.status.success() && stderr(&o).contains("is also the output"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&out).unwrap(), b"earlier result");
    // The same file through another name (a symlink to the input) is the input too.
    let alias = d.join("alias.npz");
    std::os::unix::fs::symlink(&scene, &alias).unwrap();
    let o = run(&["splat", s(&scene), "--out", s(&alias)]);
    assert!(!o.status.success() && stderr(&o).contains("is also an input"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&scene).unwrap(), before);
    // A directory as the output.
    let o = run(&["splat", s(&scene), "--out", s(&d)]);
    assert!(!o.status.success() && stderr(&o).contains("is a directory"), "{}", stderr(&o));
    assert!(temporaries(&d).is_empty(), "{:?}", temporaries(&d));
}

#[test]
fn fit_checks_its_folder_before_training() {
    let d = dir("fit");
    let target = d.join("t.png");
    persona_engine::io::image::write_png(&target, 16, 12, &[0.5; 16 * 12 * 3], None).unwrap();
    // The output folder is a file: refused at once (a training run would take minutes first).
    let blocker = d.join("file");
    std::fs::write(&blocker, b"x").unwrap();
    let t0 = std::time::Instant::now();
    let o = run(&["fit", s(&target), "--out", s(&blocker), "--steps", "100000", "--gaussians", "64"]);
    assert!(!o.status.success() && stderr(&o).contains("not a folder"), "{}", stderr(&o));
    assert!(t0.elapsed().as_secs() < 60);
    // Its render may not overwrite the target image.
    let o = run(&["fit", s(&d.join("render.png")), "--out", s(&d), "--steps", "1", "--gaussians", "8"]);
    assert!(!o.status.success(), "{}", stderr(&o));
    std::fs::copy(&target, d.join("render.png")).unwrap();
    let o = run(&["fit", s(&d.join("render.png")), "--out", s(&d), "--steps", "1", "--gaussians", "8"]);
    assert!(!o.status.success() && stderr(&o).contains("is also an input"), "{}", stderr(&o));
}

#[test]
fn animate_reruns_leave_no_stale_frames_and_tiny_sizes_work() {
    let d = dir("animate");
    let frames = |d: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(d).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
        v.sort();
        v
    };
    let o = run(&["animate", "--motion", "turntable", "--frames", "3", "--width", "3", "--height", "2", "--out", s(&d)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(frames(&d), ["contact_sheet.png", "frame_0000.png", "frame_0001.png", "frame_0002.png"]);
    // A user's file in the folder stays; the earlier run's third frame goes.
    std::fs::write(d.join("notes.txt"), b"mine").unwrap();
    // A killed run's temporary (a process id that is not running) is cleaned up.
    std::fs::write(d.join(".frame_0007.png.tmp4000000"), b"half").unwrap();
    let o = run(&["animate", "--motion", "turntable", "--frames", "2", "--width", "8", "--height", "8", "--out", s(&d)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(frames(&d), ["contact_sheet.png", "frame_0000.png", "frame_0001.png", "notes.txt"]);
    // A run that fails (a bad motion) leaves the folder as it was.
    let before: Vec<(String, Vec<u8>)> = frames(&d).into_iter().map(|n| (n.clone(), std::fs::read(d.join(&n)).unwrap())).collect();
    let o = run(&["animate", "--motion", s(&d.join("missing.npz")), "--out", s(&d)]);
    assert!(!o.status.success());
    let after: Vec<(String, Vec<u8>)> = frames(&d).into_iter().map(|n| (n.clone(), std::fs::read(d.join(&n)).unwrap())).collect();
    assert_eq!(before, after);
    // A failed run into a new folder leaves no folder.
    let fresh = d.join("new/deeper");
    let o = run(&["animate", "--motion", s(&d.join("missing.npz")), "--out", s(&fresh)]);
    assert!(!o.status.success());
    assert!(!d.join("new").exists());
}

#[test]
fn special_files_are_written_through_and_modes_kept() {
    use std::os::unix::fs::PermissionsExt;
    let d = dir("special");
    let scene = scene(&d);
    // A character device stays one.
    let o = run(&["splat", s(&scene), "--out", "/dev/null"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m = std::fs::metadata("/dev/null").unwrap();
    assert!(std::os::unix::fs::FileTypeExt::is_char_device(&m.file_type()));
    // A symlink is followed: the link stays a link, its target gets the bytes.
    let (target, link) = (d.join("real.npz"), d.join("link.npz"));
    std::fs::write(&target, b"old").unwrap();
    std::os::unix::fs::symlink("real.npz", &link).unwrap();
    let o = run(&["splat", s(&scene), "--out", s(&link)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    assert!(std::fs::read(&target).unwrap().starts_with(b"PK"));
    // A replaced file keeps its mode.
    let png = d.join("out.png");
    std::fs::write(&png, b"old").unwrap();
    std::fs::set_permissions(&png, std::fs::Permissions::from_mode(0o640)).unwrap();
    let o = run(&["splat", s(&scene), "--out", s(&d.join("x.npz")), "--png", s(&png)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::metadata(&png).unwrap().permissions().mode() & 0o777, 0o640);
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    // A FIFO is written through to its reader.
    let fifo = d.join("pipe.npz");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read(fifo).unwrap())
    };
    let o = run(&["splat", s(&scene), "--out", s(&fifo)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = reader.join().unwrap();
    assert!(bytes.starts_with(b"PK") && bytes.len() > 100);
    assert!(std::os::unix::fs::FileTypeExt::is_fifo(&std::fs::symlink_metadata(&fifo).unwrap().file_type()));
    // A folder where no file can be made is named as such.
    let o = run(&["splat", s(&scene), "--out", "/proc/version"]);
    assert!(!o.status.success() && stderr(&o).contains("cannot create a file in /proc"), "{}", stderr(&o));
    assert!(temporaries(&d).is_empty(), "{:?}", temporaries(&d));
}

#[test]
fn non_finite_results_are_refused_not_written() {
    use persona_engine::io::npz::Array;
    let d = dir("nonfinite");
    let mut z = good_scene();
    // Finite cotangents whose products overflow float32 in the backward.
    let (h, w) = (24, 32);
    z.insert("g_rgb", Array::from_f32(&[h, w, 3], &vec![3e38; h * w * 3]));
    z.insert("g_alpha", Array::from_f32(&[h, w], &vec![3e38; h * w]));
    z.insert("g_depth", Array::from_f32(&[h, w], &vec![3e38; h * w]));
    let scene = d.join("huge.npz");
    z.write(&scene).unwrap();
    let out = d.join("g.npz");
    let o = run(&["splat", s(&scene), "--grad", "--out", s(&out)]);
    assert!(!o.status.success(), "exit 0 with non-finite gradients");
    assert!(stderr(&o).contains("NaN or infinite") && stderr(&o).contains("huge.npz: d_"), "{}", stderr(&o));
    assert!(!out.exists());
}

#[test]
fn huge_gaussian_counts_are_refused_before_anything_is_built() {
    let d = dir("huge");
    let target = d.join("t.png");
    persona_engine::io::image::write_png(&target, 8, 8, &[0.5; 8 * 8 * 3], None).unwrap();
    for args in [
        vec!["bench", "splat", "--gaussians", "1000000000"],
        vec!["bench", "train-step", "--gaussians", "1000000000"],
        vec!["fit", s(&target), "--out", s(&d.join("fit")), "--gaussians", "1000000000"],
    ] {
        let t0 = std::time::Instant::now();
        let o = run(&args);
        assert!(!o.status.success() && stderr(&o).contains("beyond the device's limit"), "{args:?}: {}", stderr(&o));
        assert!(t0.elapsed().as_secs() < 30, "{args:?} took {:?}", t0.elapsed());
    }
    assert!(!d.join("fit").exists(), "a refused fit leaves no folder");
}
