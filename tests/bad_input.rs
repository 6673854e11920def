//! Bad scene files give a clear error naming the file and the key, and what was expected.
use persona_engine::io::npz::{Array, Dtype, Npz};
use persona_engine::io::scene::SceneFile;
use persona_engine::{Error, GpuGaussians, Renderer};
use persona_tests::{assert_clean, device, good_scene};
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    // In Cargo's scratch folder for integration tests (the files are rewritten each run).
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("bad-input");
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn expect_error(z: &Npz, name: &str, key: &str, words: &str) {
    let p = tmp(name);
    z.write(&p).unwrap();
    let e = SceneFile::read(&p).expect_err(name).to_string();
    assert!(e.contains(&p.display().to_string()), "{name}: the error names the file: {e}");
    assert!(e.contains(key), "{name}: the error names {key}: {e}");
    assert!(e.contains(words), "{name}: the error says {words:?}: {e}");
}

#[test]
fn the_good_scene_reads_and_renders() {
    let p = tmp("good.npz");
    good_scene().write(&p).unwrap();
    let s = SceneFile::read(&p).unwrap();
    let dev = device();
    let g = GpuGaussians::upload(&dev, &s.gaussians).unwrap();
    Renderer::new(&dev).unwrap().render(&g, &s.camera, &s.settings, false).unwrap();
    assert_clean(&dev);
}

#[test]
fn bad_scenes_name_the_key() {
    let base = good_scene();
    let with = |key: &str, a: Array| {
        let mut z = base.clone();
        z.insert(key, a);
        z
    };
    let n = 50;
    expect_error(&with("means", Array::from_f32(&[n, 2], &vec![0.0; n * 2])), "shape.npz", "means", "expected shape [50,3]");
    expect_error(&with("means", Array::from_i64(&[n, 3], &vec![0; n * 3])), "dtype.npz", "means", "expected float32 or float64");
    let mut nan = vec![0.5f32; n * 3];
    nan[7] = f32::NAN;
    nan[9] = f32::INFINITY;
    expect_error(&with("means", Array::from_f32(&[n, 3], &nan)), "nan.npz", "means", "2 NaN or infinite");
    let mut sig = vec![0.01f32; n];
    sig[3] = 0.0;
    expect_error(&with("sigmas", Array::from_f32(&[n], &sig)), "sigma.npz", "sigmas", "sigma > 0");
    sig[3] = 1e9;
    expect_error(&with("sigmas", Array::from_f32(&[n], &sig)), "sigma_huge.npz", "sigmas", "sigma <= 1e6");
    expect_error(&with("opacities", Array::from_f32(&[n], &vec![1.5; n])), "opacity.npz", "opacities", "in [0, 1]");
    expect_error(&with("R", Array::from_f64(&[3, 3], &[1.0, 0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])), "rot.npz", "R", "orthonormal");
    expect_error(&with("R", Array::from_f64(&[3, 3], &[-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])), "mirror.npz", "R", "determinant 1");
    expect_error(&with("width", Array::from_i64(&[], &[0])), "w0.npz", "width", "expected 1..=16384");
    expect_error(&with("height", Array::from_i64(&[], &[100_000])), "hbig.npz", "height", "expected 1..=16384");
    expect_error(&with("fx", Array::from_f64(&[], &[-3.0])), "fx.npz", "fx", "focal length > 0");
    expect_error(&with("compensation", Array::from_i64(&[], &[2])), "comp.npz", "compensation", "0 or 1");
    expect_error(&with("background", Array::from_f32(&[4], &[0.0; 4])), "bg.npz", "background", "expected shape [3]");
    expect_error(&with("colors", Array::from_f32(&[n, 17], &vec![0.0; n * 17])), "c17.npz", "colors", "1..=16 channels");
    let mut missing = base.clone();
    missing.arrays.remove("opacities");
    expect_error(&missing, "missing.npz", "opacities", "missing");
    let raw = Array { dtype: Dtype::U8, shape: vec![n], data: vec![1; n] };
    expect_error(&with("sigmas", raw), "u8.npz", "sigmas", "expected float32 or float64");
}

