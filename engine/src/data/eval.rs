//! The release's evaluation protocol on a subject's test split: optionally refit each frame's
//! pose with the avatar frozen, render it on white, paste render and target back into white
//! images of the original size (`images/img_shape_orig.json`, each frame's
//! `images/{i}_bbox_orig.json`), make the pixels outside the target's mask white in both (as
//! the release's evaluation scripts do), and score: PSNR and SSIM (f64, on the CPU) and
//! LPIPS-AlexNet (on the GPU) over that image, mask IoU, depth L1 after aligning the depths'
//! offset, and the normals' angle error over the crop.
use super::maps::{render_camera, MapRenderer};
use super::subject::Split;
use crate::avatar::file::Learnables;
use crate::avatar::Avatar;
use crate::device::Buffer;
use crate::io::image::png;
use crate::io::Outputs;
use crate::kernels::ImageView;
use crate::passes::lpips::{Lpips, LpipsWeights};
use crate::training::pose_fit::{PoseFitConfig, PoseFitter};
use crate::{Device, Result};
use std::collections::HashMap;
use std::path::Path;

/// One frame's scores (None: the frame lacks the map, or LPIPS weights are absent).
#[derive(Clone, Debug, Default)]
pub struct FrameScore {
    pub id: u64,
    pub psnr: f64,
    pub ssim: f64,
    pub lpips: Option<f64>,
    pub iou: f64,
    pub depth_l1: Option<f64>,
    pub normal_deg: Option<f64>,
    /// With a pose refit: the fitting loss before and after.
    pub pose_fit: Option<(f64, f64)>,
}

#[derive(Clone, Debug, Default)]
pub struct EvalReport {
    pub frames: Vec<FrameScore>,
    /// What was left out and why.
    pub notes: Vec<String>,
}

fn mean(v: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let v: Vec<f64> = v.flatten().collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

impl EvalReport {
    /// Means over frames (a metric no frame has stays None).
    pub fn mean(&self) -> FrameScore {
        let f = &self.frames;
        FrameScore {
            id: 0,
            psnr: mean(f.iter().map(|s| Some(s.psnr))).unwrap_or(0.0),
            ssim: mean(f.iter().map(|s| Some(s.ssim))).unwrap_or(0.0),
            lpips: mean(f.iter().map(|s| s.lpips)),
            iou: mean(f.iter().map(|s| Some(s.iou))).unwrap_or(0.0),
            depth_l1: mean(f.iter().map(|s| s.depth_l1)),
            normal_deg: mean(f.iter().map(|s| s.normal_deg)),
            pose_fit: None,
        }
    }

    pub fn to_json(&self) -> String {
        let one = |s: &FrameScore| {
            let mut v = serde_json::json!({ "id": s.id, "psnr": s.psnr, "ssim": s.ssim, "lpips_alex": s.lpips, "mask_iou": s.iou, "depth_l1": s.depth_l1, "normal_angle_deg": s.normal_deg });
            if let Some((a, b)) = s.pose_fit {
                v["pose_fit_loss"] = serde_json::json!({ "before": a, "after": b });
            }
            v
        };
        let mut m = one(&self.mean());
        m.as_object_mut().unwrap().remove("id");
        serde_json::json!({ "frames": self.frames.iter().map(one).collect::<Vec<_>>(), "mean": m, "notes": self.notes }).to_string()
    }

    pub fn table(&self) -> String {
        let opt = |v: Option<f64>, p: usize| v.map_or("-".to_string(), |x| format!("{x:.p$}"));
        let mut s = format!("{:>6} {:>8} {:>7} {:>7} {:>7} {:>9} {:>8}\n", "frame", "PSNR", "SSIM", "LPIPS", "IoU", "depth L1", "normal");
        let row = |name: String, f: &FrameScore| format!("{name:>6} {:>8.2} {:>7.4} {:>7} {:>7.4} {:>9} {:>8}\n", f.psnr, f.ssim, opt(f.lpips, 4), f.iou, opt(f.depth_l1, 4), opt(f.normal_deg, 2));
        for f in &self.frames {
            s += &row(f.id.to_string(), f);
        }
        s += &row("mean".into(), &self.mean());
        s
    }
}

/// Where a test crop sits in its original image.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Placement {
    width: u32,
    height: u32,
    x: u32,
    y: u32,
}

fn read_ints(path: &Path, n: usize) -> Result<Vec<u32>> {
    let file = path.display().to_string();
    let v = super::json(path)?;
    let a = v.as_array().filter(|a| a.len() == n).ok_or_else(|| crate::Error::file(&file, format!("expected a list of {n} non-negative integers")))?;
    a.iter().map(|x| x.as_f64().filter(|f| *f >= 0.0 && f.fract() == 0.0 && *f < 1e6).map(|f| f as u32).ok_or_else(|| crate::Error::file(&file, format!("expected a list of {n} non-negative integers, found {x}")))).collect()
}

