//! A synthetic subject in the release's layout, rendered from a hidden ground-truth avatar on
//! the procedural body: a textured, striped garment with a skirt-like flare (static mean
//! offsets below the hips) and pose-dependent offsets from a ground-truth deformation network
//! (its output layer drawn at random, so every body Gaussian moves with the nearby joints'
//! pose; the network is the garment's pose-dependent part, not a cloth simulation). `captured/`
//! holds one sharp front "photo"; `generated_0/1` two clips of varied poses whose colours are
//! degraded the way generated frames are (blur, per-frame colour drift, a local identity
//! shift, noise) while masks, depths, normals and segmentations stay exact; `test/` clean
//! frames in novel poses. The avatar is written beside it as `ground_truth.safetensors`.
use super::maps::{render_camera, FrameMaps, MapRenderer};
use super::{write_camera, write_smplx, SmplxFrame, EXPRESSIONS};
use crate::animation::builtin::builtin;
use crate::animation::MotionFrame;
use crate::avatar::file::{save_with, BodyIdentity, Learnables};
use crate::avatar::texture::bake_texture;
use crate::avatar::Avatar;
use crate::body::procedural::{procedural_body, PART_BODY};
use crate::io::image::write_png;
use crate::io::npz::{write_npy, Array};
use crate::math::{axis_angle, logit, matrix_axis_angle, sigmoid, DMat3, DVec3, Rng};
use crate::scene::Camera;
use crate::{Device, Error, Result};
use std::path::Path;

/// How big a subject to make.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SynthSize {
    /// CI: the mesh unsubdivided, 128x128, a few dozen frames.
    Tiny,
    /// One subdivision, 256x256.
    Small,
    /// The paper's: two subdivisions, 1024 x 576 generated frames at focal 2000.
    Full,
}

impl std::str::FromStr for SynthSize {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "tiny" => Ok(SynthSize::Tiny),
            "small" => Ok(SynthSize::Small),
            "full" => Ok(SynthSize::Full),
            _ => Err(format!("unknown size {s:?}; expected tiny, small or full")),
        }
    }
}

struct Plan {
    subdivisions: u32,
    /// (width, height, focal) of generated frames, and of the photo and test frames.
    generated: (u32, u32, f64),
    still: (u32, u32, f64),
    clip_frames: usize,
    test_frames: usize,
    /// Edge of the UV images.
    texture: u32,
}

impl SynthSize {
    fn plan(self) -> Plan {
        match self {
            SynthSize::Tiny => Plan { subdivisions: 0, generated: (128, 128, 154.0), still: (128, 128, 154.0), clip_frames: 12, test_frames: 4, texture: 256 },
            SynthSize::Small => Plan { subdivisions: 1, generated: (256, 256, 307.0), still: (256, 256, 307.0), clip_frames: 40, test_frames: 8, texture: 512 },
            SynthSize::Full => Plan { subdivisions: 2, generated: (576, 1024, 2000.0), still: (1024, 1024, 2000.0), clip_frames: 300, test_frames: 20, texture: 1024 },
        }
    }
}


/// The ground-truth avatar's learnables: garment colours with stripes, a flare below the
/// hips, segmentation colours with the garment as its own part, a live network.
fn ground_truth(avatar: &Avatar, seed: u64) -> Learnables {
    let mut l = avatar.initial_learnables(Default::default(), seed);
    let mut rng = Rng::new(seed ^ 0x5eed);
    let garment = [0.75, 0.22, 0.30];
    for i in 0..avatar.n {
        let t = &avatar.template_positions[3 * i..3 * i + 3];
        let (x, y, z) = (t[0] as f64, t[1] as f64, t[2] as f64);
        if avatar.parts[i] != PART_BODY || !(0.45..1.35).contains(&y) {
            continue;
        }
        let stripe = 0.5 + 0.5 * (y * 40.0).sin();
        for c in 0..3 {
            l.color_logits[3 * i + c] = logit((garment[c] * (0.7 + 0.3 * stripe)) as f32, 1e-3);
        }
        l.seg_colors[3 * i..3 * i + 3].copy_from_slice(&[0.9, 0.8, 0.1]);
        if y < 0.95 {
            // The flare: outward from the body's axis, growing towards the hem.
            let r = (x * x + z * z).sqrt().max(1e-6);
            let flare = 0.08 * ((0.95 - y) / 0.5).clamp(0.0, 1.0);
            l.mean_offsets[3 * i] = (flare * x / r) as f32;
            l.mean_offsets[3 * i + 2] = (flare * z / r) as f32;
        }
    }
    if let Some((w, _)) = l.net.layers.last_mut() {
        w.iter_mut().for_each(|x| *x = rng.symmetric(0.3) as f32);
    }
    l
}

