//! The subject layout: a `tiny` synthetic subject round-trips through the reader, its ground
//! truth scores near-perfectly on its own test split, and damaged copies fail with errors that
//! name the file and the frame.
use persona_engine::avatar::file::load;
use persona_engine::data::eval::evaluate;
use persona_engine::data::subject::{open_split, Subject, SPLITS};
use persona_engine::data::synth::{write_subject, SynthSize};
use persona_engine::io::npz::{write_npy, Array};
use persona_tests::{assert_clean, device};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// One tiny subject for the whole test binary.
fn subject() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("subject");
        let _ = std::fs::remove_dir_all(&dir);
        let dev = device();
        write_subject(&dev, &dir, SynthSize::Tiny, 3, &mut |_, _, _| {}).unwrap();
        assert_clean(&dev);
        dir
    })
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let q = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &q);
        } else {
            std::fs::copy(&p, &q).unwrap();
        }
    }
}

/// A fresh copy of the subject to damage.
fn damaged(tag: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("subject-{tag}"));
    let _ = std::fs::remove_dir_all(&dir);
    copy_dir(subject(), &dir);
    dir
}

#[test]
fn tiny_subject_round_trips_through_the_reader() {
    let s = Subject::open(subject()).unwrap();
    let counts: Vec<usize> = SPLITS.iter().map(|n| s.split(n).frames.len()).collect();
    assert_eq!(counts, vec![1, 12, 12, 4]);
    assert_eq!(s.identity.shape.len(), 100);
    assert_eq!(s.identity.joint_offset.len(), 55);
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    assert!(s.split("captured").maps.albedo);
    for name in SPLITS {
        let sp = s.split(name);
        assert!(sp.maps.depth && sp.maps.normal && sp.maps.seg, "{name}");
        let f = sp.load(0).unwrap();
        let px = (sp.frames[0].width * sp.frames[0].height) as usize;
        assert_eq!(f.rgb.len(), 3 * px);
        let fg = f.mask.iter().filter(|&&m| m > 0.5).count();
        assert!(fg > px / 20 && fg < px / 2, "{name}: {fg} of {px} pixels in the mask");
        assert!(f.mask.iter().all(|&m| m == 0.0 || m == 1.0));
        let (depth, dmask) = f.depth.unwrap();
        assert!((0..px).filter(|&p| dmask[p] > 0.5).all(|p| depth[p] > 0.5 && depth[p] < 10.0), "{name}: depths");
        let (normal, nmask) = f.normal.unwrap();
        for p in (0..px).filter(|&p| nmask[p] > 0.5) {
            let l = (normal[3 * p].powi(2) + normal[3 * p + 1].powi(2) + normal[3 * p + 2].powi(2)).sqrt();
            assert!((l - 1.0).abs() < 1e-3, "{name}: normal length {l}");
        }
        // The release's normals face the camera with z towards it (y and z negated).
        let facing = (0..px).filter(|&p| nmask[p] > 0.5 && normal[3 * p + 2] > 0.0).count();
        assert!(facing * 10 > fg * 7, "{name}: {facing} of {fg} normals face the camera");
    }
    // A camera-space pose: the root translation puts the body in front of the camera.
    let cap = &s.split("captured").frames[0];
    assert!(cap.smplx.pose.transl[2] > 1.0, "{:?}", cap.smplx.pose.transl);
}

#[test]
fn ground_truth_scores_near_perfectly_on_its_test_split() {
    let dev = device();
    let (avatar, learn, _) = load(&subject().join("ground_truth.safetensors"), None).unwrap();
    let (split, _) = open_split(&subject().join("test")).unwrap();
    let r = evaluate(&dev, avatar, &learn, &split, None, None, None).unwrap();
    let m = r.mean();
    assert!(m.psnr >= 40.0, "PSNR {:.2}", m.psnr);
    assert!(m.iou >= 0.99, "IoU {:.4}", m.iou);
    assert!(m.ssim > 0.99, "SSIM {:.4}", m.ssim);
    assert!(m.depth_l1.unwrap() < 1e-3 && m.normal_deg.unwrap() < 1.0, "{m:?}");
    assert_clean(&dev);
}

/// The error of opening `dir`, as text.
fn open_err(dir: &Path) -> String {
    Subject::open(dir).map(|_| ()).unwrap_err().to_string()
}

#[test]
fn missing_split_is_named() {
    let d = damaged("split");
    std::fs::remove_dir_all(d.join("generated_1")).unwrap();
    let e = open_err(&d);
    assert!(e.contains("generated_1") && e.contains("missing split"), "{e}");
}

#[test]
fn missing_mask_names_file_and_frame() {
    let d = damaged("mask");
    std::fs::remove_file(d.join("generated_0/masks/3.png")).unwrap();
    let e = open_err(&d);
    assert!(e.contains("generated_0/masks/3.png") && e.contains("frame 3"), "{e}");
}