/// The original image size [h, w] (`images/img_shape_orig.json`, where the release keeps it,
/// or `img_shape_orig.json` beside `images/`), None when neither exists.
fn original_shape(split: &Split) -> Result<Option<(u32, u32)>> {
    for p in [split.dir.join("images/img_shape_orig.json"), split.dir.join("img_shape_orig.json")] {
        if p.exists() {
            let v = read_ints(&p, 2)?;
            return Ok(Some((v[1], v[0])));
        }
    }
    Ok(None)
}

/// A frame's place in the original image (`images/{i}_bbox_orig.json`, [x, y, w, h], the
/// crop's own size, inside the original).
fn placement(split: &Split, info: &super::subject::FrameInfo, (width, height): (u32, u32)) -> Result<Placement> {
    let path = split.dir.join(format!("images/{}_bbox_orig.json", info.id));
    let file = path.display().to_string();
    if !path.exists() {
        return Err(crate::Error::file(&file, format!("missing: frame {} needs its place in the {width}x{height} original (img_shape_orig.json)", info.id)));
    }
    let b = read_ints(&path, 4)?;
    if (b[2], b[3]) != (info.width, info.height) || b[0] + b[2] > width || b[1] + b[3] > height {
        return Err(crate::Error::file(&file, format!("[x, y, w, h] = {b:?}: expected the frame's {}x{} inside the {width}x{height} original", info.width, info.height)));
    }
    Ok(Placement { width, height, x: b[0], y: b[1] })
}

