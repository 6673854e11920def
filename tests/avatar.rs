//! The procedural body, the PERSONA avatar built from it, and skinning on the GPU against its
//! CPU twin (and the twin's backward against finite differences).
use persona_engine::avatar::{ring_masks, star_pose, Avatar};
use persona_engine::body::procedural::{procedural_body, to_npz, PART_BODY};
use persona_engine::body::smplx::{BodyModel, BodyParams};
use persona_engine::body::smplx_parents;
use persona_engine::io::npz::{Dim, Npz};
use persona_engine::kernels::cpu::lbs::{lbs_bwd, lbs_fwd};
use persona_engine::passes::skin::GpuAvatar;
use persona_engine::Buffer;
use persona_tests::{assert_clean, device, fixture, layouts, rel_err_norm, Rng};

/// An empty folder `name` in Cargo's scratch folder for integration tests (inside the target
/// folder, emptied by the next run: nothing piles up in /tmp).
fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn procedural_body_is_deterministic_closed_and_exports_as_smplx() {
    let t0 = std::time::Instant::now();
    let a = procedural_body();
    println!("procedural body built in {:.3} s", t0.elapsed().as_secs_f64());
    let b = procedural_body();
    assert_eq!(a.model.v_template, b.model.v_template);
    let m = &a.model;
    let v = m.num_vertices();
    assert!((8000..12000).contains(&v), "{v} vertices");
    // Closed: every edge is shared by exactly two triangles.
    let mut edges = std::collections::HashMap::new();
    for f in m.faces.chunks(3) {
        for (x, y) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])] {
            *edges.entry((x.min(y), x.max(y))).or_insert(0) += 1;
        }
    }
    assert!(edges.values().all(|&c| c == 2), "the mesh is closed");
    for i in 0..v {
        let s: f64 = m.weights[i * 55..(i + 1) * 55].iter().sum();
        assert!((s - 1.0).abs() < 1e-9, "weights of vertex {i} sum to {s}");
    }
    // The export reads back as a model with the same forward.
    let dir = scratch("avatar");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("procedural.npz");
    to_npz(&a, "procedural.npz").write(&path).unwrap();
    let back = BodyModel::read(&path).unwrap();
    let mut pose = vec![0.0; 165];
    pose[18 * 3 + 1] = 0.8;
    let p = BodyParams { full_pose: pose, betas: vec![0.5, -1.0], expression: vec![], transl: [0.1, 0.0, 0.2] };
    let (x, y) = (m.forward(&p, true).unwrap(), back.forward(&p, true).unwrap());
    assert!(x.vertices.iter().zip(&y.vertices).all(|(a, b)| (a - b).abs() < 1e-5));
    // Height: betas[0] = 1 makes the body 10% taller.
    let tall = m.forward(&BodyParams { full_pose: vec![0.0; 165], betas: vec![1.0], ..Default::default() }, false).unwrap();
    let top = |v: &[f64]| v.chunks(3).map(|p| p[1]).fold(f64::MIN, f64::max);
    assert!((top(&tall.vertices) / top(&m.v_template) - 1.1).abs() < 1e-9);
}

#[test]
fn ring_masks_match_the_mlp_fixture() {
    let Some(p) = fixture("mlp/small_n64_res8_c4.npz") else { return };
    let z = Npz::read(&p).unwrap();
    let want = z.get("ring_mask", &[Dim::Exactly(22), Dim::Exactly(21)]).unwrap().to_f64();
    let got: Vec<f64> = ring_masks(&smplx_parents()).iter().flatten().map(|&x| x as f64).collect();
    assert_eq!(got, want);
}