/// A pose near frame `t` of a built-in motion, with noise on the body joints.
fn pose(rng: &mut Rng, motions: &[&str], noise: f64) -> MotionFrame {
    let name = motions[(rng.next_u64() % motions.len() as u64) as usize];
    let m = builtin(name, 24).expect("built-in motion");
    let mut f = m.frames[(rng.next_u64() % 24) as usize].clone();
    for v in &mut f.full_pose[3..66] {
        *v += rng.symmetric(noise);
    }
    f
}

/// The world-space pose `f` seen from `cam`, in camera space (the layout's convention): the
/// root rotation becomes R R_root and the translation R (J0 + trans) + t - J0 (J0 the pelvis).
pub fn to_camera_space(f: &MotionFrame, cam: &Camera, pelvis: [f64; 3]) -> MotionFrame {
    let r = DMat3::from_cols_array_2d(&cam.rot).transpose();
    let root = axis_angle([f.full_pose[0], f.full_pose[1], f.full_pose[2]]);
    let aa = matrix_axis_angle(r * root);
    let j0 = DVec3::from_array(pelvis);
    let tr = r * (j0 + DVec3::from_array(f.transl)) + DVec3::from_array(cam.trans) - j0;
    let mut out = f.clone();
    out.full_pose[..3].copy_from_slice(&aa);
    out.transl = tr.to_array();
    out
}

fn blur(rgb: &[f32], w: usize, h: usize, radius: usize) -> Vec<f32> {
    let mut out = rgb.to_vec();
    for axis in 0..2 {
        let src = out.clone();
        for y in 0..h {
            for x in 0..w {
                for c in 0..3 {
                    let (mut s, mut n) = (0.0, 0.0);
                    for d in -(radius as i64)..=radius as i64 {
                        let (xx, yy) = if axis == 0 { (x as i64 + d, y as i64) } else { (x as i64, y as i64 + d) };
                        if xx >= 0 && yy >= 0 && (xx as usize) < w && (yy as usize) < h {
                            let k = 1.0 / (1.0 + (d * d) as f32);
                            s += k * src[(yy as usize * w + xx as usize) * 3 + c];
                            n += k;
                        }
                    }
                    out[(y * w + x) * 3 + c] = s / n;
                }
            }
        }
    }
    out
}

/// A generated frame's colours: blurred, drifted, locally shifted, noisy.
fn degrade(m: &FrameMaps, rng: &mut Rng) -> Vec<f32> {
    let (w, h) = (m.width as usize, m.height as usize);
    let mut rgb = blur(&m.rgb, w, h, (h / 256).max(1));
    let gain: Vec<f32> = (0..3).map(|_| 1.0 + rng.symmetric(0.08) as f32).collect();
    let bias: Vec<f32> = (0..3).map(|_| rng.symmetric(0.03) as f32).collect();
    // The identity shift: a disc on the body whose colours move by a random offset.
    let on: Vec<usize> = (0..w * h).filter(|&p| m.alpha[p] > 0.5).collect();
    let centre = on.get((rng.next_u64() as usize) % on.len().max(1)).copied().unwrap_or(0);
    let (cx, cy) = ((centre % w) as f32, (centre / w) as f32);
    let radius = 0.1 * h as f32;
    let shift: Vec<f32> = (0..3).map(|_| rng.symmetric(0.15) as f32).collect();
    for p in 0..w * h {
        let (dx, dy) = ((p % w) as f32 - cx, (p / w) as f32 - cy);
        let fall = (-(dx * dx + dy * dy) / (2.0 * radius * radius)).exp() * m.alpha[p];
        for c in 0..3 {
            let v = &mut rgb[3 * p + c];
            *v = (*v * gain[c] + bias[c] + fall * shift[c] + 0.015 * (rng.f64() as f32 * 2.0 - 1.0) * 1.7).clamp(0.0, 1.0);
        }
    }
    rgb
}

