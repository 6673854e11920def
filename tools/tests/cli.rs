//! The `persona` command as a user runs it: splat to npz/PNG/EXR, and bad input that exits
//! non-zero, names the key and writes nothing.
use persona_engine::io::npz::{Array, Dim, Npz};
use persona_tests::{fixture, good_scene};
mod common;
use common::{dir, persona, run_ok as run};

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
    // A flag that only means something with another is refused, not ignored.
    let out = persona().args(["splat", scene.to_str().unwrap(), "--out", outs[0].to_str().unwrap(), "--deterministic"]).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--grad"));
}

#[test]
fn bench_soak_reports_flat_memory() {
    let out = persona().args(["bench", "soak", "--frames", "20", "--json"]).output().unwrap();
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}{s}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(s.trim()).unwrap();
    assert_eq!(v["flat"], true, "{s}");
    assert_eq!(v["frames"], 20);
    let samples = v["samples"].as_array().unwrap();
    assert!(samples.len() >= 10 && samples.iter().all(|x| x["rss_mb"].as_f64().unwrap() > 1.0 && x["buffers"].as_u64().unwrap() > 0), "{s}");
}

#[test]
fn bench_prints_one_json_object() {
    let out = persona().args(["bench", "splat", "--gaussians", "2000", "--width", "64", "--height", "64", "--frames", "3", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = String::from_utf8_lossy(&out.stdout);
    let s = s.trim();
    assert!(s.starts_with('{') && s.ends_with('}') && s.lines().count() == 1, "{s}");
    for key in ["\"device\"", "\"driver\": \"", "\"gaussians\": 2000", "\"width\": 64", "\"height\": 64", "\"frames\": 3", "\"stages_ms\"", "\"rasterize_fwd\"", "\"total_ms\"", "\"fps\""] {
        assert!(s.contains(key), "{key} in {s}");
    }
}

#[test]
fn splat_grad_writes_the_gradients() {
    let d = dir("grad");
    let mut z = good_scene();
    let (h, w) = (24usize, 32usize);
    z.insert("g_rgb", Array::from_f32(&[h, w, 3], &vec![0.5; h * w * 3]));
    z.insert("g_alpha", Array::from_f32(&[h, w], &vec![-0.25; h * w]));
    z.insert("g_depth", Array::from_f32(&[h, w], &vec![0.1; h * w]));
    let scene = d.join("scene.npz");
    z.write(&scene).unwrap();
    for extra in [&[][..], &["--deterministic"][..]] {
        let out = persona().args(["splat", scene.to_str().unwrap(), "--grad", "--out", d.join("o.npz").to_str().unwrap()]).args(extra).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let o = Npz::read(&d.join("o.npz")).unwrap();
        for (k, shape) in [("d_means", vec![Dim::Exactly(50), Dim::Exactly(3)]), ("d_sigmas", vec![Dim::Exactly(50)]), ("d_colors", vec![Dim::Exactly(50), Dim::Exactly(3)]), ("d_opacities", vec![Dim::Exactly(50)])] {
            let a = o.get(k, &shape).unwrap();
            assert!(a.to_f64().iter().any(|v| *v != 0.0), "{k} is all zero");
        }
    }
    // Missing cotangents: an error naming the key, nothing written.
    let plain = d.join("plain.npz");
    good_scene().write(&plain).unwrap();
    let target = d.join("none.npz");
    let out = persona().args(["splat", plain.to_str().unwrap(), "--grad", "--out", target.to_str().unwrap()]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("g_rgb"));
    assert!(!target.exists());
}

#[test]
fn fit_writes_scene_render_and_plot() {
    let d = dir("fit");
    // A 40x30 target: two colour blocks.
    let (w, h) = (40u32, 30u32);
    let rgb: Vec<f32> = (0..w * h).flat_map(|i| if i % w < 20 { [0.9f32, 0.2, 0.1] } else { [0.1, 0.3, 0.8] }).collect();
    persona_engine::io::image::write_png(&d.join("t.png"), w, h, &rgb, None).unwrap();
    let out = persona().args(["fit", d.join("t.png").to_str().unwrap(), "--gaussians", "300", "--steps", "40", "--out", d.join("out").to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("final PSNR"));
    let scene = persona_engine::io::scene::SceneFile::read(&d.join("out/scene.npz")).unwrap();
    assert_eq!(scene.gaussians.len(), 300);
    for f in ["render.png", "psnr.png"] {
        assert!(std::fs::read(d.join("out").join(f)).unwrap().starts_with(b"\x89PNG"), "{f}");
    }
}

#[test]
fn body_reproduces_the_smplx_fixture() {
    let (Some(model), Some(pose)) = (fixture("smplx/model/smplx/SMPLX_NEUTRAL.npz"), fixture("smplx/pose1.npz")) else { return };
    let d = dir("body");
    for (flag, key) in [(None, "vertices"), (Some("--no-posedirs"), "vertices_no_posedirs")] {
        let out = persona().args(["body", model.to_str().unwrap(), "--params", pose.to_str().unwrap(), "--out", d.join("o.npz").to_str().unwrap()]).args(flag).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let (got, want) = (Npz::read(&d.join("o.npz")).unwrap(), Npz::read(&pose).unwrap());
        let e = got.arrays["vertices"].to_f64().iter().zip(want.arrays[key].to_f64()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(e < 1e-5, "{key}: {e}");
    }
    let bad = d.join("bad.npz");
    let mut z = Npz::read(&pose).unwrap();
    z.insert("full_pose", Array::from_f64(&[54, 3], &vec![0.0; 162]));
    z.write(&bad).unwrap();
    let out = persona().args(["body", model.to_str().unwrap(), "--params", bad.to_str().unwrap(), "--out", d.join("x.npz").to_str().unwrap()]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("full_pose"));
    assert!(!d.join("x.npz").exists());
}

#[test]
fn demo_and_animate_write_frames_and_a_contact_sheet() {
    let d = dir("demo");
    let out = persona().args(["demo", "--frames", "3", "--width", "96", "--height", "96", "--out", d.join("demo").to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("FPS"));
    for f in ["frame_0000.png", "frame_0002.png", "contact_sheet.png"] {
        assert!(d.join("demo").join(f).exists(), "{f}");
    }
    let out = persona().args(["animate", "--motion", "kick", "--frames", "2", "--width", "64", "--height", "64", "--camera", "orbit", "--out", d.join("kick").to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(d.join("kick/frame_0001.png").exists());
    let out = persona().args(["animate", "--motion", "no-such-motion", "--out", d.join("x").to_str().unwrap()]).output().unwrap();
    assert!(!out.status.success());
    assert!(!d.join("x").exists());
    // Zero frames, or more than the limit, are refused before anything is written.
    let f = d.join("f");
    for (cmd, n) in [("animate", "0"), ("demo", "0"), ("animate", "100000000")] {
        let mut args = vec![cmd, "--frames", n, "--out", f.to_str().unwrap()];
        if cmd == "animate" {
            args.extend(["--motion", "kick"]);
        }
        let out = persona().args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && stderr.contains("--frames") && stderr.contains("100000"), "{cmd} --frames {n}: {stderr}");
        assert!(!d.join("f").exists());
    }
}

#[test]
fn body_export_writes_a_model_that_animate_reads() {
    let d = dir("export");
    let model = d.join("procedural.npz");
    let out = persona().args(["body", "export", "--out", model.to_str().unwrap(), "--height", "1.1"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let m = persona_engine::body::smplx::BodyModel::read(&model).unwrap();
    let top = m.v_template.chunks(3).map(|p| p[1]).fold(f64::MIN, f64::max);
    assert!(top > 1.8, "10% taller than 1.7 m: {top}");
    let out = persona().args(["animate", "--smplx", model.to_str().unwrap(), "--motion", "arm-raise", "--frames", "2", "--width", "48", "--height", "48", "--out", d.join("a").to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(d.join("a/contact_sheet.png").exists());
}

#[test]
fn deform_reproduces_the_mlp_fixture() {
    let Some(case) = fixture("mlp/small_n64_res8_c4.npz") else { return };
    let d = dir("deform");
    let out = persona().args(["deform", case.to_str().unwrap(), "--out", d.join("o.npz").to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (got, want) = (Npz::read(&d.join("o.npz")).unwrap(), Npz::read(&case).unwrap());
    for key in ["offset", "d_triplane", "d_W0", "d_b0", "d_W1", "d_W2", "d_gn_gamma0", "d_gn_beta1"] {
        let (a, b) = (got.arrays[key].to_f64(), want.arrays[key].to_f64());
        let num: f64 = a.iter().zip(&b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt();
        let den: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
        assert!(num <= 1e-4 * den.max(1e-12), "{key}: {:.3e}", num / den);
    }
    // Damaged cases: each a clear error naming the key, never a panic or a silent cast.
    let base = Npz::read(&case).unwrap();
    let n = base.arrays["dominant_joint"].shape[0];
    let cases: Vec<(&str, Box<dyn Fn(&mut Npz)>, &str)> = vec![
        ("dominant", Box::new(move |z: &mut Npz| z.insert("dominant_joint", Array::from_f64(&[n], &vec![0.7; n]))), "dominant_joint"),
        ("ring", Box::new(|z: &mut Npz| z.insert("ring_mask", Array::from_f64(&[22, 21], &vec![0.5; 22 * 21]))), "ring_mask"),
        ("width0", Box::new(|z: &mut Npz| {
            let fan_in = z.arrays["W0"].shape[1];
            z.insert("W0", Array::from_f64(&[0, fan_in], &[]));
        }), "width 0"),
    ];
    for (name, damage, words) in cases {
        let mut z = Npz::read(&case).unwrap();
        damage(&mut z);
        let p = d.join(format!("{name}.npz"));
        z.write(&p).unwrap();
        let out = persona().args(["deform", p.to_str().unwrap(), "--out", d.join("x.npz").to_str().unwrap()]).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && stderr.contains(words) && !stderr.contains("panicked"), "{name}: {stderr}");
        assert!(!d.join("x.npz").exists());
    }
}

#[test]
fn avatar_create_then_animate_from_the_file() {
    let d = dir("avfile");
    let f = d.join("a.safetensors");
    let out = persona().args(["avatar", "create", "--out", f.to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = persona().args(["avatar", "info", f.to_str().unwrap()]).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stdout).contains("Gaussians"));
    let out = persona().args(["animate", "--avatar", f.to_str().unwrap(), "--motion", "turntable", "--frames", "2", "--width", "48", "--height", "48", "--out", d.join("o").to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(d.join("o/frame_0001.png").exists());
}

#[test]
fn export_ply_then_splat_and_bench_the_ply() {
    let d = dir("ply");
    let ply = d.join("avatar.ply");
    run(&["export-ply", "--motion", "kick", "--frames", "8", "--frame", "3", "--out", ply.to_str().unwrap()]);
    let g = persona_engine::io::ply::read(&ply).unwrap();
    assert!(g.len() > 100_000 && g.sigmas.iter().all(|&s| s > 0.0) && g.features.iter().all(|c| (0.0..=1.0).contains(c)));
    // A camera file in PERSONA's cam_params layout, with the image size.
    let cam = d.join("cam.json");
    std::fs::write(&cam, r#"{"R": [[1, 0, 0], [0, -1, 0], [0, 0, -1]], "t": [0, 0.86, 2.3], "focal": [80, 80], "princpt": [32, 40], "width": 64, "height": 80}"#).unwrap();
    let out = d.join("out.npz");
    run(&["splat", ply.to_str().unwrap(), "--camera", cam.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let z = Npz::read(&out).unwrap();
    let alpha = z.f32s("alpha", &[Dim::Exactly(80), Dim::Exactly(64)]).unwrap();
    assert!(alpha.iter().filter(|&&a| a > 0.5).count() > 200, "the avatar shows");
    let json = run(&["bench", "splat", "--scene", ply.to_str().unwrap(), "--camera", cam.to_str().unwrap(), "--frames", "1", "--json"]);
    assert!(json.contains("\"width\": 64") && json.contains("\"submits\": 1.00"), "{json}");
    // An anisotropic PLY is refused with the reason.
    let mut bytes = std::fs::read(&ply).unwrap();
    let header = bytes.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    bytes[header + 11 * 4..header + 12 * 4].copy_from_slice(&0.5f32.to_le_bytes()); // scale_1 of vertex 0
    let bad = d.join("aniso.ply");
    std::fs::write(&bad, &bytes).unwrap();
    let e = persona().args(["splat", bad.to_str().unwrap(), "--out", d.join("x.npz").to_str().unwrap()]).output().unwrap();
    assert!(!e.status.success() && String::from_utf8_lossy(&e.stderr).contains("anisotropic"));
    assert!(!d.join("x.npz").exists());
}

/// A user's path from nothing to scores: `synth`, `train` (a few steps, contact sheet), `eval
/// --fit-poses` and `ablate` (a table of every variant); a non-empty `--out` is refused.
#[test]
fn synth_train_eval_and_ablate_a_tiny_subject() {
    let d = dir("subject");
    let s = d.join("s");
    run(&["synth", "--out", s.to_str().unwrap(), "--size", "tiny"]);
    let a = d.join("a.safetensors");
    let text = run(&["train", s.to_str().unwrap(), "--out", a.to_str().unwrap(), "--steps", "3", "--subdivisions", "0", "--no-lpips"]);
    assert!(text.contains("initial colours of") && text.contains("held-out"), "{text}");
    assert!(d.join("a.contact.png").exists() && d.join("a.curves.png").exists() && d.join("a.eval/eval.json").exists());
    let text = run(&["eval", a.to_str().unwrap(), s.join("test").to_str().unwrap(), "--out", d.join("e").to_str().unwrap(), "--fit-poses", "--fit-steps", "2"]);
    assert!(text.contains("mean"), "{text}");
    let json = std::fs::read_to_string(d.join("e/eval.json")).unwrap();
    assert!(json.contains("pose_fit_loss"), "{json}");
    run(&["ablate", s.to_str().unwrap(), "--out", d.join("abl").to_str().unwrap(), "--steps", "2"]);
    let table: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("abl/table.json")).unwrap()).unwrap();
    let names: Vec<&str> = table.as_array().unwrap().iter().map(|r| r["variant"].as_str().unwrap()).collect();
    assert_eq!(names, ["default", "no-balance", "no-geometry", "means-only"]);
    assert!(table[0]["psnr"].as_f64().unwrap() > 10.0 && table[0]["photo_psnr"].as_f64().unwrap() > 10.0);
    let out = persona().args(["ablate", s.to_str().unwrap(), "--out", d.join("abl").to_str().unwrap(), "--steps", "2"]).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("not empty"));
    let _ = std::fs::remove_dir_all(&d);
}

/// Without a usable Vulkan driver: `devices` says so and succeeds; any other command fails
/// once, naming the package that provides software Vulkan.
#[test]
fn no_vulkan_driver_is_explained() {
    let d = dir("nodriver");
    let bad = d.join("bad_icd.json");
    std::fs::write(&bad, "{\"file_format_version\": \"1.0.0\", \"ICD\": {").unwrap();
    for icd in [d.join("missing.json"), bad] {
        // Both names: a newer loader prefers VK_DRIVER_FILES (ci/mesa25.sh sets it).
        let out = persona().env("VK_ICD_FILENAMES", &icd).env("VK_DRIVER_FILES", &icd).args(["devices"]).output().unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success() && stdout.contains("no Vulkan devices") && stdout.contains("mesa-vulkan-drivers"), "{stdout}");
        let out = persona().env("VK_ICD_FILENAMES", &icd).env("VK_DRIVER_FILES", &icd).args(["demo", "--frames", "1", "--out", d.join("demo").to_str().unwrap()]).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && stderr.matches("no Vulkan driver").count() == 1 && stderr.contains("mesa-vulkan-drivers"), "{stderr}");
        assert!(!d.join("demo").exists());
    }
}

#[test]
fn a_reader_that_closes_early_ends_the_command_quietly() {
    // `persona devices | head -n 1`: the reader may be gone before the command writes. Here it
    // is gone for sure (the read end is closed before the command starts).
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = persona().arg("devices").stdout(writer).stderr(std::process::Stdio::piped()).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "status {:?}: {stderr}", out.status);
    assert!(!stderr.contains("panicked"), "{stderr}");
}
