//! Avatar training on a `tiny` synthetic subject: held-out PSNR rises by at least 5 dB over
//! the untrained avatar (a quality threshold, not a time), a step is one fence, and
//! deterministic mode repeats bit for bit.
use persona_engine::avatar::network::DeformConfig;
use persona_engine::avatar::Avatar;
use persona_engine::body::procedural::procedural_body;
use persona_engine::data::eval::evaluate;
use persona_engine::data::subject::Subject;
use persona_engine::data::synth::{write_subject, SynthSize};
use persona_engine::training::avatar::{schedule, AvatarTrainer, TrainConfig};
use persona_engine::Device;
use persona_tests::{assert_clean, device};
use std::path::PathBuf;

fn tiny_subject_at(dev: &Device, name: &str, seed: u64) -> Subject {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    write_subject(dev, &dir, SynthSize::Tiny, seed, &mut |_, _, _| {}).unwrap();
    Subject::open(&dir).unwrap()
}

fn tiny_subject(dev: &Device) -> Subject {
    tiny_subject_at(dev, "train-subject", 5)
}

fn avatar() -> Avatar {
    let b = procedural_body();
    Avatar::build_with(&b.model, &b.parts, &[], 0).unwrap()
}

/// A deformation network small enough for its plain backward to run a few steps in CI.
fn small_net() -> DeformConfig {
    DeformConfig { channels: 4, res: 16, hidden: 16, hidden_layers: 1 }
}

/// Trains `cfg`'s steps (from `from` on: a resumed run), stopping after `until` steps.
fn train_part(dev: &Device, s: &Subject, cfg: &TrainConfig, resume: Option<&std::path::Path>, until: usize) -> AvatarTrainer {
    let a = avatar();
    let learn = a.initial_learnables(if cfg.deform { small_net() } else { Default::default() }, 1);
    let order = schedule(s, cfg);
    let mut t = AvatarTrainer::new(dev, a, learn, cfg, order.len() as u32, None).unwrap();
    let from = resume.map_or(0, |p| t.resume(p, order.len() as u32).unwrap() as usize);
    let mut frames = std::collections::HashMap::new();
    for &(si, fi) in &order[from..until] {
        let split = &s.splits[si];
        let d = frames.entry((si, fi)).or_insert_with(|| split.load(fi).unwrap());
        let before = dev.counts().submits;
        let (r, _) = t.step(&split.name, &split.frames[fi], d, false).unwrap();
        // The loss by kind (the progress line's): what the settings turn on, and only that.
        let p = r.parts;
        assert!(p.image > 0.0 && p.mask > 0.0 && p.regularizers >= 0.0 && p.lpips == 0.0, "{p:?}");
        assert_eq!(p.refined > 0.0, cfg.deform, "{p:?}");
        assert!(cfg.geometry || (p.geometry == 0.0 && p.seams == 0.0), "{p:?}");
        assert!(!split.name.starts_with("generated") || p.seams == 0.0, "{}: {p:?}", split.name);
        // One recording and one fence per step (a second only if the intersections overflowed,
        // which the first steps of a new renderer may do).
        assert!(dev.counts().submits - before <= 2);
    }
    t
}

fn train(dev: &Device, s: &Subject, cfg: &TrainConfig) -> AvatarTrainer {
    train_part(dev, s, cfg, None, schedule(s, cfg).len())
}