fn write_json(path: &Path, v: serde_json::Value) -> Result<()> {
    crate::io::write_atomic(path, |f| std::io::Write::write_all(f, v.to_string().as_bytes()))
}

fn write_frame(dir: &Path, id: usize, m: &FrameMaps, rgb: &[f32], cam: &Camera, smplx: &SmplxFrame, albedo: bool) -> Result<()> {
    let (w, h) = (m.width, m.height);
    let hw = [h as usize, w as usize];
    let mask: Vec<bool> = m.alpha.iter().map(|&a| a >= 0.5).collect();
    let gray = |v: &[bool]| v.iter().flat_map(|&b| [b as u8 as f32; 3]).collect::<Vec<f32>>();
    write_png(&dir.join(format!("images/{id}.png")), w, h, rgb, None)?;
    if albedo {
        write_png(&dir.join(format!("image_intrinsics/{id}_albedo.png")), w, h, &m.rgb, None)?;
    }
    write_png(&dir.join(format!("masks/{id}.png")), w, h, &gray(&mask), None)?;
    let depth: Vec<f32> = m.depth.iter().zip(&mask).map(|(&d, &k)| if k { d } else { 0.0 }).collect();
    write_npy(&dir.join(format!("depths/{id}.npy")), &Array::from_f32(&hw, &depth))?;
    write_npy(&dir.join(format!("depths/{id}_mask.npy")), &Array::from_bool(&hw, &mask))?;
    // The release's normal maps have y and z negated against OpenCV camera axes.
    let normal: Vec<f32> = m.normal.chunks(3).zip(&mask).flat_map(|(n, &k)| if k { [n[0], -n[1], -n[2]] } else { [0.0; 3] }).collect();
    write_npy(&dir.join(format!("normals/{id}.npy")), &Array::from_f32(&[hw[0], hw[1], 3], &normal))?;
    write_npy(&dir.join(format!("normals/{id}_mask.npy")), &Array::from_bool(&hw, &mask))?;
    let seg: Vec<f32> = m.seg.chunks(3).zip(&mask).flat_map(|(s, &k)| if k { [s[0], s[1], s[2]] } else { [0.0; 3] }).collect();
    write_png(&dir.join(format!("segs/{id}.png")), w, h, &seg, None)?;
    write_npy(&dir.join(format!("segs/{id}.npy")), &Array::from_bool(&hw, &mask))?;
    write_camera(&dir.join(format!("cam_params/{id}.json")), cam)?;
    write_smplx(&dir.join(format!("smplx_optimized/smplx_params/{id}.json")), smplx)
}

/// The test frames' margin (x, y) in their original images.
const TEST_MARGIN: (u32, u32) = (16, 8);
/// Face patches' size (the release's `face_patch_shape`).
const FACE_PATCH: u32 = 256;

