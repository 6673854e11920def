//! The release's evaluation protocol on a subject's test split: render each frame with the
//! avatar frozen, on white, at the frame's size, and score it against the frame: PSNR, SSIM
//! and LPIPS-AlexNet over the image (on the GPU, in one recording with the render's outputs),
//! mask IoU, depth L1 after aligning the depths' offset, and the normals' angle error.
use super::maps::{render_camera, MapRenderer};
use super::subject::Split;
use crate::avatar::file::Learnables;
use crate::avatar::Avatar;
use crate::device::Buffer;
use crate::io::image::write_png;
use crate::kernels::ImageView;
use crate::passes::loss::{Channels, Loss, LossKind, LossTerm};
use crate::passes::lpips::{Lpips, LpipsWeights};
use crate::passes::render_bwd::Cotangents;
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

/// Scores `avatar` with `learn` on every frame of `split`; with `out`, writes a side-by-side
/// PNG per frame (render, target, error heat map) into `out/frames/`. With `fit_poses`, each
/// frame's pose is first refitted with the avatar frozen (the release's protocol).
pub fn evaluate(dev: &Device, avatar: Avatar, learn: &Learnables, split: &Split, out: Option<&Path>, lpips: Option<&LpipsWeights>, fit_poses: Option<PoseFitConfig>) -> Result<EvalReport> {
    let n = avatar.n as u32;
    let mut maps = MapRenderer::new(dev, avatar, Some(learn), [1.0, 1.0, 1.0])?;
    let mut fitter = fit_poses.map(|c| PoseFitter::new(dev, n, c)).transpose()?;
    let mut report = EvalReport::default();
    if lpips.is_none() {
        report.notes.push(format!("LPIPS left out: no weights ({})", crate::passes::lpips_weights::HOW_TO_GET));
    }
    let shape_file = split.dir.join("img_shape_orig.json");
    if let Ok(text) = std::fs::read_to_string(&shape_file) {
        if let Ok(v) = serde_json::from_str::<Vec<u64>>(&text) {
            if split.frames.iter().any(|f| v != [f.height as u64, f.width as u64]) {
                report.notes.push(format!("{}: frames were cropped from {v:?}; scored at the stored crop size", shape_file.display()));
            }
        }
    }
    let mut per_size: HashMap<(u32, u32), (Loss, Buffer, Cotangents, Option<Lpips>)> = HashMap::new();
    if let Some(dir) = out {
        std::fs::create_dir_all(dir.join("frames")).map_err(|e| crate::Error::file(dir.display().to_string(), e))?;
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
        let (fwd, m) = maps.render_forward(pose, &cam)?;
        if !per_size.contains_key(&(w, h)) {
            let target = Buffer::new(dev, "eval.target", px as u64 * 12)?;
            let term = |kind, weight| LossTerm { kind, channels: Channels::Features { first: 0, count: 3 }, target: target.clone(), weight };
            let loss = Loss::new(dev, w, h, vec![term(LossKind::L2 { weight: None, mask: None }, 0.0), term(LossKind::Ssim, 0.0)])?;
            let lp = match lpips {
                Some(wt) if wt.net.sizes(h, w).is_some() => Some(Lpips::new(dev, wt, w, h)?),
                _ => None,
            };
            per_size.insert((w, h), (loss, target, Cotangents::new(dev, w, h, fwd.channels)?, lp));
        }
        let (loss, target, cot, lp) = &per_size[&(w, h)];
        target.write(dev, 0, bytemuck::cast_slice(&data.rgb))?;
        let mut rec = dev.recorder()?;
        loss.record(&mut rec, &fwd, cot)?;
        if let Some(lp) = lp {
            lp.record(&mut rec, &fwd.features, ImageView { stride: fwd.channels, offset: 0, channels: 3, pixels: w * h }, target, None)?;
        }
        rec.submit()?;
        let v = loss.values()?;
        let mse = v[0] as f64;
        let mut s = FrameScore { id: info.id, psnr: if mse > 0.0 { -10.0 * mse.log10() } else { 100.0 }, ssim: v[1] as f64, lpips: lp.as_ref().map(|l| l.value()).transpose()?.map(|x| x as f64), pose_fit: fit.as_ref().map(|f| (f.loss_before, f.loss_after)), ..Default::default() };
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
        if let Some(dir) = out {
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
            write_png(&dir.join(format!("frames/{}.png", info.id)), 3 * w, h, &sheet, None)?;
        }
        report.frames.push(s);
    }
    Ok(report)
}