#[test]
fn tiny_subject_trains_and_held_out_psnr_rises() {
    let dev = device();
    let s = tiny_subject(&dev);
    // The base render only: the network's backward (one atomic per parameter and Gaussian)
    // is far too slow on lavapipe for 120 steps; `refined_render_trains_the_network` covers it.
    let cfg = TrainConfig { steps: Some(150), deform: false, ..Default::default() };
    let a = avatar();
    let before = evaluate(&dev, a.clone(), &a.initial_learnables(Default::default(), 1), s.split("test"), None, None, None).unwrap().mean();
    let t = train(&dev, &s, &cfg);
    let after = evaluate(&dev, a, &t.learnables().unwrap(), s.split("test"), None, None, None).unwrap().mean();
    assert!(after.psnr >= before.psnr + 5.0, "held-out PSNR {:.2} -> {:.2} dB", before.psnr, after.psnr);
    assert!(after.iou > before.iou, "mask IoU {:.4} -> {:.4}", before.iou, after.iou);
    // The geometry losses (on by default) shape the surface: the normals' error falls.
    let (nb, na) = (before.normal_deg.unwrap(), after.normal_deg.unwrap());
    eprintln!("held-out PSNR {:.2} -> {:.2} dB, normal error {nb:.2} -> {na:.2} degrees", before.psnr, after.psnr);
    assert!(na < nb, "normal angle error {nb:.2} -> {na:.2} degrees");

    // Deterministic mode: two runs of the same steps give the same bits (the skinning weights
    // recomputed every second step, so the resumed run below must restore them).
    let cfg = TrainConfig { steps: Some(6), deterministic: true, deform: false, reskin_every: 2, ..Default::default() };
    let (tx, ty) = (train(&dev, &s, &cfg), train(&dev, &s, &cfg));
    let (x, y) = (tx.learnables().unwrap(), ty.learnables().unwrap());
    assert!(x.mean_offsets.iter().zip(&y.mean_offsets).all(|(a, b)| a.to_bits() == b.to_bits()));
    assert!(x.color_logits.iter().zip(&y.color_logits).all(|(a, b)| a.to_bits() == b.to_bits()));
    assert!(x.log_scales.iter().zip(&y.log_scales).all(|(a, b)| a.to_bits() == b.to_bits()));

    // Resume: three steps, a checkpoint, three more from it equal six in one go.
    let state = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("train-state.safetensors");
    train_part(&dev, &s, &cfg, None, 3).save_state(&state, 6).unwrap();
    let z = train_part(&dev, &s, &cfg, Some(&state), 6).learnables().unwrap();
    assert!(x.mean_offsets.iter().zip(&z.mean_offsets).all(|(a, b)| a.to_bits() == b.to_bits()), "resumed mean offsets differ");
    assert!(x.color_logits.iter().zip(&z.color_logits).all(|(a, b)| a.to_bits() == b.to_bits()), "resumed colours differ");
    // The refined poses: moved from the recorded ones, and resumed bit for bit.
    let zt = train_part(&dev, &s, &cfg, Some(&state), 6);
    // The recomputed skinning weights: moved by the offsets, and resumed bit for bit.
    let built = avatar();
    let moved_w = (0..built.n).filter(|&i| tx.avatar.skin_weights[i * 8..(i + 1) * 8] != built.skin_weights[i * 8..(i + 1) * 8]).count();
    eprintln!("skinning weights recomputed: {moved_w} of {} Gaussians changed in 6 steps", built.n);
    assert!(moved_w > 0, "no Gaussian's weights followed its mean");
    assert_eq!(zt.avatar.skin_weights, tx.avatar.skin_weights, "resumed skinning weights differ");
    assert_eq!(zt.avatar.skin_joints, tx.avatar.skin_joints);
    let (first, fi) = s.splits.iter().enumerate().find_map(|(si, sp)| (sp.name != "test").then_some((si, 0))).unwrap();
    let recorded = &s.splits[first].frames[fi].smplx.pose;
    let (mut moved, mut moved_expr) = (0, 0);
    for sp in s.splits.iter().filter(|sp| sp.name != "test") {
        for f in &sp.frames {
            if let Some(p) = tx.pose(&sp.name, f.id) {
                let q = zt.pose(&sp.name, f.id).expect("the resumed run knows every pose");
                assert!(p.full_pose.iter().chain(&p.transl).zip(q.full_pose.iter().chain(&q.transl)).all(|(a, b)| a.to_bits() == b.to_bits()), "resumed pose of {}/{} differs", sp.name, f.id);
                assert!(p.expression.len() == q.expression.len() && p.expression.iter().zip(&q.expression).all(|(a, b)| a.to_bits() == b.to_bits()), "resumed expression of {}/{} differs", sp.name, f.id);
                moved += (p.full_pose.iter().zip(&f.smplx.pose.full_pose).any(|(a, b)| (a - b).abs() > 1e-6)) as usize;
                let start = tx.avatar.expression.coefficients(&f.smplx.pose.expression).unwrap();
                assert_eq!(p.expression.len(), start.len(), "the body model's expression coefficients are refined");
                moved_expr += (p.expression.iter().zip(&start).any(|(a, b)| (a - b).abs() > 1e-7)) as usize;
            }
        }
    }
    assert!(moved > 0 && recorded.full_pose.iter().all(|x| x.is_finite()), "no pose was refined");
    assert!(moved_expr > 0, "no expression was refined");
    // A checkpoint of another run is refused, naming the setting.
    let other = TrainConfig { steps: Some(7), ..cfg.clone() };
    let mut t = AvatarTrainer::new(&dev, avatar(), avatar().initial_learnables(Default::default(), 1), &other, 7, None).unwrap();
    let e = t.resume(&state, 7).unwrap_err().to_string();
    assert!(e.contains("total_steps"), "{e}");
    assert_clean(&dev);
}

