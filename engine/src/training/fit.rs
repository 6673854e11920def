//! Fitting isotropic Gaussians to an image: raw parameters (means, log-sigmas, opacity and
//! colour logits) in Adam groups, activated each step, rendered, scored by 0.8 L1 + 0.2
//! (1 - SSIM), differentiated and stepped, all on the GPU.
use super::adam::{Adam, GroupConfig, Schedule};
use crate::device::{Buffer, Device, Recorder, StageTimes};
use crate::passes::loss::{Channels, Loss, LossKind, LossTerm};
use crate::passes::render::{GpuGaussians, Renderer};
use crate::passes::render_bwd::{Cotangents, GpuGradients};
use crate::scene::{Camera, Gaussians, RenderSettings};
use crate::math::Rng;
use crate::{Error, Result};
use crate::passes::{record_activate, record_activate_bwd};

/// How to fit.
#[derive(Clone, Debug)]
pub struct FitConfig {
    pub gaussians: usize,
    pub steps: u32,
    pub seed: u64,
    /// Bitwise-reproducible gradients (slower).
    pub deterministic: bool,
    /// Learning rate of the means, in pixels per step.
    pub lr_means_px: f64,
    pub lr_log_sigmas: f64,
    pub lr_opacities: f64,
    pub lr_colors: f64,
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig { gaussians: 2000, steps: 300, seed: 1, deterministic: false, lr_means_px: 0.3, lr_log_sigmas: 0.02, lr_opacities: 0.05, lr_colors: 0.02 }
    }
}

/// One step's outcome.
#[derive(Clone, Copy, Debug)]
pub struct StepReport {
    pub step: u32,
    pub loss: f64,
    /// PSNR of the render this step evaluated (before its update), dB.
    pub psnr: f64,
}

/// The loss term that holds the MSE of the render (for PSNR).
const MSE_TERM: usize = 2;
const EXP: u32 = 0;
const SIGMOID: u32 = 1;

pub struct Fitter {
    dev: Device,
    pub camera: Camera,
    pub settings: RenderSettings,
    adam: Adam,
    act: GpuGaussians,
    renderer: Renderer,
    grads: GpuGradients,
    cot: Cotangents,
    loss: Loss,
    deterministic: bool,
}

fn logit(p: f64) -> f32 {
    let p = p.clamp(0.02, 0.98);
    (p / (1.0 - p)).ln() as f32
}

impl Fitter {
    /// Starts a fit of `target` ([H,W,3] RGB in [0, 1]).
    pub fn new(dev: &Device, target: &[f32], width: u32, height: u32, cfg: &FitConfig) -> Result<Fitter> {
        // Colours are read from the target below, so its size is checked first.
        if target.len() != (width * height * 3) as usize {
            return Err(Error::Invalid(format!("target has {} values for {width}x{height} RGB", target.len())));
        }
        if cfg.gaussians == 0 || cfg.steps == 0 {
            return Err(Error::Invalid("a fit needs at least one Gaussian and one step".into()));
        }
        crate::passes::render::check_gaussians(dev, cfg.gaussians, 3)?;
        let camera = Camera::fit(width, height);
        // Gaussians spread over the image at depth about 2, coloured from the target.
        let mut rng = Rng::new(cfg.seed);
        let mut rnd = move || rng.f64();
        let n = cfg.gaussians;
        let f = camera.fx;
        let spacing_px = ((width * height) as f64 / n as f64).sqrt();
        let mut g = Gaussians { channels: 3, ..Default::default() };
        for _ in 0..n {
            let (u, v) = (rnd() * width as f64, rnd() * height as f64);
            let z = 2.0 + 0.2 * (rnd() - 0.5);
            g.means.extend([((u - camera.cx) / f * z) as f32, ((v - camera.cy) / f * z) as f32, z as f32]);
            g.sigmas.push((0.6 * spacing_px * z / f) as f32);
            g.opacities.push(0.5);
            let p = (v as u32).min(height - 1) * width + (u as u32).min(width - 1);
            g.features.extend((0..3).map(|c| target[p as usize * 3 + c]));
        }
        let settings = RenderSettings { filter2d: 0.1, compensation: true, filter3d: 0.0, background: vec![0.0; 3] };
        Self::from_scene(dev, &g, camera, settings, target, cfg)
    }