/// Scores `avatar` with `learn` on every frame of `split`; with `out`, writes a side-by-side
/// PNG per frame (render, target, error heat map) into `out/frames/` through the command's
/// outputs (in place at its commit, which also removes an earlier run's frames there). With `fit_poses`, each
/// frame's pose is first refitted with the avatar frozen (the release's protocol).
pub fn evaluate(dev: &Device, avatar: Avatar, learn: &Learnables, split: &Split, mut out: Option<(&mut Outputs, &Path)>, lpips: Option<&LpipsWeights>, fit_poses: Option<PoseFitConfig>) -> Result<EvalReport> {
    let n = avatar.n as u32;
    let mut maps = MapRenderer::new(dev, avatar, Some(learn), [1.0, 1.0, 1.0])?;
    let mut fitter = fit_poses.map(|c| PoseFitter::new(dev, n, c)).transpose()?;
    let mut report = EvalReport::default();
    if lpips.is_none() {
        report.notes.push(format!("LPIPS left out: no weights ({})", crate::passes::lpips_weights::HOW_TO_GET));
    }
    let orig_shape = original_shape(split)?;
    if orig_shape.is_none() {
        report.notes.push(format!("{}: no img_shape_orig.json; frames are scored at their stored size", split.dir.display()));
    }
    let mut per_size: HashMap<(u32, u32), (Buffer, Buffer, Option<Lpips>)> = HashMap::new();
    if let Some((outs, dir)) = &mut out {
        outs.folder(&dir.join("frames"), &["*.png"])?;
    }
    for (i, info) in split.frames.iter().enumerate() {
        let data = split.load(i)?;
        let (w, h) = (info.width, info.height);
        let px = (w * h) as usize;
        let cam = render_camera(&info.camera);
        let fit = match &mut fitter {
            Some(f) => Some(f.fit(&mut maps.player, &info.smplx.pose, &cam, &data.rgb, &data.mask)?),
            None => None,
        };
        let pose = fit.as_ref().map_or(&info.smplx.pose, |f| &f.frame);
        let (_, m) = maps.render_forward(pose, &cam)?;
        // The release's scoring: render and target pasted into white images of the original
        // size at the crop's place, pixels outside the target's mask white in both.
        let place = match orig_shape {
            Some(shape) => Some(placement(split, info, shape)?),
            None => None,
        };
        let (cw, ch) = place.map_or((w, h), |p| (p.width, p.height));
        let (x0, y0) = place.map_or((0, 0), |p| (p.x, p.y));
        let paste = |img: &[f32], c: usize, fill: f32| {
            let mut out = vec![fill; ch as usize * cw as usize * c];
            for y in 0..h as usize {
                let row = ((y + y0 as usize) * cw as usize + x0 as usize) * c;
                out[row..row + w as usize * c].copy_from_slice(&img[y * w as usize * c..(y + 1) * w as usize * c]);
            }
            out
        };
        let mask_c = paste(&data.mask, 1, 1.0);
        let composite = |img: &[f32]| -> Vec<f32> { paste(img, 3, 1.0).iter().enumerate().map(|(k, &v)| v * mask_c[k / 3] + 1.0 - mask_c[k / 3]).collect() };
        let (render_c, target_c) = (composite(&m.rgb), composite(&data.rgb));
        let f64s = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
        let (rx, tx) = (f64s(&render_c), f64s(&target_c));
        let mse = rx.iter().zip(&tx).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / rx.len() as f64;
        let ssim = persona_kernels::cpu::loss::ssim(&rx, &tx, ch as usize, cw as usize, 3).0;
        if !per_size.contains_key(&(cw, ch)) {
            let cpx = (cw * ch) as u64;
            let lp = match lpips {
                Some(wt) if wt.net.sizes(ch, cw).is_some() => Some(Lpips::new(dev, wt, cw, ch)?),
                _ => None,
            };
            per_size.insert((cw, ch), (Buffer::new(dev, "eval.render", cpx * 12)?, Buffer::new(dev, "eval.target", cpx * 12)?, lp));
        }
        let (render_buf, target_buf, lp) = &per_size[&(cw, ch)];
        let lpips_value = match lp {
            Some(lp) => {
                render_buf.write(dev, 0, bytemuck::cast_slice(&render_c))?;
                target_buf.write(dev, 0, bytemuck::cast_slice(&target_c))?;
                let mut rec = dev.recorder()?;
                lp.record(&mut rec, render_buf, ImageView { stride: 3, offset: 0, channels: 3, pixels: cw * ch }, target_buf, None)?;
                rec.submit()?;
                Some(lp.value()? as f64)
            }
            None => None,
        };
        let mut s = FrameScore { id: info.id, psnr: if mse > 0.0 { -10.0 * mse.log10() } else { 100.0 }, ssim, lpips: lpips_value, pose_fit: fit.as_ref().map(|f| (f.loss_before, f.loss_after)), ..Default::default() };
        let rm: Vec<bool> = m.alpha.iter().map(|&a| a >= 0.5).collect();
        let tm: Vec<bool> = data.mask.iter().map(|&a| a >= 0.5).collect();
        let inter = rm.iter().zip(&tm).filter(|(a, b)| **a && **b).count();
        let union = rm.iter().zip(&tm).filter(|(a, b)| **a || **b).count();
        s.iou = if union == 0 { 1.0 } else { inter as f64 / union as f64 };
        if let Some((depth, valid)) = &data.depth {
            let mut diff: Vec<f64> = (0..px).filter(|&p| rm[p] && valid[p] > 0.5).map(|p| m.depth[p] as f64 - depth[p] as f64).collect();
            if !diff.is_empty() {
                diff.sort_by(f64::total_cmp);
                let shift = diff[diff.len() / 2];
                s.depth_l1 = Some(diff.iter().map(|d| (d - shift).abs()).sum::<f64>() / diff.len() as f64);
            }
        }
        if let Some((normal, valid)) = &data.normal {
            let mut total = 0.0;
            let mut n = 0usize;
            for p in (0..px).filter(|&p| rm[p] && valid[p] > 0.5) {
                // Rendered normals are OpenCV camera axes; stored ones have y and z negated.
                let a = [m.normal[3 * p] as f64, -m.normal[3 * p + 1] as f64, -m.normal[3 * p + 2] as f64];
                let b = [normal[3 * p] as f64, normal[3 * p + 1] as f64, normal[3 * p + 2] as f64];
                let la = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
                let lb = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
                if la > 1e-6 && lb > 1e-6 {
                    total += ((a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) / (la * lb)).clamp(-1.0, 1.0).acos().to_degrees();
                    n += 1;
                }
            }
            s.normal_deg = (n > 0).then(|| total / n as f64);
        }
        if let Some((outs, dir)) = &mut out {
            let (wu, hu) = (w as usize, h as usize);
            let mut sheet = vec![0f32; 3 * wu * hu * 3];
            for y in 0..hu {
                for x in 0..wu {
                    let p = y * wu + x;
                    let err = (0..3).map(|c| (m.rgb[3 * p + c] - data.rgb[3 * p + c]).abs()).sum::<f32>() / 3.0;
                    let e = (err * 4.0).min(1.0);
                    let heat = [e, (1.0 - (2.0 * e - 1.0).abs()).max(0.0), 1.0 - e];
                    for c in 0..3 {
                        sheet[(y * 3 * wu + x) * 3 + c] = m.rgb[3 * p + c];
                        sheet[(y * 3 * wu + wu + x) * 3 + c] = data.rgb[3 * p + c];
                        sheet[(y * 3 * wu + 2 * wu + x) * 3 + c] = heat[c];
                    }
                }
            }
            outs.write(&dir.join(format!("frames/{}.png", info.id)), png(3 * w, h, &sheet, None))?;
        }
        report.frames.push(s);
    }
    Ok(report)
}