/// The triplane goes to the GPU texel-major and comes back in the file's channel-major layout
/// unchanged (no step taken); a checkpoint that does not say how it holds the triplane's
/// optimiser state (an older persona's) is refused rather than resumed scrambled.
#[test]
fn triplane_keeps_its_layout_through_the_optimiser_and_checkpoints() {
    use persona_engine::io::safetensors::SafeTensors;
    let dev = device();
    let learn = avatar().initial_learnables(small_net(), 1);
    let cfg = TrainConfig { steps: Some(1), deform: true, ..Default::default() };
    let t = AvatarTrainer::new(&dev, avatar(), learn.clone(), &cfg, 1, None).unwrap();
    assert_eq!(t.learnables().unwrap().net.triplane, learn.net.triplane, "the triplane came back in another layout");
    let state = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("train-state-layout.safetensors");
    t.save_state(&state, 1).unwrap();
    let mut st = SafeTensors::read(&state).unwrap();
    assert!(st.metadata.remove("triplane_layout").is_some(), "the checkpoint names the triplane's layout");
    st.write(&state).unwrap();
    let mut t = AvatarTrainer::new(&dev, avatar(), learn, &cfg, 1, None).unwrap();
    let e = t.resume(&state, 1).unwrap_err().to_string();
    assert!(e.contains("triplane_layout"), "{e}");
    assert_clean(&dev);
}

/// The refined render: a few steps move the network (its output layer starts at zero, so the
/// first offsets are zero) as well as the static learnables, and keep every value finite.
#[test]
fn refined_render_trains_the_network() {
    let dev = device();
    let s = tiny_subject_at(&dev, "train-refined", 7);
    let cfg = TrainConfig { steps: Some(3), deform: true, ..Default::default() };
    let t = train(&dev, &s, &cfg);
    let l = t.learnables().unwrap();
    let (w_out, b_out) = l.net.layers.last().unwrap();
    assert!(w_out.iter().chain(b_out).any(|&x| x != 0.0), "the output layer did not move");
    assert!(l.net.triplane.iter().chain(&l.mean_offsets).chain(&l.color_logits).all(|x| x.is_finite()));
    let init = avatar().initial_learnables(small_net(), 1);
    assert!(l.net.triplane != init.net.triplane, "the triplane did not move");
    // The refined render has its own geometry: its depth, normal and segmentation terms run
    // (the release's `geo_refined`), on the photo on its own seam map; on a generated frame the
    // auxiliary colour learns from it (`img_aux_refined`).
    let mut t = t;
    for sp in s.splits.iter().filter(|sp| sp.name != "test") {
        let (frame, data) = (&sp.frames[0], sp.load(0).unwrap());
        let aux_before = t.learnables().unwrap().rgb_aux_logits;
        t.step(&sp.name, frame, &data, false).unwrap();
        let (v, boundary) = t.refined_terms(frame.width, frame.height).unwrap().expect("a refined render");
        eprintln!("{}: refined terms {v:?}", sp.name);
        assert!(v.iter().all(|x| x.is_finite()) && v[4] > 0.0 && v[5] > 0.0 && v[6] > 0.0, "{}: {v:?}", sp.name);
        let generated = sp.name.starts_with("generated");
        if !generated {
            let b = boundary.expect("the photo's refined seam map");
            let on = b.iter().filter(|&&x| x == 1.0).count();
            assert!(on > 0 && on < b.len() / 2, "{on} refined seam pixels");
        }
        if generated {
            assert_ne!(t.learnables().unwrap().rgb_aux_logits, aux_before, "{}: rgb_aux learns from the generated frame", sp.name);
        }
    }
    assert_clean(&dev);
}