/// The photo's face patch: a square box around the projected head joint, rendered through
/// the box's camera (a sharp close-up, as the release crops from the photo).
pub fn face_patch(maps: &mut MapRenderer, pose: &MotionFrame, cam: &Camera) -> Result<super::subject::FacePatch> {
    let t = maps.player.avatar.frame_transforms(&pose.full_pose, pose.transl);
    let head = DVec3::from_array(maps.player.avatar.rest_joints[15]);
    let canon = maps.player.avatar.canonical[15].apply(head);
    let p = t[15].apply(canon);
    let side = cam.fx * 0.26 / p.z.max(1e-3);
    let (u, v) = (cam.fx * p.x / p.z + cam.cx, cam.fy * p.y / p.z + cam.cy);
    let bbox = [u - side / 2.0, v - 0.69 * side, side, side];
    let face_cam = super::subject::face_camera(cam, bbox, FACE_PATCH, FACE_PATCH);
    let m = maps.render(pose, &render_camera(&face_cam))?;
    Ok(super::subject::FacePatch { width: FACE_PATCH, height: FACE_PATCH, rgb: m.rgb, bbox })
}

fn write_face_patch(dir: &Path, id: usize, maps: &mut MapRenderer, pose: &MotionFrame, cam: &Camera) -> Result<()> {
    let f = face_patch(maps, pose, cam)?;
    write_png(&dir.join(format!("face_patches/images/{id}.png")), f.width, f.height, &f.rgb, None)?;
    write_json(&dir.join(format!("face_patches/bbox/{id}.json")), serde_json::json!(f.bbox))
}

