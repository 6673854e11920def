//! Training an avatar on a subject, one frame per step, in one recording and one fence: the
//! static learnables (mean offsets, log-scales, colour logits) activated, the base avatar
//! skinned to the frame's camera-space pose (`lbs_fwd`) and rendered, the image loss
//! (0.8 L1 + 0.2 (1 - SSIM), + LPIPS-VGG when its weights are given) and the mask loss (L1 on alpha) against the frame, the render's
//! backward, the skinning's backward to the mean offsets (`lbs_bwd`), the activations'
//! backward and Adam with the release's groups, eps 1e-15 and learning rates / 10 at 75%.
//! Frames are drawn with balanced sampling: the photo as often as all generated frames.
//! What this step does not do yet (the paper's refined render through the network, pose
//! refinement, depth, normal and segmentation losses, Laplacians, seams, face and hand
//! terms) is listed in the README's Training section.
use super::adam::{Adam, GroupConfig, Schedule};
use super::fit::psnr;
use crate::avatar::file::Learnables;
use crate::avatar::Avatar;
use crate::data::maps::render_camera;
use crate::data::subject::{FrameInfo, Subject};
use crate::device::{Buffer, Device, StageTimes};
use crate::math::Rng;
use crate::passes::loss::{Channels, Loss, LossKind, LossTerm};
use crate::passes::render::Renderer;
use crate::passes::render_bwd::{Cotangents, GpuGradients};
use crate::passes::skin::GpuAvatar;
use crate::scene::RenderSettings;
use crate::{Error, Result};
use crate::passes::lpips::{Lpips, LpipsWeights};
use persona_kernels::{ActivateBwdPush, ActivateFwdPush, ImageView};
use std::collections::HashMap;

const EXP: u32 = 0;
const SIGMOID: u32 = 1;
/// Loss terms: image L1, 1 - SSIM, mask L1, and a zero-weight MSE for PSNR.
const MSE_TERM: usize = 3;

#[derive(Clone, Debug)]
pub struct TrainConfig {
    pub epochs: u32,
    /// Total steps (None: `epochs` passes over the balanced frame list).
    pub steps: Option<u32>,
    pub seed: u64,
    pub deterministic: bool,
    /// Balanced sampling (the photo as often as all generated frames); off: each frame once.
    pub balance: bool,
    pub lr_mean_offsets: f64,
    pub lr_log_scales: f64,
    pub lr_colors: f64,
    pub image_weight: f32,
    pub mask_weight: f32,
    /// LPIPS-VGG's weight in the image loss (the release: 1); used when the trainer is given
    /// LPIPS weights.
    pub lpips_weight: f32,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig { epochs: 5, steps: None, seed: 1, deterministic: false, balance: true, lr_mean_offsets: 1e-3, lr_log_scales: 1e-2, lr_colors: 1e-2, image_weight: 1.0, mask_weight: 1.0, lpips_weight: 1.0 }
    }
}

impl TrainConfig {
    /// Overrides fields from a JSON object (`epochs`, `steps`, `seed`, `deterministic`,
    /// `balance`, `lr_mean_offsets`, `lr_log_scales`, `lr_colors`, `image_weight`,
    /// `mask_weight`, `lpips_weight`); an unknown key or a value of the wrong type is an error
    /// naming it.
    pub fn apply_json(&mut self, path: &std::path::Path) -> Result<()> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| Error::file(&file, e))?;
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| Error::file(&file, format!("not JSON: {e}")))?;
        let obj = v.as_object().ok_or_else(|| Error::file(&file, "expected a JSON object"))?;
        for (k, x) in obj {
            let num = || x.as_f64().filter(|f| f.is_finite()).ok_or_else(|| Error::input(&file, k, "expected a finite number"));
            let count = || x.as_u64().and_then(|u| u32::try_from(u).ok()).ok_or_else(|| Error::input(&file, k, "expected a non-negative integer"));
            let flag = || x.as_bool().ok_or_else(|| Error::input(&file, k, "expected true or false"));
            match k.as_str() {
                "epochs" => self.epochs = count()?,
                "steps" => self.steps = Some(count()?),
                "seed" => self.seed = x.as_u64().ok_or_else(|| Error::input(&file, k, "expected a non-negative integer"))?,
                "deterministic" => self.deterministic = flag()?,
                "balance" => self.balance = flag()?,
                "lr_mean_offsets" => self.lr_mean_offsets = num()?,
                "lr_log_scales" => self.lr_log_scales = num()?,
                "lr_colors" => self.lr_colors = num()?,
                "image_weight" => self.image_weight = num()? as f32,
                "mask_weight" => self.mask_weight = num()? as f32,
                "lpips_weight" => self.lpips_weight = num()? as f32,
                _ => return Err(Error::input(&file, k, "unknown setting (epochs, steps, seed, deterministic, balance, lr_mean_offsets, lr_log_scales, lr_colors, image_weight, mask_weight, lpips_weight)")),
            }
        }
        Ok(())
    }
}