/// Deterministic mode with the deformation network (the default): two runs give the same bits,
/// the network's triplane included (its gradient is summed in a fixed order, not by float
/// atomics, which made two runs differ within the first steps).
#[test]
fn deterministic_mode_repeats_with_the_network() {
    let dev = device();
    let s = tiny_subject_at(&dev, "train-deterministic-net", 3);
    let cfg = TrainConfig { steps: Some(3), deform: true, deterministic: true, ..Default::default() };
    let (x, y) = (train(&dev, &s, &cfg).learnables().unwrap(), train(&dev, &s, &cfg).learnables().unwrap());
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
    assert!(x.net.triplane.iter().any(|&v| v != 0.0), "the triplane is all zeros");
    assert_eq!(bits(&x.net.triplane), bits(&y.net.triplane), "the triplane differs between two runs");
    for (l, (a, b)) in x.net.layers.iter().zip(&y.net.layers).enumerate() {
        assert_eq!((bits(&a.0), bits(&a.1)), (bits(&b.0), bits(&b.1)), "layer {l} differs between two runs");
    }
    assert_eq!(bits(&x.mean_offsets), bits(&y.mean_offsets), "the mean offsets differ between two runs");
    assert_clean(&dev);
}

#[test]
fn balanced_sampling_draws_the_photo_as_often_as_the_generated_frames() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("train-schedule");
    let _ = std::fs::remove_dir_all(&dir);
    let dev = device();
    write_subject(&dev, &dir, SynthSize::Tiny, 6, &mut |_, _, _| {}).unwrap();
    let s = Subject::open(&dir).unwrap();
    let photo = s.splits.iter().position(|x| x.name == "captured").unwrap();
    let order = schedule(&s, &TrainConfig { epochs: 2, ..Default::default() });
    let photos = order.iter().filter(|(si, _)| *si == photo).count();
    assert_eq!(order.len(), 2 * 48);
    assert_eq!(photos, order.len() / 2);
    let plain = schedule(&s, &TrainConfig { epochs: 1, balance: false, ..Default::default() });
    assert_eq!(plain.len(), 25);
    assert_eq!(plain.iter().filter(|(si, _)| *si == photo).count(), 1);
}

/// After an optimiser moves the packed parameters, `record_sync_from_params` puts every value
/// back where the fast path reads it: zeroed fast-path buffers come back byte for byte.
#[test]
fn network_sync_restores_the_fast_path_layouts() {
    use persona_engine::passes::deform::GpuDeformNet;
    let dev = device();
    let a = avatar();
    let mut learn = a.initial_learnables(Default::default(), 3);
    for (i, (w, b)) in learn.net.layers.iter_mut().enumerate() {
        w.iter_mut().enumerate().for_each(|(j, x)| *x += ((i * 31 + j) % 7) as f32 * 1e-3);
        b.iter_mut().enumerate().for_each(|(j, x)| *x = ((i + j) % 5) as f32 * 0.1);
    }
    let net = GpuDeformNet::upload(&dev, &learn.net.to_net(), &a.ring_mask).unwrap();
    let mut bufs = vec![net.w0.clone(), net.b0.clone(), net.misc.clone()];
    bufs.push(net.dense_w.clone());
    let before: Vec<Vec<u8>> = bufs.iter().map(|b| b.read(&dev, 0, b.size()).unwrap()).collect();
    let mut rec = dev.recorder().unwrap();
    for b in &bufs {
        rec.fill(b, 0);
    }
    net.record_sync_from_params(&mut rec).unwrap();
    rec.submit().unwrap();
    for (i, b) in bufs.iter().enumerate() {
        assert!(b.read(&dev, 0, b.size()).unwrap() == before[i], "buffer {} differs after the sync", b.name());
    }
    assert_clean(&dev);
}