#[test]
fn a_file_that_is_not_npz_is_an_error() {
    let p = tmp("junk.npz");
    std::fs::write(&p, b"not a zip").unwrap();
    let e = SceneFile::read(&p).unwrap_err();
    assert!(matches!(e, Error::File { .. }), "{e}");
    assert!(e.to_string().contains("junk.npz"));
    let e = SceneFile::read(Path::new("/nonexistent/scene.npz")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/scene.npz"));
}

#[test]
fn an_image_beyond_the_device_is_an_error_not_a_crash() {
    let dev = device();
    let p = tmp("big.npz");
    let mut z = good_scene();
    z.insert("width", Array::from_i64(&[], &[16384]));
    z.insert("height", Array::from_i64(&[], &[16384]));
    z.insert("colors", Array::from_f32(&[50, 16], &vec![0.5; 50 * 16]));
    z.insert("background", Array::from_f32(&[16], &[0.0; 16]));
    z.write(&p).unwrap();
    let s = SceneFile::read(&p).unwrap();
    let g = GpuGaussians::upload(&dev, &s.gaussians).unwrap();
    // 16384^2 pixels x 16 channels x 4 bytes = 16 GiB: beyond one allocation.
    let e = Renderer::new(&dev).unwrap().render(&g, &s.camera, &s.settings, false).unwrap_err();
    assert!(matches!(e, Error::Limit { .. }), "{e}");
    assert_clean(&dev);
}

/// `path` with raw `.npy` entries appended (as other tools write them).
fn with_entries(path: &Path, entries: &[(&str, Vec<u8>)]) {
    let f = std::fs::OpenOptions::new().read(true).write(true).open(path).unwrap();
    let mut z = zip::ZipWriter::new_append(f).unwrap();
    for (name, bytes) in entries {
        z.start_file(*name, zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated)).unwrap();
        std::io::Write::write_all(&mut z, bytes).unwrap();
    }
    z.finish().unwrap();
}

fn npy(descr: &str, shape: &str, data: &[u8]) -> Vec<u8> {
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    out.extend(data);
    out
}

#[test]
fn real_files_with_strings_and_pickles_are_read_and_bombs_refused() {
    // AMASS files carry `gender` (a string array); the official SMPL-X npz holds pickled
    // objects (`joint2num`). Unused, they are skipped (never unpickled); asked for, they are a
    // clear error.
    let p = tmp("extra.npz");
    good_scene().write(&p).unwrap();
    let pickle = b"\x80\x02}q\x00X\x06\x00\x00\x00pelvisq\x01K\x00s.".to_vec();
    with_entries(&p, &[("gender.npy", npy("<U6", "()", &[b'f', 0, 0, 0, b'e', 0, 0, 0, b'm', 0, 0, 0, b'a', 0, 0, 0, b'l', 0, 0, 0, b'e', 0, 0, 0])), ("joint2num.npy", npy("|O", "()", &pickle))]);
    let scene = SceneFile::read(&p).unwrap();
    let e = scene.npz.get("gender", &[]).unwrap_err().to_string();
    assert!(e.contains("gender") && e.contains("string"), "{e}");
    let e = scene.npz.get("joint2num", &[]).unwrap_err().to_string();
    assert!(e.contains("joint2num") && e.contains("never unpickled"), "{e}");

    // A tiny entry that declares a huge array is refused before anything is allocated.
    for (shape, words) in [("(100000000000,)", "PERSONA_MAX_ARRAY_BYTES"), ("(300000000,)", "truncated"), ("(4611686018427387904, 4)", "overflows")] {
        let p = tmp("bomb.npz");
        good_scene().write(&p).unwrap();
        with_entries(&p, &[("unused.npy", npy("<f4", shape, &[0u8; 16]))]);
        let e = SceneFile::read(&p).unwrap_err().to_string();
        assert!(e.contains("unused") && e.contains(words), "{shape}: {e}");
    }
}