#[derive(Clone, Copy, Debug)]
pub struct TrainStep {
    pub step: u32,
    pub loss: f64,
    pub psnr: f64,
}

/// (split index, frame index) in training order.
pub fn schedule(subject: &Subject, cfg: &TrainConfig) -> Vec<(usize, usize)> {
    let mut rng = Rng::new(cfg.seed);
    let generated: Vec<(usize, usize)> = subject.splits.iter().enumerate().filter(|(_, s)| s.name.starts_with("generated")).flat_map(|(si, s)| (0..s.frames.len()).map(move |f| (si, f))).collect();
    let captured = subject.splits.iter().position(|s| s.name == "captured").expect("a subject has a captured split");
    let photos = subject.splits[captured].frames.len();
    let mut epoch: Vec<(usize, usize)> = generated.clone();
    let repeats = if cfg.balance { generated.len().max(1) } else { photos };
    epoch.extend((0..repeats).map(|i| (captured, i % photos)));
    let mut order = Vec::new();
    let total = cfg.steps.map_or(cfg.epochs as usize * epoch.len(), |s| s as usize);
    while order.len() < total {
        let mut e = epoch.clone();
        for i in (1..e.len()).rev() {
            e.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
        }
        order.extend(e);
    }
    order.truncate(total);
    order
}

struct PerSize {
    loss: Loss,
    lpips: Option<Lpips>,
    rgb: Buffer,
    mask: Buffer,
    cot: Cotangents,
}

pub struct AvatarTrainer {
    dev: Device,
    pub avatar: Avatar,
    gpu: GpuAvatar,
    adam: Adam,
    renderer: Renderer,
    grads: GpuGradients,
    v_transforms: Buffer,
    settings: RenderSettings,
    sizes: HashMap<(u32, u32), PerSize>,
    deterministic: bool,
    learn: Learnables,
    cfg: TrainConfig,
    lpips: Option<LpipsWeights>,
}

impl AvatarTrainer {
    /// Starts from `learn` (an avatar's current or initial learnables) for `total_steps`.
    /// With `lpips` (VGG weights), LPIPS-VGG joins the image loss at `cfg.lpips_weight`.
    pub fn new(dev: &Device, avatar: Avatar, learn: Learnables, cfg: &TrainConfig, total_steps: u32, lpips: Option<LpipsWeights>) -> Result<AvatarTrainer> {
        let n = avatar.n;
        let mut adam = Adam::new(
            dev,
            vec![
                (GroupConfig::new("mean_offsets", cfg.lr_mean_offsets), learn.mean_offsets.clone()),
                (GroupConfig::new("log_scales", cfg.lr_log_scales), learn.log_scales.clone()),
                (GroupConfig::new("color_logits", cfg.lr_colors), learn.color_logits.clone()),
            ],
        )?;
        adam.schedule = Some(Schedule { total_steps: total_steps.max(1), at_fraction: 0.75, factor: 0.1 });
        let gpu = GpuAvatar::upload(dev, &avatar)?;
        let mut settings = RenderSettings::persona(3);
        settings.background = vec![1.0; 3];
        Ok(AvatarTrainer {
            dev: dev.clone(),
            grads: GpuGradients::new(dev, n as u32, 3)?,
            v_transforms: Buffer::new(dev, "train.v_transforms", (crate::body::NUM_JOINTS * 12 * 4) as u64)?,
            renderer: Renderer::new(dev)?,
            avatar,
            gpu,
            adam,
            settings,
            sizes: HashMap::new(),
            deterministic: cfg.deterministic,
            learn,
            cfg: cfg.clone(),
            lpips,
        })
    }