/// The hand and eye masks and the hands' TV: the procedural body has both hands and both eyes,
/// each part's mesh covers pixels of a generated frame, its terms are finite and non-zero,
/// and turning them off by weight leaves them out of the step.
#[test]
fn part_masks_join_the_step() {
    let dev = device();
    let s = tiny_subject_at(&dev, "train-parts", 9);
    let cfg = TrainConfig { steps: Some(2), deform: false, ..Default::default() };
    let a = avatar();
    let order = schedule(&s, &cfg);
    let mut t = AvatarTrainer::new(&dev, a.clone(), a.initial_learnables(Default::default(), 1), &cfg, 2, None).unwrap();
    let parts = t.parts();
    let names: Vec<&str> = parts.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["part.hand_right", "part.hand_left", "part.eyes"]);
    assert!(parts.iter().all(|&(_, m)| m > 20 && m < a.n / 4), "{parts:?}");
    let gen = s.splits.iter().position(|sp| sp.name.starts_with("generated")).unwrap();
    let split = &s.splits[gen];
    let frame = &split.frames[0];
    let data = split.load(0).unwrap();
    let (w, h) = (frame.width, frame.height);
    t.step(&split.name, frame, &data, false).unwrap();
    for name in ["part.hand_right", "part.hand_left", "part.eyes"] {
        let cover = t.part_target(name, w, h).unwrap().unwrap().iter().filter(|&&x| x == 1.0).count();
        eprintln!("{name}: {cover} pixels of {w}x{h}");
        assert!(cover > 0, "{name}: its mesh covers no pixel");
    }
    let v = t.part_losses(w, h).unwrap();
    eprintln!("hand mask {:.5}, hand TV {:.6}, eye mask {:.5}", v[0], v[1], v[2]);
    assert!(v.iter().all(|x| x.is_finite() && *x > 0.0), "{v:?}");
    let off = TrainConfig { hand_mask_weight: 0.0, hand_tv_weight: 0.0, eye_mask_weight: 0.0, ..cfg.clone() };
    let t = AvatarTrainer::new(&dev, a.clone(), a.initial_learnables(Default::default(), 1), &off, order.len() as u32, None).unwrap();
    assert!(t.parts().is_empty());
    assert_clean(&dev);
}

/// The seams on a tiny subject: the photo's step marks seams (the canonical positions' edges,
/// dilated) and lowers their image weight to 0.1 while `rgb_aux` stays as it was; a generated
/// frame has no seams and moves `rgb_aux`; with seams off neither happens. The photo's albedo
/// term moves the colours.
#[test]
fn seams_join_the_photo_steps() {
    let dev = device();
    let s = tiny_subject_at(&dev, "train-seams", 10);
    let a = avatar();
    // Deterministic: the albedo check below compares two runs' colours bit for bit.
    let cfg = TrainConfig { steps: Some(2), deform: false, deterministic: true, hand_mask_weight: 0.0, hand_tv_weight: 0.0, eye_mask_weight: 0.0, ..Default::default() };
    let split_of = |generated: bool| s.splits.iter().find(|sp| sp.name.starts_with("generated") == generated).unwrap();
    let start = a.initial_learnables(Default::default(), 1);
    for seams in [true, false] {
        let cfg = TrainConfig { seams, ..cfg.clone() };
        let mut t = AvatarTrainer::new(&dev, a.clone(), start.clone(), &cfg, 2, None).unwrap();
        let photo = split_of(false);
        let frame = &photo.frames[0];
        let (w, h) = (frame.width, frame.height);
        t.step(&photo.name, frame, &photo.load(0).unwrap(), false).unwrap();
        let after_photo = t.learnables().unwrap();
        assert_eq!(after_photo.rgb_aux_logits, start.rgb_aux_logits, "seams={seams}: the photo teaches rgb_aux nothing");
        assert_ne!(after_photo.color_logits, start.color_logits);
        match t.seam_maps(w, h).unwrap() {
            Some((b, wt)) => {
                assert!(seams);
                let on = b.iter().filter(|&&x| x == 1.0).count();
                eprintln!("photo {w}x{h}: {on} seam pixels");
                assert!(on > 0 && on < b.len() / 2, "{on} seam pixels of {}", b.len());
                assert!(b.iter().zip(&wt).all(|(&b, &w)| (b == 1.0 && w == 0.1) || (b == 0.0 && w == 1.0)), "weights follow the seams");
            }
            None => assert!(!seams),
        }
        if seams {
            // The photo's albedo joins its step: the same first step without it moves the
            // colours differently.
            let data = photo.load(0).unwrap();
            assert!(data.albedo.is_some(), "the tiny subject has its photo's albedo");
            let off = TrainConfig { albedo_weight: 0.0, ..cfg.clone() };
            let mut t2 = AvatarTrainer::new(&dev, a.clone(), start.clone(), &off, 2, None).unwrap();
            t2.step(&photo.name, frame, &data, false).unwrap();
            assert_ne!(t2.learnables().unwrap().color_logits, after_photo.color_logits, "the albedo term moves the colours");
        }
        let gen = split_of(true);
        let frame = &gen.frames[0];
        t.step(&gen.name, frame, &gen.load(0).unwrap(), false).unwrap();
        let after_gen = t.learnables().unwrap();
        assert_eq!(after_gen.rgb_aux_logits != start.rgb_aux_logits, seams, "seams={seams}: generated frames teach rgb_aux");
        if let Some((b, wt)) = t.seam_maps(frame.width, frame.height).unwrap() {
            assert!(b.iter().all(|&x| x == 0.0) && wt.iter().all(|&x| x == 1.0), "no seams on a generated frame");
        }
    }
    assert_clean(&dev);
}