    /// Starts a fit of `target` from given Gaussians (RGB features in [0, 1]) and camera.
    pub fn from_scene(dev: &Device, g: &Gaussians, camera: Camera, settings: RenderSettings, target: &[f32], cfg: &FitConfig) -> Result<Fitter> {
        let (width, height) = (camera.width, camera.height);
        if target.len() != (width * height * 3) as usize || g.channels != 3 {
            return Err(Error::Invalid(format!("target has {} values for {width}x{height} RGB", target.len())));
        }
        if let Some(v) = target.iter().find(|v| !v.is_finite()) {
            return Err(Error::Invalid(format!("target has a non-finite value {v}")));
        }
        let n = g.len();
        let means = g.means.clone();
        let log_sigmas: Vec<f32> = g.sigmas.iter().map(|s| s.ln()).collect();
        let opacity_logits: Vec<f32> = g.opacities.iter().map(|&o| logit(o as f64)).collect();
        let color_logits: Vec<f32> = g.features.iter().map(|&c| logit(c as f64)).collect();
        let f = camera.fx;
        let r = &camera.rot;
        let z_cam = |m: &[f32]| r[2][0] * m[0] as f64 + r[2][1] * m[1] as f64 + r[2][2] * m[2] as f64 + camera.trans[2];
        let z_mid = if n > 0 { g.means.chunks(3).map(z_cam).sum::<f64>() / n as f64 } else { 1.0 };
        // One pixel at the Gaussians' typical depth, in world units.
        let px_world = z_mid.abs().max(1e-3) / f;
        let mut adam = Adam::new(
            dev,
            vec![
                (GroupConfig::new("means", cfg.lr_means_px * px_world), means),
                (GroupConfig::new("log_sigmas", cfg.lr_log_sigmas), log_sigmas),
                (GroupConfig::new("opacity_logits", cfg.lr_opacities), opacity_logits),
                (GroupConfig::new("color_logits", cfg.lr_colors), color_logits),
            ],
        )?;
        adam.schedule = Some(Schedule { total_steps: cfg.steps, at_fraction: 0.75, factor: 0.1 });
        let act = GpuGaussians {
            n: n as u32,
            channels: 3,
            means: Buffer::new(dev, "fit.means", n as u64 * 12)?,
            sigmas: Buffer::new(dev, "fit.sigmas", n as u64 * 4)?,
            opacities: Buffer::new(dev, "fit.opacities", n as u64 * 4)?,
            features: Buffer::new(dev, "fit.colors", n as u64 * 12)?,
        };
        let target_buf = Buffer::from_slice(dev, "fit.target", target)?;
        let loss = Loss::new(
            dev,
            width,
            height,
            vec![
                LossTerm { kind: LossKind::L1 { weight: None, mask: None }, channels: Channels::Features { first: 0, count: 3 }, target: target_buf.clone(), weight: 0.8 },
                LossTerm { kind: LossKind::Ssim { weight: None }, channels: Channels::Features { first: 0, count: 3 }, target: target_buf.clone(), weight: 0.2 },
                // Weight 0: no gradient, only the MSE the PSNR is computed from, on the GPU.
                LossTerm { kind: LossKind::L2 { weight: None, mask: None }, channels: Channels::Features { first: 0, count: 3 }, target: target_buf.clone(), weight: 0.0 },
            ],
        )?;
        Ok(Fitter {
            dev: dev.clone(),
            camera,
            settings,
            grads: GpuGradients::new(dev, n as u32, 3)?,
            cot: Cotangents::new(dev, width, height, 3)?,
            renderer: Renderer::new(dev)?,
            adam,
            act,
            loss,
            deterministic: cfg.deterministic,
        })
    }