    pub fn steps(&self) -> u32 {
        self.adam.steps()
    }

    fn per_size(&mut self, w: u32, h: u32) -> Result<()> {
        if !self.sizes.contains_key(&(w, h)) {
            let dev = &self.dev;
            let px = (w * h) as u64;
            let rgb = Buffer::new(dev, "train.target_rgb", px * 12)?;
            let mask = Buffer::new(dev, "train.target_mask", px * 4)?;
            let rgb_term = |kind, weight| LossTerm { kind, channels: Channels::Features { first: 0, count: 3 }, target: rgb.clone(), weight };
            let iw = self.cfg.image_weight;
            let loss = Loss::new(
                dev,
                w,
                h,
                vec![
                    rgb_term(LossKind::L1 { weight: None, mask: None }, 0.8 * iw),
                    rgb_term(LossKind::Ssim, 0.2 * iw),
                    LossTerm { kind: LossKind::L1 { weight: None, mask: None }, channels: Channels::Alpha, target: mask.clone(), weight: self.cfg.mask_weight },
                    rgb_term(LossKind::L2 { weight: None, mask: None }, 0.0),
                ],
            )?;
            let lpips = match &self.lpips {
                Some(wt) if self.cfg.lpips_weight != 0.0 && wt.net.sizes(h, w).is_some() => Some(Lpips::new(dev, wt, w, h)?),
                _ => None,
            };
            self.sizes.insert((w, h), PerSize { loss, lpips, rgb, mask, cot: Cotangents::new(dev, w, h, 3)? });
        }
        Ok(())
    }