/// A body model without vertices or triangles, and an avatar file whose version is a number,
/// are errors that say what the file holds.
#[test]
fn empty_bodies_and_numeric_versions_are_named() {
    use persona_engine::body::procedural::{procedural_body, to_npz};
    use persona_engine::body::smplx::BodyModel;
    let body = procedural_body();
    let mut z = to_npz(&body, "empty.npz");
    z.insert("v_template", Array::from_f64(&[0, 3], &[]));
    let e = BodyModel::from_npz(&z).unwrap_err().to_string();
    assert!(e.contains("v_template") && e.contains("at least one vertex"), "{e}");
    let mut z = to_npz(&body, "nofaces.npz");
    z.insert("f", Array::from_i64(&[0, 3], &[]));
    let e = BodyModel::from_npz(&z).unwrap_err().to_string();
    assert!(e.contains("\"f\"") || e.contains("f:") || e.contains("triangle"), "{e}");

    use persona_engine::avatar::file::{load, save_with, BodyIdentity};
    let a = persona_engine::avatar::Avatar::build_with(&body.model, &body.parts, &[], 0).unwrap();
    let p = tmp("numeric-version.safetensors");
    save_with(&p, &BodyIdentity::Procedural { betas: vec![] }, &a.initial_learnables(Default::default(), 1), 0).unwrap();
    // Rewrite the header's version as a JSON number.
    let bytes = std::fs::read(&p).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header = String::from_utf8(bytes[8..8 + n].to_vec()).unwrap();
    let v: serde_json::Value = serde_json::from_str(&header).unwrap();
    let version = v["__metadata__"]["version"].as_str().unwrap().to_string();
    let edited = header.replace(&format!("\"version\":\"{version}\""), "\"version\":2");
    assert_ne!(edited, header, "the header holds the version as a string");
    let padded = format!("{edited:<n$}");
    let mut out = bytes[..8].to_vec();
    out[..8].copy_from_slice(&(padded.len() as u64).to_le_bytes());
    out.extend(padded.as_bytes());
    out.extend(&bytes[8 + n..]);
    std::fs::write(&p, out).unwrap();
    let e = load(&p, None).map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("version") && e.contains("2"), "{e}");
}

/// `persona train --config`: a TOML file (by its name) or a JSON one sets the same settings;
/// a bad file, an unknown key or a value of the wrong type is an error naming the file and the
/// key (and what was expected).
#[test]
fn a_training_config_in_toml_or_json_sets_settings_and_bad_ones_are_named() {
    use persona_engine::training::avatar::TrainConfig;
    let write = |name: &str, text: &str| {
        let p = tmp(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let toml = write("train.toml", "# the paper's 1/0.01 ablation\nrefined_image_weight = 0.01\nsteps = 40\nbalance = false\nlap_mean_weight = 1e5\nlr_pose = 2\n");
    let json = write("train.json", r#"{"refined_image_weight": 0.01, "steps": 40, "balance": false, "lap_mean_weight": 1e5, "lr_pose": 2}"#);
    for p in [&toml, &json] {
        let mut c = TrainConfig::default();
        c.apply_file(p).unwrap();
        assert_eq!((c.refined_image_weight, c.steps, c.balance, c.lap_mean_weight, c.lr_pose), (0.01, Some(40), false, 1e5, 2.0), "{}", p.display());
        assert_eq!(c.epochs, TrainConfig::default().epochs, "settings the file leaves out keep their defaults");
    }
    let cases = [
        ("bad.toml", "steps = \n", "", "not TOML"),
        ("bad.json", "steps = 4\n", "", "not JSON"),
        ("unknown.toml", "stepz = 4\n", "stepz", "unknown setting"),
        ("negative.toml", "steps = -4\n", "steps", "non-negative integer"),
        ("string.toml", "balance = \"yes\"\n", "balance", "true or false"),
        ("date.toml", "seed = 1979-05-27\n", "seed", "non-negative integer"),
        ("table.toml", "[deform]\nsteps = 4\n", "deform", "true or false"),
        ("nan.toml", "lr_pose = nan\n", "lr_pose", "finite number"),
        ("grid.toml", "skin_field_res = 1\n", "skin_field_res", "2 to 256"),
    ];
    for (name, text, key, words) in cases {
        let p = write(name, text);
        let e = TrainConfig::default().apply_file(&p).expect_err(name).to_string();
        assert!(e.contains(&p.display().to_string()), "{name}: the error names the file: {e}");
        assert!(e.contains(key), "{name}: the error names {key}: {e}");
        assert!(e.contains(words), "{name}: the error says {words:?}: {e}");
    }
}