#[test]
fn depth_of_the_wrong_shape_names_file_and_frame() {
    let d = damaged("depth");
    write_npy(&d.join("captured/depths/0.npy"), &Array::from_f32(&[10, 12], &[1.0; 120])).unwrap();
    let e = open_err(&d);
    assert!(e.contains("captured/depths/0.npy") && e.contains("frame 0") && e.contains("[128, 128]"), "{e}");
}

#[test]
fn nan_in_a_pose_names_file_and_frame() {
    let d = damaged("nan");
    let p = d.join("test/smplx_optimized/smplx_params/2.json");
    let text = std::fs::read_to_string(&p).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["body_pose"][4][1] = serde_json::Value::String("NaN".into());
    std::fs::write(&p, v.to_string()).unwrap();
    let e = open_err(&d);
    assert!(e.contains("smplx_params/2.json") && e.contains("frame 2") && e.contains("body_pose"), "{e}");
    // A literal NaN, as Python's json writes it, is no JSON at all.
    std::fs::write(&p, text.replacen("0.", "NaN, 0.", 1)).unwrap();
    let e = open_err(&d);
    assert!(e.contains("smplx_params/2.json") && e.contains("frame 2"), "{e}");
}

#[test]
fn camera_with_a_non_rotation_is_named() {
    let d = damaged("rot");
    let p = d.join("generated_1/cam_params/5.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    v["R"][0][0] = serde_json::json!(v["R"][0][0].as_f64().unwrap() * 2.0);
    std::fs::write(&p, v.to_string()).unwrap();
    let e = open_err(&d);
    assert!(e.contains("cam_params/5.json") && e.contains("frame 5") && e.contains("rotation"), "{e}");
}

#[test]
fn mismatched_frame_indices_are_named() {
    let d = damaged("idx");
    let list = d.join("generated_0/frame_idx_list.txt");
    let text = std::fs::read_to_string(&list).unwrap();
    std::fs::write(&list, text.replace("\n7\n", "\n70\n")).unwrap();
    let e = open_err(&d);
    assert!(e.contains("frame_idx_list.txt") && e.contains("70") && e.contains('7'), "{e}");
    // A frame without its SMPL-X file.
    std::fs::write(&list, &text).unwrap();
    std::fs::remove_file(d.join("generated_0/smplx_optimized/smplx_params/9.json")).unwrap();
    let e = open_err(&d);
    assert!(e.contains("smplx_params/9.json") && e.contains("frame 9"), "{e}");
}

/// A split's SMPL-X folder plays as a motion with the split's own cameras (`animate --camera
/// motion`): the same poses and cameras the reader indexes.
#[test]
fn a_split_plays_as_a_motion_with_its_cameras() {
    let s = Subject::open(subject()).unwrap();
    let test = s.split("test");
    let m = persona_engine::animation::files::read_persona_folder(&test.dir.join("smplx_optimized/smplx_params")).unwrap();
    let cams = m.cameras.as_ref().expect("cam_params beside the folder");
    assert_eq!(cams.len(), test.frames.len());
    for (i, f) in test.frames.iter().enumerate() {
        assert_eq!(m.frames[i], f.smplx.pose);
        assert_eq!((cams[i].rot, cams[i].trans, cams[i].fx, cams[i].cx), (f.camera.rot, f.camera.trans, f.camera.fx, f.camera.cx));
    }
    // A folder without cameras beside it has none.
    let d = damaged("nocams");
    std::fs::remove_dir_all(d.join("test/cam_params")).unwrap();
    let m = persona_engine::animation::files::read_persona_folder(&d.join("test/smplx_optimized/smplx_params")).unwrap();
    assert!(m.cameras.is_none());
}

#[test]
fn fit_poses_recovers_a_perturbed_test_pose() {
    use persona_engine::training::pose_fit::PoseFitConfig;
    let dev = device();
    let (avatar, learn, _) = load(&subject().join("ground_truth.safetensors"), None).unwrap();
    let (mut split, _) = open_split(&subject().join("test")).unwrap();
    split.frames.truncate(1);
    // The recorded poses, off by a few degrees on the root and body and 1.5 cm in depth.
    let mut rng = persona_engine::math::Rng::new(5);
    for f in &mut split.frames {
        for v in &mut f.smplx.pose.full_pose[..66] {
            *v += rng.symmetric(0.06);
        }
        f.smplx.pose.transl[0] += 0.015;
    }
    let plain = evaluate(&dev, avatar.clone(), &learn, &split, None, None, None).unwrap();
    let fitted = evaluate(&dev, avatar, &learn, &split, None, None, Some(PoseFitConfig { steps: 30, lr: 4e-3 })).unwrap();
    for (a, b) in plain.frames.iter().zip(&fitted.frames) {
        let (before, after) = b.pose_fit.unwrap();
        eprintln!("frame {}: PSNR {:.2} -> {:.2} dB, IoU {:.4} -> {:.4}, fit loss {before:.4} -> {after:.4}", a.id, a.psnr, b.psnr, a.iou, b.iou);
        assert!(after < 0.7 * before, "the fit lowers its loss: {before} -> {after}");
        assert!(b.psnr > a.psnr + 2.0 && b.iou > a.iou, "the refit pose scores better");
    }
    assert!(fitted.to_json().contains("pose_fit_loss"));
    assert_clean(&dev);
}

#[test]
fn uv_images_give_the_initial_colours() {
    use persona_engine::body::procedural::{procedural_body, to_npz};
    use persona_engine::body::smplx::BodyModel;
    let s = Subject::open(subject()).unwrap();
    let uv = s.uv.as_ref().expect("the synthetic subject has UV images");
    assert!(uv.mask.is_some() && uv.seg.is_some());
    assert!(s.summary().contains("UV images"));
    let (gt, gl, _) = load(&subject().join("ground_truth.safetensors"), None).unwrap();
    let mut learn = gt.initial_learnables(Default::default(), 1);
    let before = learn.color_logits.clone();
    let line = uv.initialise(&gt, &mut learn);
    assert!(line.contains("initial colours of"), "{line}");
    let sig = |x: f32| 1.0 / (1.0 + (-x).exp());
    let err = |l: &[f32]| l.iter().zip(&gl.color_logits).map(|(a, b)| (sig(*a) - sig(*b)).abs()).sum::<f32>() / l.len() as f32;
    let (e0, e1) = (err(&before), err(&learn.color_logits));
    assert!(e1 < 0.02 && e1 < 0.5 * e0, "mean colour error {e0:.4} (procedural) -> {e1:.4} (UV images)");
    let seg_err = learn.seg_colors.iter().zip(&gl.seg_colors).filter(|(a, b)| (*a - *b).abs() > 0.1).count();
    assert!(seg_err * 50 < learn.seg_colors.len(), "{seg_err} segmentation values off");

    // The body's texture layout survives the SMPL-X npz layout; a bad corner index is named.
    let body = procedural_body();
    let mut z = to_npz(&body, "body.npz");
    let m = BodyModel::from_npz(&z).unwrap();
    assert_eq!((m.vt.len(), m.ft.len()), (body.model.vt.len(), body.model.ft.len()));
    let mut ft = z.get("ft", &[persona_engine::io::npz::Dim::Any, persona_engine::io::npz::Dim::Exactly(3)]).unwrap().to_f64();
    ft[7] = 1e7;
    z.insert("ft", Array::from_f64(&[ft.len() / 3, 3], &ft));
    let e = BodyModel::from_npz(&z).unwrap_err().to_string();
    assert!(e.contains("ft") && e.contains("texture coordinate"), "{e}");

    // A mask of another size than the texture is an error naming it.
    let d = damaged("uv-mask");
    let mask = d.join("captured/smplx_optimized/smplx_texture_mask.png");
    persona_engine::io::image::write_png(&mask, 8, 8, &vec![1.0; 3 * 64], None).unwrap();
    let e = open_err(&d);
    assert!(e.contains("smplx_texture_mask.png") && e.contains("8x8"), "{e}");
}

#[test]
fn face_patches_and_original_placement_are_read() {
    let s = Subject::open(subject()).unwrap();
    let cap = s.split("captured");
    assert!(cap.maps.face, "{:?}", s.warnings);
    let d = cap.load(0).unwrap();
    let face = d.face.expect("the photo has a face patch");
    assert_eq!((face.width, face.height), (256, 256));
    let fc = face.camera(&cap.frames[0].camera);
    assert!(fc.fx > cap.frames[0].camera.fx * 4.0, "a close-up: {} vs {}", fc.fx, cap.frames[0].camera.fx);

    // A box of the wrong shape is an error naming the file and frame.
    let dmg = damaged("face-bbox");
    std::fs::write(dmg.join("captured/face_patches/bbox/0.json"), "[1, 2, -3, 4]").unwrap();
    let e = open_err(&dmg);
    assert!(e.contains("bbox/0.json") && e.contains("frame 0"), "{e}");

    // Test frames are crops of a larger original: scored pasted back at the original size.
    let dmg = damaged("bbox-orig");
    std::fs::write(dmg.join("test/images/0_bbox_orig.json"), "[16, 8, 120, 128]").unwrap();
    let dev = device();
    let (avatar, learn, _) = load(&subject().join("ground_truth.safetensors"), None).unwrap();
    let (split, _) = open_split(&dmg.join("test")).unwrap();
    let e = evaluate(&dev, avatar, &learn, &split, None, None, None).unwrap_err().to_string();
    assert!(e.contains("0_bbox_orig.json") && e.contains("inside the 160x144 original"), "{e}");
}