    fn activate(&self, rec: &mut Recorder) -> Result<()> {
        let a = &self.adam;
        let n = self.act.n as u64;
        rec.copy(&a.group("means").param, 0, &self.act.means, 0, n * 12);
        for (group, out, mode, len) in [("log_sigmas", &self.act.sigmas, EXP, n), ("opacity_logits", &self.act.opacities, SIGMOID, n), ("color_logits", &self.act.features, SIGMOID, 3 * n)] {
            record_activate(rec, &a.group(group).param, out, len, mode)?;
        }
        Ok(())
    }

    /// One optimisation step.
    pub fn step(&mut self) -> Result<StepReport> {
        Ok(self.step_timed(false)?.0)
    }

    /// One step, with GPU time per stage when `timed` (activation, the render's stages, loss,
    /// backward stages, Adam). The whole step is one recording and one fence; the loss, the
    /// PSNR, the overflow flag and the non-finite counts are read after it. When the frame's
    /// intersections overflowed, Adam's guard voided the update and the step runs again with
    /// grown buffers.
    pub fn step_timed(&mut self, timed: bool) -> Result<(StepReport, StageTimes)> {
        let times = loop {
            let mut rec = if timed { self.dev.recorder()?.with_timestamps()? } else { self.dev.recorder()? };
            rec.stage("activate");
            self.activate(&mut rec)?;
            let mut fwd = self.renderer.record_frame(&mut rec, &self.act, &self.camera, &self.settings)?;
            self.loss.record(&mut rec, &fwd, &self.cot)?;
            self.renderer.record_backward(&mut rec, &fwd, &self.act, &self.cot, &mut self.grads, self.deterministic)?;
            rec.stage("activate_bwd");
            let n = self.act.n as u64;
            let a = &self.adam;
            rec.copy(&self.grads.means, 0, &a.group("means").grad, 0, n * 12);
            for (group, act, v_act, mode, len) in [
                ("log_sigmas", &self.act.sigmas, &self.grads.sigmas, EXP, n),
                ("opacity_logits", &self.act.opacities, &self.grads.opacities, SIGMOID, n),
                ("color_logits", &self.act.features, &self.grads.features, SIGMOID, 3 * n),
            ] {
                record_activate_bwd(&mut rec, act, v_act, &a.group(group).grad, len, mode)?;
            }
            self.adam.record_step(&mut rec, Some(&fwd.isect_state))?;
            let times = rec.submit()?;
            if self.renderer.finish(&mut fwd, times.clone())? {
                break times;
            }
        };
        self.adam.finish_step();
        self.adam.check()?;
        let mse = self.loss.values()?[MSE_TERM] as f64;
        Ok((StepReport { step: self.adam.steps(), loss: self.loss.total()?, psnr: psnr(mse) }, times))
    }

    /// The current Gaussians (activated) and the image they render now.
    pub fn result(&mut self) -> Result<(Gaussians, Vec<f32>)> {
        let mut rec = self.dev.recorder()?;
        self.activate(&mut rec)?;
        rec.submit()?;
        let fwd = self.renderer.render(&self.act, &self.camera, &self.settings, false)?;
        let n = self.act.n as usize;
        let g = Gaussians {
            means: self.act.means.read_vec(&self.dev, 3 * n)?,
            sigmas: self.act.sigmas.read_vec(&self.dev, n)?,
            opacities: self.act.opacities.read_vec(&self.dev, n)?,
            features: self.act.features.read_vec(&self.dev, 3 * n)?,
            channels: 3,
        };
        Ok((g, fwd.images()?.features))
    }
}

/// PSNR in dB of a mean squared error on [0, 1] values.
pub fn psnr(mse: f64) -> f64 {
    if mse <= 0.0 { f64::INFINITY } else { -10.0 * mse.log10() }
}