#[test]
fn avatar_construction_follows_persona() {
    let body = procedural_body();
    let t0 = std::time::Instant::now();
    let a = Avatar::build(&body.model, &body.parts, &[]).unwrap();
    println!("avatar of {} Gaussians built in {:.2} s", a.n, t0.elapsed().as_secs_f64());
    assert!((140_000..170_000).contains(&a.n), "{} Gaussians", a.n);
    assert_eq!(a.faces.len() / 3, body.model.faces.len() / 3 * 16);
    for i in 0..a.n {
        let s: f32 = a.skin_weights[i * 8..(i + 1) * 8].iter().sum();
        assert!((s - 1.0).abs() < 1e-5);
        assert!(a.dominant_joint[i] <= 21);
        assert!(a.log_scales[i].is_finite() && a.log_scales[i] < -3.0, "scale {}", a.log_scales[i]);
    }
    // Star pose: the feet are further apart in canonical space than in the template.
    let spread = |v: &[f32]| {
        let feet: Vec<&[f32]> = v.chunks(3).filter(|p| p[1] < 0.1).collect();
        feet.iter().map(|p| p[0]).fold(f32::MIN, f32::max) - feet.iter().map(|p| p[0]).fold(f32::MAX, f32::min)
    };
    let (canon, templ) = (spread(&a.canonical_means), spread(&a.template_positions));
    assert!(canon > templ + 0.3, "legs apart: {canon} vs {templ}");
    // Frame transforms of the star pose itself leave canonical means in place.
    let t = a.frame_transforms(&star_pose(), [0.0; 3]);
    for r in &t {
        for i in 0..3 {
            for j in 0..3 {
                assert!((r.r.row(i)[j] - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
            assert!(r.t[i].abs() < 1e-12);
        }
    }
    assert!(a.parts.iter().filter(|&&p| p == PART_BODY).count() > a.n / 2);
}

#[test]
fn skinning_on_the_gpu_matches_its_twin() {
    for dev in layouts() {
        skinning_matches_its_twin_on(&dev);
    }
}

fn skinning_matches_its_twin_on(dev: &persona_engine::Device) {
    let dev = dev.clone();
    let body = procedural_body();
    let a = Avatar::build(&body.model, &body.parts, &[]).unwrap();
    let mut rng = Rng::new(12);
    let pose: Vec<f64> = (0..165).map(|_| rng.range(-0.4, 0.4)).collect();
    let t = a.frame_transforms(&pose, [0.2, -0.1, 0.3]);
    let ga = GpuAvatar::upload(&dev, &a).unwrap();
    let offsets: Vec<f32> = (0..3 * a.n).map(|_| rng.range(-0.01, 0.01) as f32).collect();
    ga.offsets.write(&dev, 0, persona_engine::kernels::bytemuck_cast(&offsets)).unwrap();
    ga.set_transforms(&dev, &t).unwrap();
    let v_posed: Vec<f32> = (0..3 * a.n).map(|_| rng.range(-1.0, 1.0) as f32).collect();
    let vp = Buffer::from_slice(&dev, "v_posed", &v_posed).unwrap();
    let vm = Buffer::new(&dev, "v_means", a.n as u64 * 12).unwrap();
    let vt = Buffer::new(&dev, "v_t", 55 * 12 * 4).unwrap();
    let mut rec = dev.recorder().unwrap();
    ga.record_skin(&mut rec).unwrap();
    ga.record_skin_bwd(&mut rec, &vp, &vm, &vt).unwrap();
    rec.submit().unwrap();

    let f64s = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<_>>();
    let tf: Vec<f64> = t.iter().flat_map(|r| r.to_3x4()).map(|x| x as f64).collect();
    let (m, o, w) = (f64s(&a.canonical_means), f64s(&offsets), f64s(&a.skin_weights));
    let want = lbs_fwd(&m, Some(&o), &a.skin_joints, &w, &tf);
    let got: Vec<f32> = ga.posed.means.read_vec(&dev, 3 * a.n).unwrap();
    let e = got.iter().zip(&want).map(|(x, y)| (*x as f64 - y).abs()).fold(0.0, f64::max);
    assert!(e < 1e-5, "posed means: {e:.3e}");
    let (wm, wt) = lbs_bwd(&m, Some(&o), &a.skin_joints, &w, &tf, &f64s(&v_posed));
    assert!(rel_err_norm(&f64s(&vm.read_vec::<f32>(&dev, 3 * a.n).unwrap()), &wm) < 1e-5);
    let gt = f64s(&vt.read_vec::<f32>(&dev, 660).unwrap());
    assert!(rel_err_norm(&gt, &wt) < 1e-4, "transform gradient");
    // Joint by joint too (chunk partials, then their sum): a joint with little weight is no
    // less checked than the trunk.
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let total = norm(&wt);
    for j in 0..55 {
        let (g, w) = (&gt[12 * j..12 * j + 12], &wt[12 * j..12 * j + 12]);
        let e = norm(&g.iter().zip(w).map(|(a, b)| a - b).collect::<Vec<_>>());
        assert!(e <= 1e-4 * norm(w).max(1e-4 * total), "joint {j}: error {e:.3e}, norm {:.3e}", norm(w));
    }
    assert_clean(&dev);
}

#[test]
fn lbs_twin_backward_matches_finite_differences() {
    let mut rng = Rng::new(2);
    let n = 40;
    let means: Vec<f64> = (0..3 * n).map(|_| rng.range(-1.0, 1.0)).collect();
    let joints: Vec<u32> = (0..8 * n).map(|_| rng.u32() % 5).collect();
    let weights: Vec<f64> = (0..8 * n).map(|_| rng.f64()).collect();
    let transforms: Vec<f64> = (0..60).map(|_| rng.range(-1.0, 1.0)).collect();
    let g: Vec<f64> = (0..3 * n).map(|_| rng.range(-1.0, 1.0)).collect();
    let loss = |m: &[f64], t: &[f64]| lbs_fwd(m, None, &joints, &weights, t).iter().zip(&g).map(|(a, b)| a * b).sum::<f64>();
    let (vm, vt) = lbs_bwd(&means, None, &joints, &weights, &transforms, &g);
    let eps = 1e-6;
    let fd = |v: &mut Vec<f64>, i: usize, f: &dyn Fn(&[f64]) -> f64| {
        v[i] += eps;
        let up = f(v);
        v[i] -= 2.0 * eps;
        let down = f(v);
        v[i] += eps;
        (up - down) / (2.0 * eps)
    };
    let mut m = means.clone();
    let num_m: Vec<f64> = (0..m.len()).map(|i| fd(&mut m, i, &|x| loss(x, &transforms))).collect();
    let mut t = transforms.clone();
    let num_t: Vec<f64> = (0..t.len()).map(|i| fd(&mut t, i, &|x| loss(&means, x))).collect();
    assert!(rel_err_norm(&vm, &num_m) < 1e-8);
    assert!(rel_err_norm(&vt, &num_t) < 1e-8);
}

#[test]
fn posed_normals_on_the_gpu_match_their_twin() {
    for dev in layouts() {
        posed_normals_match_their_twin_on(&dev);
    }
}

fn posed_normals_match_their_twin_on(dev: &persona_engine::Device) {
    use persona_engine::kernels::cpu::normals::{normals_bwd, normals_fwd};
    let dev = dev.clone();
    let body = procedural_body();
    let a = Avatar::build(&body.model, &body.parts, &[]).unwrap();
    let ga = GpuAvatar::upload(&dev, &a).unwrap();
    let mut rng = Rng::new(5);
    let pose: Vec<f64> = (0..165).map(|_| rng.range(-0.3, 0.3)).collect();
    ga.set_transforms(&dev, &a.frame_transforms(&pose, [0.0; 3])).unwrap();
    let v_n: Vec<f32> = (0..3 * a.n).map(|_| rng.range(-1.0, 1.0) as f32).collect();
    let vn = Buffer::from_slice(&dev, "v_normals", &v_n).unwrap();
    let vp = Buffer::from_slice(&dev, "v_posed", &vec![0.0f32; 3 * a.n]).unwrap();
    let mut rec = dev.recorder().unwrap();
    ga.record_skin(&mut rec).unwrap();
    ga.record_normals(&mut rec).unwrap();
    ga.record_normals_bwd(&mut rec, &vn, &vp).unwrap();
    rec.submit().unwrap();
    let posed: Vec<f64> = ga.posed.means.read_vec::<f32>(&dev, 3 * a.n).unwrap().iter().map(|&x| x as f64).collect();
    let (want, _) = normals_fwd(&posed, &a.faces);
    let got: Vec<f32> = ga.normals.read_vec(&dev, 3 * a.n).unwrap();
    let e = got.iter().zip(&want).map(|(x, y)| (*x as f64 - y).abs()).fold(0.0, f64::max);
    assert!(e < 1e-3, "normals: {e:.3e}");
    let wv = normals_bwd(&posed, &a.faces, &v_n.iter().map(|&x| x as f64).collect::<Vec<_>>());
    let gv: Vec<f64> = vp.read_vec::<f32>(&dev, 3 * a.n).unwrap().iter().map(|&x| x as f64).collect();
    assert!(rel_err_norm(&gv, &wv) < 1e-3, "normal backward {:.3e}", rel_err_norm(&gv, &wv));
    assert_clean(&dev);
}

#[test]
fn normals_twin_backward_matches_finite_differences() {
    use persona_engine::kernels::cpu::normals::{normals_bwd, normals_fwd};
    // An octahedron with jittered vertices.
    let mut rng = Rng::new(6);
    let mut pos = vec![1.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, -1.0];
    for p in pos.iter_mut() {
        *p += rng.range(-0.2, 0.2);
    }
    let faces = [0u32, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5];
    let g: Vec<f64> = (0..18).map(|_| rng.range(-1.0, 1.0)).collect();
    let loss = |p: &[f64]| normals_fwd(p, &faces).0.iter().zip(&g).map(|(a, b)| a * b).sum::<f64>();
    let analytic = normals_bwd(&pos, &faces, &g);
    let numeric: Vec<f64> = (0..18)
        .map(|i| {
            let (mut up, mut down) = (pos.clone(), pos.clone());
            up[i] += 1e-6;
            down[i] -= 1e-6;
            (loss(&up) - loss(&down)) / 2e-6
        })
        .collect();
    assert!(rel_err_norm(&analytic, &numeric) < 1e-7);
}

#[test]
fn avatar_files_round_trip_bitwise_and_reject_bad_files() {
    use persona_engine::avatar::file::{load, save, BodyIdentity};
    use persona_engine::avatar::network::DeformConfig;
    use persona_engine::io::safetensors::SafeTensors;
    let body = procedural_body();
    let a = Avatar::build(&body.model, &body.parts, &[]).unwrap();
    let cfg = DeformConfig { channels: 4, res: 8, hidden: 16, hidden_layers: 2 };
    let mut learn = a.initial_learnables(cfg, 3);
    learn.mean_offsets[5] = 0.125;
    let dir = scratch("avatar-file");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("a.safetensors");
    let id = BodyIdentity::Procedural { betas: vec![] };
    save(&path, &id, &learn).unwrap();
    let (b, back, id2) = load(&path, None).unwrap();
    assert_eq!(b.n, a.n);
    assert_eq!(id2, id);
    assert!(back == learn, "every tensor round-trips bitwise");
    // Bad files: a missing tensor, a wrong shape, an unknown version.
    let st = SafeTensors::read(&path).unwrap();
    let mut missing = st.clone();
    missing.tensors.remove("log_scales");
    missing.write(&dir.join("m.safetensors")).unwrap();
    let e = load(&dir.join("m.safetensors"), None).unwrap_err().to_string();
    assert!(e.contains("log_scales") && e.contains("missing"), "{e}");
    let mut shape = st.clone();
    shape.insert("W1", &[16, 15], vec![0.0; 240]);
    shape.write(&dir.join("s.safetensors")).unwrap();
    let e = load(&dir.join("s.safetensors"), None).unwrap_err().to_string();
    assert!(e.contains("W1") && e.contains("[16, 16]"), "{e}");
    let mut version = st.clone();
    version.metadata.insert("version".into(), "99".into());
    version.write(&dir.join("v.safetensors")).unwrap();
    let e = load(&dir.join("v.safetensors"), None).unwrap_err().to_string();
    assert!(e.contains("version") && e.contains("99"), "{e}");
    for (tensor, len) in [("mean_offsets", 3 * a.n), ("log_scales", a.n), ("color_logits", 3 * a.n), ("triplane", 3 * 4 * 8 * 8)] {
        let mut nan = st.clone();
        let mut v = nan.tensors[tensor].1.clone();
        v[len / 2] = if tensor == "log_scales" { f32::INFINITY } else { f32::NAN };
        let shape = nan.tensors[tensor].0.clone();
        nan.insert(tensor, &shape, v);
        nan.write(&dir.join("nan.safetensors")).unwrap();
        let e = load(&dir.join("nan.safetensors"), None).unwrap_err().to_string();
        assert!(e.contains(tensor) && e.contains("1 NaN or infinite"), "{tensor}: {e}");
    }
    std::fs::write(dir.join("junk.safetensors"), b"\xff\xff\xff\xff\xff\xff\xff\x7fjunk").unwrap();
    assert!(load(&dir.join("junk.safetensors"), None).unwrap_err().to_string().contains("junk.safetensors"));
    // Writing is atomic: no temporary file is left beside the outputs.
    let leftovers: Vec<_> = std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()).filter(|e| e.file_name().to_string_lossy().contains(".tmp")).collect();
    assert!(leftovers.is_empty());
}

/// A subject's identity (shape coefficients, template vertex offsets, rest-joint offsets)
/// shapes the avatar, is saved with it and applied again on load; coefficients beyond the
/// model's must be zero.
#[test]
fn identity_is_applied_saved_and_rebuilt() {
    use persona_engine::avatar::file::{load, save_avatar, BodyIdentity};
    use persona_engine::avatar::BodyShape;
    let body = procedural_body();
    let plain = Avatar::build_with(&body.model, &body.parts, &[], 0).unwrap();
    let v = body.model.num_vertices();
    let mut betas = vec![0.0; 100];
    betas[0] = 0.5;
    let shape = BodyShape {
        betas: betas.clone(),
        vertex_offsets: (0..3 * v).map(|i| if i % 3 == 2 { 0.01 } else { 0.0 }).collect(),
        joint_offsets: (0..55).map(|j| [0.0, if j == 15 { 0.02 } else { 0.0 }, 0.0]).collect(),
    };
    let a = Avatar::build_shaped(&body.model, &body.parts, &shape, 0).unwrap();
    assert!(a.canonical_means != plain.canonical_means);
    let no_joints = Avatar::build_shaped(&body.model, &body.parts, &BodyShape { joint_offsets: vec![], ..shape.clone() }, 0).unwrap();
    let head = a.rest_joints[15][1] - no_joints.rest_joints[15][1];
    assert!((head - 0.02).abs() < 1e-9 && a.rest_joints[12] == no_joints.rest_joints[12], "the head joint moved {head}");
    let dir = scratch("identity");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("a.safetensors");
    save_avatar(&path, &BodyIdentity::Procedural { betas: vec![] }, &a.initial_learnables(Default::default(), 1), &a).unwrap();
    let (b, _, _) = load(&path, None).unwrap();
    let worst = a.canonical_means.iter().zip(&b.canonical_means).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-6, "rebuilt canonical means differ by {worst}");
    betas[99] = 1.0;
    let e = Avatar::build_shaped(&body.model, &body.parts, &BodyShape { betas, ..Default::default() }, 0).unwrap_err().to_string();
    assert!(e.contains("coefficient 99"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn expression_moves_the_face_as_the_model_does() {
    use persona_engine::avatar::BodyShape;
    use persona_engine::animation::player::Player;
    use persona_engine::animation::MotionFrame;
    use persona_engine::kernels::cpu::lbs::expr_fwd;
    let body = procedural_body();
    let a = Avatar::build_with(&body.model, &body.parts, &[], 1).unwrap();
    let ex = &a.expression;
    assert_eq!(ex.count, 10);
    assert!(!ex.index.is_empty());
    let mut rng = Rng::new(7);
    let expr: Vec<f64> = (0..50).map(|e| if e < 10 { rng.range(-1.5, 1.5) } else { 0.0 }).collect();
    // The same face built with the expression as template offsets.
    let rest = body.model.shaped(&[], &expr[..10]).unwrap();
    let offsets: Vec<f64> = rest.iter().zip(&body.model.v_template).map(|(x, t)| x - t).collect();
    let b = Avatar::build_shaped(&body.model, &body.parts, &BodyShape { vertex_offsets: offsets, ..Default::default() }, 1).unwrap();
    let got = ex.offsets(a.n, &expr).unwrap();
    let mut worst = 0.0f64;
    let mut moved = 0.0f64;
    for &i in &ex.index {
        let i = i as usize;
        if a.parts[i] == PART_BODY {
            continue; // body Gaussians' weights come from neighbours that the offsets move
        }
        for k in 0..3 {
            let want = (b.canonical_means[3 * i + k] - a.canonical_means[3 * i + k]) as f64;
            worst = worst.max((got[3 * i + k] - want).abs());
            moved = moved.max(want.abs());
        }
    }
    assert!(moved > 0.005, "the expression moves the face by {moved}");
    assert!(worst < 2e-6, "expression offsets differ from the model's by {worst:.3e}");
    // Coefficients the model lacks are ignored (and reported), a non-finite one is an error.
    let mut extra = expr.clone();
    extra[12] = 0.5;
    assert!(ex.ignores(&extra) && !ex.ignores(&expr));
    assert_eq!(ex.offsets(a.n, &extra).unwrap(), got);
    let mut bad = expr.clone();
    bad[3] = f64::NAN;
    assert!(ex.offsets(a.n, &bad).unwrap_err().to_string().contains("NaN"));

    // On the GPU (`expr_fwd` against its twin) through a player's frame: offsets added on zero.
    let dev = device();
    let mut p = Player::new(&dev, a.clone(), [1.0; 3]).unwrap();
    let mut frame = MotionFrame::rest();
    frame.expression = expr.clone();
    let cam = persona_engine::scene::Camera::orbit(64, 64, 0.0);
    p.render(&frame, &cam, false).unwrap();
    let gpu: Vec<f32> = p.gpu.offsets.read_vec(&dev, 3 * a.n).unwrap();
    let dirs: Vec<f64> = ex.dirs.iter().map(|&d| d as f64).collect();
    let mut want = vec![0.0; 3 * a.n];
    expr_fwd(&expr[..10], &ex.index, &dirs, &mut want);
    let e = gpu.iter().zip(&want).map(|(x, y)| (*x as f64 - y).abs()).fold(0.0, f64::max);
    assert!(e < 1e-6, "expr_fwd: {e:.3e}");
    // Twice: the offsets do not accumulate over frames.
    p.render(&frame, &cam, false).unwrap();
    let again: Vec<f32> = p.gpu.offsets.read_vec(&dev, 3 * a.n).unwrap();
    assert_eq!(gpu, again);
    frame.expression = bad;
    assert!(p.render(&frame, &cam, false).is_err());
    assert_clean(&dev);
}

/// `expr_bwd` against its twin on a random offsets' gradient, and the twin against finite
/// differences of `expr_fwd` (linear, so exact up to rounding); more expressive Gaussians than
/// one chunk.
#[test]
fn expression_backward_matches_its_twin() {
    use persona_engine::kernels::cpu::lbs::{expr_bwd, expr_fwd};
    let body = procedural_body();
    let a = Avatar::build_with(&body.model, &body.parts, &[], 1).unwrap();
    let ex = &a.expression;
    assert!(ex.index.len() > 256, "{} expressive Gaussians", ex.index.len());
    let mut rng = Rng::new(3);
    let v: Vec<f64> = (0..3 * a.n).map(|_| rng.range(-1.0, 1.0)).collect();
    let dirs: Vec<f64> = ex.dirs.iter().map(|&d| d as f64).collect();
    let want = expr_bwd(ex.count, &ex.index, &dirs, &v);
    let x: Vec<f64> = (0..ex.count).map(|_| rng.range(-1.0, 1.0)).collect();
    for c in 0..ex.count {
        let (mut hi, mut lo) = (x.clone(), x.clone());
        hi[c] += 0.5;
        lo[c] -= 0.5;
        let f = |e: &[f64]| {
            let mut o = vec![0.0; 3 * a.n];
            expr_fwd(e, &ex.index, &dirs, &mut o);
            o.iter().zip(&v).map(|(a, b)| a * b).sum::<f64>()
        };
        assert!((f(&hi) - f(&lo) - want[c]).abs() < 1e-9 * want[c].abs().max(1.0), "coefficient {c}");
    }
    let dev = device();
    let gpu = GpuAvatar::upload(&dev, &a).unwrap();
    assert_eq!(gpu.expression_count(), ex.count);
    let vb = Buffer::from_slice(&dev, "v_offsets", &v.iter().map(|&x| x as f32).collect::<Vec<f32>>()).unwrap();
    let gb = Buffer::new(&dev, "v_expr", ex.count as u64 * 4).unwrap();
    let mut rec = dev.recorder().unwrap();
    gpu.record_expression_bwd(&mut rec, &vb, &gb).unwrap();
    rec.submit().unwrap();
    let got: Vec<f64> = gb.read_vec::<f32>(&dev, ex.count).unwrap().iter().map(|&x| x as f64).collect();
    assert!(rel_err_norm(&got, &want) < 1e-5, "expr_bwd {:.3e}", rel_err_norm(&got, &want));
    assert_clean(&dev);
}

#[test]
fn pose_backward_matches_finite_differences() {
    use persona_engine::animation::MotionFrame;
    use persona_engine::body::pose::{PoseParams, POSE_VALUES};
    let body = procedural_body();
    let a = Avatar::build_with(&body.model, &body.parts, &[], 0).unwrap();
    let mut rng = Rng::new(31);
    let frame = MotionFrame { full_pose: (0..165).map(|_| rng.range(-0.5, 0.5)).collect(), transl: [0.1, -0.2, 2.0], expression: vec![] };
    let mut p = PoseParams::from_frame(&frame);
    // Off the rotation manifold: 6D rows of any length and angle.
    for v in &mut p.values[..330] {
        *v += rng.range(-0.2, 0.2);
    }
    let g: Vec<f64> = (0..660).map(|_| rng.range(-1.0, 1.0)).collect();
    let loss = |p: &PoseParams| p.transforms(&a).iter().flat_map(|r| r.to_3x4_f64()).zip(&g).map(|(x, y)| x * y).sum::<f64>();
    let got = p.backward(&a, &g);
    assert_eq!(got.len(), POSE_VALUES);
    let h = 1e-6;
    let mut worst = 0.0f64;
    for i in 0..POSE_VALUES {
        let (mut up, mut dn) = (p.clone(), p.clone());
        up.values[i] += h;
        dn.values[i] -= h;
        let fd = (loss(&up) - loss(&dn)) / (2.0 * h);
        worst = worst.max((fd - got[i]).abs() / (1.0 + fd.abs()));
    }
    assert!(worst < 1e-6, "pose gradient vs central differences: {worst:.3e}");
    // The round trip through axis-angles keeps the pose.
    let back = PoseParams::from_frame(&PoseParams::from_frame(&frame).to_frame(&frame));
    let e = back.values.iter().zip(&PoseParams::from_frame(&frame).values).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(e < 1e-9, "{e}");
}

/// Skinning weights follow the means (`Avatar::reskin`, the paper's rule): zero offsets keep
/// the built weights bit for bit; a thigh Gaussian moved onto the chest takes the chest's
/// weights (its 16 nearest template vertices are the chest's) while the others keep theirs;
/// hands and face never change.
#[test]
fn skinning_weights_follow_the_means() {
    use persona_engine::avatar::INFLUENCES;
    let b = procedural_body();
    let built = Avatar::build_with(&b.model, &b.parts, &[], 1).unwrap();
    let mut a = built.clone();
    assert_eq!(a.reskin(&vec![0.0; 3 * a.n]), 0);
    assert_eq!((&a.skin_joints, &a.skin_weights, &a.dominant_joint), (&built.skin_joints, &built.skin_weights, &built.dominant_joint));
    // A body Gaussian whose strongest joint is a knee, and one whose strongest is spine3.
    let strongest = |a: &Avatar, i: usize| a.skin_joints[i * INFLUENCES];
    let body: Vec<usize> = (0..a.n).filter(|&i| a.parts[i] == PART_BODY).collect();
    let thigh = *body.iter().find(|&&i| strongest(&a, i) == 4).expect("a left-knee Gaussian");
    // The spine3 Gaussian with the largest weight on it: well inside the chest's region.
    let chest = *body.iter().filter(|&&i| strongest(&a, i) == 9).max_by(|&&x, &&y| a.skin_weights[x * INFLUENCES].total_cmp(&a.skin_weights[y * INFLUENCES])).expect("a spine3 Gaussian");
    let mut offsets = vec![0.0f32; 3 * a.n];
    for k in 0..3 {
        offsets[3 * thigh + k] = a.canonical_means[3 * chest + k] - a.canonical_means[3 * thigh + k];
    }
    let t0 = std::time::Instant::now();
    assert_eq!(a.reskin(&offsets), 1, "only the moved Gaussian's weights change");
    eprintln!("reskin of {} Gaussians: {:.3} s", a.n, t0.elapsed().as_secs_f64());
    assert_eq!(strongest(&a, thigh), 9, "the moved Gaussian hangs from the chest now");
    assert_eq!(a.dominant_joint[thigh], built.dominant_joint[chest]);
    // The whole avatar (twice subdivided): timed, and the face and hands untouched.
    let full = Avatar::build(&b.model, &b.parts, &[]).unwrap();
    let mut f = full.clone();
    let mut rng = Rng::new(3);
    let offsets: Vec<f32> = (0..3 * f.n).map(|_| rng.range(-0.01, 0.01) as f32).collect();
    let t0 = std::time::Instant::now();
    let changed = f.reskin(&offsets);
    eprintln!("reskin of {} Gaussians moved up to 1 cm: {changed} changed, {:.3} s", f.n, t0.elapsed().as_secs_f64());
    assert!(changed > 0);
    for i in (0..f.n).filter(|&i| f.parts[i] != PART_BODY) {
        assert_eq!(f.skin_weights[i * INFLUENCES..(i + 1) * INFLUENCES], full.skin_weights[i * INFLUENCES..(i + 1) * INFLUENCES], "Gaussian {i} (not body) changed");
    }
}