    /// One step on one frame (its pixels `rgb` [H,W,3] and `mask` [H,W]).
    pub fn step(&mut self, frame: &FrameInfo, rgb: &[f32], mask: &[f32], timed: bool) -> Result<(TrainStep, StageTimes)> {
        let (w, h) = (frame.width, frame.height);
        let cam = render_camera(&frame.camera);
        let transforms = self.avatar.frame_transforms(&frame.smplx.pose.full_pose, frame.smplx.pose.transl);
        {
            self.per_size(w, h)?;
            let ps = &self.sizes[&(w, h)];
            ps.rgb.write(&self.dev, 0, bytemuck::cast_slice(rgb))?;
            ps.mask.write(&self.dev, 0, bytemuck::cast_slice(mask))?;
        }
        let n = self.gpu.n as u64;
        let times = loop {
            let ps = &self.sizes[&(w, h)];
            let (gpu, a) = (&self.gpu, &self.adam);
            let mut rec = if timed { self.dev.recorder()?.with_timestamps()? } else { self.dev.recorder()? };
            rec.stage("activate");
            gpu.record_transforms(&mut rec, &transforms);
            rec.copy(&a.group("mean_offsets").param, 0, &gpu.offsets, 0, n * 12);
            for (group, out, mode, len) in [("log_scales", &gpu.posed.sigmas, EXP, n), ("color_logits", &gpu.posed.features, SIGMOID, 3 * n)] {
                rec.dispatch(&ActivateFwdPush { raw: a.group(group).param.gpu(), out_: out.gpu(), n: len as u32, mode }, len)?;
            }
            gpu.record_skin(&mut rec)?;
            let mut fwd = self.renderer.record_frame(&mut rec, &gpu.posed, &cam, &self.settings)?;
            ps.loss.record(&mut rec, &fwd, &ps.cot)?;
            if let Some(lp) = &ps.lpips {
                let view = ImageView { stride: 3, offset: 0, channels: 3, pixels: w * h };
                lp.record(&mut rec, &fwd.features, view, &ps.rgb, Some((&ps.cot.features, self.cfg.lpips_weight * self.cfg.image_weight)))?;
            }
            self.renderer.record_backward(&mut rec, &fwd, &gpu.posed, &ps.cot, &mut self.grads, self.deterministic)?;
            gpu.record_skin_bwd(&mut rec, &self.grads.means, &a.group("mean_offsets").grad, &self.v_transforms)?;
            rec.stage("activate_bwd");
            for (group, act, v_act, mode, len) in [("log_scales", &gpu.posed.sigmas, &self.grads.sigmas, EXP, n), ("color_logits", &gpu.posed.features, &self.grads.features, SIGMOID, 3 * n)] {
                rec.dispatch(&ActivateBwdPush { activated: act.gpu(), v_out: v_act.gpu(), v_raw: a.group(group).grad.gpu(), n: len as u32, mode }, len)?;
            }
            self.adam.record_step(&mut rec, Some(&fwd.isect_state))?;
            let times = rec.submit()?;
            if self.renderer.finish(&mut fwd, times.clone())? {
                break times;
            }
        };
        self.adam.finish_step();
        self.adam.check()?;
        let ps = &self.sizes[&(w, h)];
        let v = ps.loss.values()?;
        if let Some(bad) = v.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite { tensor: format!("loss term {bad}"), count: 1, step: self.adam.steps() });
        }
        let lpips = match &ps.lpips {
            Some(lp) => (self.cfg.lpips_weight * self.cfg.image_weight) as f64 * lp.value()? as f64,
            None => 0.0,
        };
        Ok((TrainStep { step: self.adam.steps(), loss: ps.loss.total()? + lpips, psnr: psnr(v[MSE_TERM] as f64) }, times))
    }

    /// Writes the optimiser's state (values, moments, step) to `path` atomically, for `resume`.
    pub fn save_state(&self, path: &std::path::Path, total_steps: u32) -> Result<()> {
        let mut st = crate::io::safetensors::SafeTensors::default();
        for (name, p, m, v) in self.adam.state()? {
            for (suffix, x) in [("param", p), ("m", m), ("v", v)] {
                st.insert(&format!("{name}.{suffix}"), &[x.len()], x);
            }
        }
        st.metadata.insert("format".into(), "persona-train-state".into());
        st.metadata.insert("step".into(), self.adam.steps().to_string());
        st.metadata.insert("total_steps".into(), total_steps.to_string());
        st.metadata.insert("seed".into(), self.cfg.seed.to_string());
        st.write(path)
    }

    /// Continues from `save_state`'s file; returns the steps already taken. The checkpoint
    /// must come from a run with the same step count and seed (the frame order depends on
    /// both).
    pub fn resume(&mut self, path: &std::path::Path, total_steps: u32) -> Result<u32> {
        let file = path.display().to_string();
        let st = crate::io::safetensors::SafeTensors::read(path)?;
        let meta = |k: &str| st.metadata.get(k).cloned().ok_or_else(|| Error::input(&file, format!("__metadata__.{k}"), "missing"));
        if meta("format")? != "persona-train-state" {
            return Err(Error::input(&file, "__metadata__.format", "expected persona-train-state"));
        }
        for (k, want) in [("total_steps", total_steps.to_string()), ("seed", self.cfg.seed.to_string())] {
            let got = meta(k)?;
            if got != want {
                return Err(Error::input(&file, format!("__metadata__.{k}"), format!("the checkpoint's run had {got}, this one {want}: resume with the same settings")));
            }
        }
        let step: u32 = meta("step")?.parse().map_err(|_| Error::input(&file, "__metadata__.step", "expected a step count"))?;
        let mut state = Vec::new();
        for g in self.adam.groups() {
            let name = &g.config.name;
            let get = |s: &str| st.get(&file, &format!("{name}.{s}"), &[g.n as usize]).map(|x| x.to_vec());
            state.push((name.clone(), get("param")?, get("m")?, get("v")?));
        }
        self.adam.restore(step, &state)?;
        Ok(step)
    }

    /// The learnables now (the network and the other tensors as they started).
    pub fn learnables(&self) -> Result<Learnables> {
        let mut l = self.learn.clone();
        let n = self.avatar.n;
        l.mean_offsets = self.adam.group("mean_offsets").param.read_vec(&self.dev, 3 * n)?;
        l.log_scales = self.adam.group("log_scales").param.read_vec(&self.dev, n)?;
        l.color_logits = self.adam.group("color_logits").param.read_vec(&self.dev, 3 * n)?;
        Ok(l)
    }
}