/// The face's terms on the photo (the release's `face_geo` and face-patch terms): the photo's
/// step renders the face at the patch's camera (the face covers part of the patch, not all of
/// it), every term is finite and positive, and they move the avatar (the same step without
/// them gives other mean offsets and colours); generated frames run none of them.
#[test]
fn face_terms_join_the_photo_steps() {
    let dev = device();
    let s = tiny_subject_at(&dev, "train-face", 12);
    let a = avatar();
    let cfg = TrainConfig { steps: Some(2), deform: false, deterministic: true, hand_mask_weight: 0.0, hand_tv_weight: 0.0, eye_mask_weight: 0.0, ..Default::default() };
    let start = a.initial_learnables(Default::default(), 1);
    let photo = s.splits.iter().find(|sp| sp.name == "captured").unwrap();
    let frame = &photo.frames[0];
    let data = photo.load(0).unwrap();
    let patch = data.face.as_ref().expect("the tiny subject's photo has a face patch");
    let sizes = ((frame.width, frame.height), (patch.width, patch.height));
    let mut t = AvatarTrainer::new(&dev, a.clone(), start.clone(), &cfg, 2, None).unwrap();
    t.step(&photo.name, frame, &data, false).unwrap();
    let (geo, values, images) = t.face_terms(sizes.1).unwrap().expect("face terms on by default");
    eprintln!("face_geo {geo:.5}, patch terms {values:?}");
    assert!(geo.is_finite() && geo > 0.0, "face_geo {geo}");
    assert_eq!(values.len(), 6);
    assert!(values.iter().all(|v| v.is_finite()), "{values:?}");
    // L1 terms positive, SSIMs in (0, 1].
    for i in [0, 2, 3, 5] {
        assert!(values[i] > 0.0, "term {i}: {values:?}");
    }
    assert!(values[1] > 0.0 && values[1] <= 1.0 && values[4] > 0.0 && values[4] <= 1.0, "{values:?}");
    let [_, m, mesh] = images.unwrap();
    let covered = m.iter().filter(|&&x| x > 0.5).count();
    let both = m.iter().zip(&mesh).filter(|(&a, &b)| a > 0.5 && b > 0.5).count();
    eprintln!("the face covers {covered} of {} patch pixels, its mesh {}, both {both}", m.len(), mesh.iter().filter(|&&x| x > 0.5).count());
    if let Ok(dir) = std::env::var("PERSONA_TEST_FIGURES") {
        let px = m.len();
        let side = (px as f64).sqrt() as u32;
        let img: Vec<f32> = (0..px).flat_map(|p| [m[p], mesh[p], 0.0]).collect();
        persona_engine::io::image::write_png(&std::path::Path::new(&dir).join("face_patch_coverage.png"), side, side, &img, None).unwrap();
    }
    assert!(covered > m.len() / 20 && covered < m.len() * 9 / 10, "{covered} of {}", m.len());
    let (inner, ring) = t.mouth();
    eprintln!("inner mouth: {} Gaussians, ring {}", inner.len(), ring.len());
    // The procedural body's face has no inside: no inner mouth (its eyes face backwards
    // behind the face's front but are never the mouth).
    assert!(inner.is_empty() && ring.is_empty());
    // `face_geo` over a crop around the face (the patch's box) equals the whole photo's.
    let geo_only = TrainConfig { face_patch_weight: 0.0, ..cfg.clone() };
    let no_patch = persona_engine::data::subject::FrameData { face: None, ..data.clone() };
    let mut geos = Vec::new();
    for d in [&data, &no_patch] {
        let mut tg = AvatarTrainer::new(&dev, a.clone(), start.clone(), &geo_only, 2, None).unwrap();
        tg.step(&photo.name, frame, d, false).unwrap();
        geos.push(tg.face_terms(sizes.1).unwrap().unwrap().0);
    }
    eprintln!("face_geo over the crop {:.8}, over the photo {:.8}", geos[0], geos[1]);
    assert!((geos[0] - geos[1]).abs() <= 1e-5 * geos[1].abs(), "{geos:?}");
    let with = t.learnables().unwrap();
    let off = TrainConfig { face_geo_weight: 0.0, face_patch_weight: 0.0, ..cfg.clone() };
    let mut t2 = AvatarTrainer::new(&dev, a.clone(), start.clone(), &off, 2, None).unwrap();
    assert!(t2.face_terms(sizes.1).unwrap().is_none());
    t2.step(&photo.name, frame, &data, false).unwrap();
    let without = t2.learnables().unwrap();
    assert_ne!(with.mean_offsets, without.mean_offsets, "the face terms move the geometry");
    assert_ne!(with.color_logits, without.color_logits, "the face patch moves the colours");
    // A generated frame runs no face term: its step equals one with the face terms off.
    let gen = s.splits.iter().find(|sp| sp.name.starts_with("generated")).unwrap();
    let gd = gen.load(0).unwrap();
    let mut t3 = AvatarTrainer::new(&dev, a.clone(), start.clone(), &cfg, 2, None).unwrap();
    let mut t4 = AvatarTrainer::new(&dev, a.clone(), start.clone(), &off, 2, None).unwrap();
    t3.step(&gen.name, &gen.frames[0], &gd, false).unwrap();
    t4.step(&gen.name, &gen.frames[0], &gd, false).unwrap();
    assert_eq!(t3.learnables().unwrap().mean_offsets, t4.learnables().unwrap().mean_offsets);
    assert_clean(&dev);
}