/// Writes a synthetic subject to `out` (which must not exist yet); returns its frame count.
pub fn write_subject(dev: &Device, out: &Path, size: SynthSize, seed: u64, progress: &mut dyn FnMut(&str, usize, usize)) -> Result<usize> {
    let name = out.display().to_string();
    // A killed run's half subject (`.NAME.partial-PID`) goes first.
    crate::io::outputs::remove_stale_temporaries(out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new(".")));
    if out.exists() {
        return Err(Error::file(&name, "already exists; choose a new --out or remove it"));
    }
    let plan = size.plan();
    let body = procedural_body();
    let avatar = Avatar::build_with(&body.model, &body.parts, &[], plan.subdivisions)?;
    let pelvis = avatar.rest_joints[0];
    let learn = ground_truth(&avatar, seed);
    // Everything goes to a sibling folder first and is renamed at the end: an interrupted run
    // leaves no half subject under `out`.
    let tmp = out.with_file_name(format!(".{}.partial-{}", out.file_name().and_then(|s| s.to_str()).unwrap_or("subject"), std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let result = (|| -> Result<usize> {
        let mut rng = Rng::new(seed);
        let mut maps = MapRenderer::new(dev, avatar.clone(), Some(&learn), [1.0, 1.0, 1.0])?;
        let mut total = 0;
        for split in super::subject::SPLITS {
            let dir = tmp.join(split);
            for sub in ["images", "masks", "depths", "normals", "segs", "cam_params", "smplx_optimized/smplx_params"] {
                std::fs::create_dir_all(dir.join(sub)).map_err(|e| Error::file(dir.join(sub).display().to_string(), e))?;
            }
            let (count, (w, h, f)) = match split {
                "captured" => (1, plan.still),
                "test" => (plan.test_frames, plan.still),
                _ => (plan.clip_frames, plan.generated),
            };
            if split == "captured" {
                for sub in ["image_intrinsics", "face_patches/images", "face_patches/bbox"] {
                    std::fs::create_dir_all(dir.join(sub)).map_err(|e| Error::file(dir.display().to_string(), e))?;
                }
            }
            for id in 0..count {
                progress(split, id, count);
                let (mut world, angle) = match split {
                    "captured" => (builtin("arm-raise", 8).expect("built-in").frames[0].clone(), 0.0),
                    // Novel poses: a motion the clips never show.
                    "test" => (pose(&mut rng, &["kick"], 0.15), rng.symmetric(1.2)),
                    _ => (pose(&mut rng, &["dance", "punch", "arm-raise", "turntable"], 0.25), rng.symmetric(std::f64::consts::PI)),
                };
                // Expressions on the body's 10 components (the file holds 50).
                world.expression = (0..EXPRESSIONS).map(|e| if e < 10 { rng.symmetric(1.5) } else { 0.0 }).collect();
                let cam = if split == "test" {
                    // A crop of a larger original: TEST_MARGIN more on each axis, the crop at
                    // half that (the intrinsics move with the crop; the extrinsics do not).
                    let (mx, my) = TEST_MARGIN;
                    let mut c = Camera::orbit_focal(w + 2 * mx, h + 2 * my, angle, f);
                    (c.cx, c.cy, c.width, c.height) = (c.cx - mx as f64, c.cy - my as f64, w, h);
                    c
                } else {
                    Camera::orbit_focal(w, h, angle, f)
                };
                let pose = to_camera_space(&world, &cam, pelvis);
                let m = maps.render(&pose, &render_camera(&cam))?;
                if split == "captured" {
                    write_face_patch(&dir, id, &mut maps, &pose, &cam)?;
                }
                let rgb = if split.starts_with("generated") { degrade(&m, &mut rng) } else { m.rgb.clone() };
                let smplx = SmplxFrame { pose };
                write_frame(&dir, id, &m, &rgb, &cam, &smplx, split == "captured")?;
                if split == "test" {
                    write_json(&dir.join(format!("images/{id}_bbox_orig.json")), serde_json::json!([TEST_MARGIN.0, TEST_MARGIN.1, w, h]))?;
                }
                total += 1;
            }
            if split.starts_with("generated") {
                let list: String = (0..count).map(|i| format!("{i}\n")).collect();
                crate::io::write_atomic(&dir.join("frame_idx_list.txt"), |f| std::io::Write::write_all(f, list.as_bytes()))?;
            }
            if split == "test" {
                write_json(&dir.join("images/img_shape_orig.json"), serde_json::json!([h + 2 * TEST_MARGIN.1, w + 2 * TEST_MARGIN.0]))?;
            }
        }
        let id_dir = tmp.join("captured/smplx_optimized");
        write_json(&id_dir.join("shape_param.json"), serde_json::json!(vec![0.0; 100]))?;
        write_json(&id_dir.join("joint_offset.json"), serde_json::json!(vec![[0.0; 3]; 55]))?;
        write_json(&id_dir.join("face_offset.json"), serde_json::json!(vec![[0.0; 3]; body.model.num_vertices()]))?;
        // The UV images (the release's inpainted texture, its mask and the segmentation), baked
        // from the ground truth's colours, in captured/ and generated_0/.
        let uv = avatar.uv.as_ref().expect("the procedural body has texture coordinates");
        let colors: Vec<f32> = learn.color_logits.iter().map(|&x| sigmoid(x)).collect();
        let size = plan.texture;
        let (tex, covered) = bake_texture(&avatar.faces, uv, &colors, size, false, 4);
        let (seg, _) = bake_texture(&avatar.faces, uv, &learn.seg_colors, size, true, 4);
        for split in ["captured", "generated_0"] {
            let d = tmp.join(split).join("smplx_optimized");
            write_png(&d.join("smplx_texture_inpaint.png"), size, size, &tex.rgb, None)?;
            write_png(&d.join("smplx_seg_inpaint.png"), size, size, &seg.rgb, None)?;
            let m3: Vec<f32> = covered.iter().flat_map(|&m| [m; 3]).collect();
            write_png(&d.join("smplx_texture_mask.png"), size, size, &m3, None)?;
        }
        save_with(&tmp.join("ground_truth.safetensors"), &BodyIdentity::Procedural { betas: vec![] }, &learn, plan.subdivisions)?;
        Ok(total)
    })();
    match result {
        Ok(n) => {
            std::fs::rename(&tmp, out).map_err(|e| Error::file(&name, e))?;
            Ok(n)
        }
        Err(e) => {
            let _ = std::fs::remove_dir_all(&tmp);
            Err(e)
        }
    }
}