/// `persona train`'s curves: PSNR above in blue, the loss below in red on a log scale, so a
/// loss falling tenfold ends lower than it starts, and a non-finite value leaves a gap.
#[test]
fn training_plot_draws_psnr_above_and_the_loss_below() {
    use persona_engine::training::plot::training_plot;
    let (w, h) = (320usize, 240usize);
    let loss: Vec<f64> = (0..20).map(|i| 10f64.powf(-(i as f64) / 19.0)).chain([f64::NAN]).collect();
    let psnr: Vec<f64> = (0..21).map(|i| 20.0 + i as f64 * 0.5).collect();
    let px = training_plot(&loss, &psnr, w as u32, h as u32);
    let is = |x: usize, y: usize, c: [f32; 3]| (0..3).all(|k| (px[3 * (y * w + x) + k] - c[k]).abs() < 1e-6);
    let rows = |c: [f32; 3], x: usize| (0..h).filter(|&y| is(x, y, c)).collect::<Vec<usize>>();
    let (blue, red) = ([0.12, 0.35, 0.8], [0.8, 0.2, 0.15]);
    // The curves' rows at the left and right ends of the plot area (clear of the titles).
    let (x0, x1) = (60, w - 35);
    let (b0, b1, r0, r1) = (rows(blue, x0), rows(blue, x1), rows(red, x0), rows(red, x1));
    assert!(!b0.is_empty() && !b1.is_empty() && !r0.is_empty() && !r1.is_empty(), "{b0:?} {b1:?} {r0:?} {r1:?}");
    assert!(b0.iter().chain(&b1).all(|&y| y < h / 2) && r0.iter().chain(&r1).all(|&y| y >= h / 2));
    assert!(b1[0] < b0[0], "PSNR rises, so its curve ends higher");
    assert!(r1[0] > r0[0], "the loss falls, so its curve ends lower");
    // The last loss is NaN: no red beyond the last finite step's column.
    assert!(rows(red, w - 17).is_empty());
}
