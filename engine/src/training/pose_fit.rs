//! Refitting one frame's SMPL-X pose with the avatar frozen, as the release does for each test
//! frame before scoring it. One iteration is one recording and one fence: the player's frame
//! (network, expression, skinning, render), the training image and mask losses (0.8 L1 + 0.2
//! (1 - SSIM), mask L1), the render's backward, `lbs_bwd_transforms`; then, on the CPU, the
//! forward-kinematics backward (`body::pose`) and an Adam step on the frame's 6D rotations and
//! translation.
use crate::animation::player::Player;
use crate::animation::MotionFrame;
use crate::body::pose::{PoseOptimizer, PoseParams};
use crate::device::Buffer;
use crate::passes::loss::{image_and_mask_terms, Loss};
use crate::passes::render_bwd::{Cotangents, GpuGradients};
use crate::scene::Camera;
use crate::{Device, Error, Result};
use std::collections::HashMap;

/// How a pose is refitted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseFitConfig {
    pub steps: u32,
    /// Adam's rate for the body, root, face joints and translation; hands use a tenth.
    pub lr: f64,
}

impl Default for PoseFitConfig {
    fn default() -> Self {
        PoseFitConfig { steps: 60, lr: 2e-3 }
    }
}

/// What a fit did: the pose it ended with and the loss before and after.
#[derive(Clone, Debug)]
pub struct PoseFit {
    pub frame: MotionFrame,
    pub loss_before: f64,
    pub loss_after: f64,
}

struct PerSize {
    loss: Loss,
    rgb: Buffer,
    mask: Buffer,
    cot: Cotangents,
}

pub struct PoseFitter {
    dev: Device,
    sizes: HashMap<(u32, u32), PerSize>,
    grads: GpuGradients,
    v_transforms: Buffer,
    pub config: PoseFitConfig,
}

impl PoseFitter {
    /// A fitter for a player's avatar of `n` Gaussians.
    pub fn new(dev: &Device, n: u32, config: PoseFitConfig) -> Result<PoseFitter> {
        Ok(PoseFitter {
            dev: dev.clone(),
            sizes: HashMap::new(),
            grads: GpuGradients::new(dev, n, 3)?,
            v_transforms: Buffer::new(dev, "pose_fit.v_transforms", (crate::body::NUM_JOINTS * 12 * 4) as u64)?,
            config,
        })
    }

    /// Fits `frame`'s pose so that `player`'s render through `cam` matches `rgb` [H,W,3] and
    /// `mask` [H,W] (the camera's size). The best pose seen is returned.
    pub fn fit(&mut self, player: &mut Player, frame: &MotionFrame, cam: &Camera, rgb: &[f32], mask: &[f32]) -> Result<PoseFit> {
        let (w, h) = (cam.width, cam.height);
        let px = (w * h) as usize;
        if rgb.len() != 3 * px || mask.len() != px {
            return Err(Error::Invalid(format!("pose fit: a {w}x{h} camera with {} colour and {} mask values", rgb.len(), mask.len())));
        }
        if !self.sizes.contains_key(&(w, h)) {
            let dev = &self.dev;
            let rgb_t = Buffer::new(dev, "pose_fit.rgb", px as u64 * 12)?;
            let mask_t = Buffer::new(dev, "pose_fit.mask", px as u64 * 4)?;
            let terms = image_and_mask_terms(&rgb_t, &mask_t, 1.0, 1.0, None);
            self.sizes.insert((w, h), PerSize { loss: Loss::new(dev, w, h, terms)?, rgb: rgb_t, mask: mask_t, cot: Cotangents::new(dev, w, h, 3)? });
        }
        let ps = &self.sizes[&(w, h)];
        ps.rgb.write(&self.dev, 0, bytemuck::cast_slice(rgb))?;
        ps.mask.write(&self.dev, 0, bytemuck::cast_slice(mask))?;
        let cfg = self.config;
        let mut opt = PoseOptimizer::new(PoseParams::from_frame(frame), cfg.lr, cfg.lr * 0.1);
        let mut best: Option<(f64, MotionFrame)> = None;
        let mut first = None;
        // One more evaluation than steps: the last pose is scored too.
        for it in 0..=cfg.steps {
            let current = opt.pose.to_frame(frame);
            let last = it == cfg.steps;
            loop {
                let mut rec = self.dev.recorder()?;
                let (mut fwd, _) = player.record_frame(&mut rec, &current, cam)?;
                ps.loss.record(&mut rec, &fwd, &ps.cot)?;
                if !last {
                    player.renderer.record_backward(&mut rec, &fwd, &player.gpu.posed, &ps.cot, &mut self.grads, true)?;
                    player.gpu.record_transforms_bwd(&mut rec, &self.grads.means, &player.gpu.offsets, &self.v_transforms)?;
                }
                let times = rec.submit()?;
                if player.renderer.finish(&mut fwd, times)? {
                    break;
                }
            }
            let loss = ps.loss.total()?;
            if !loss.is_finite() {
                return Err(Error::NonFinite { tensor: "pose fit loss".into(), count: 1, step: it });
            }
            first.get_or_insert(loss);
            if best.as_ref().is_none_or(|(b, _)| loss < *b) {
                best = Some((loss, current.clone()));
            }
            if last {
                break;
            }
            let v: Vec<f32> = self.v_transforms.read_vec(&self.dev, crate::body::NUM_JOINTS * 12)?;
            let v: Vec<f64> = v.iter().map(|&x| x as f64).collect();
            let g = opt.pose.backward(&player.avatar, &v);
            if let Some(i) = g.iter().position(|x| !x.is_finite()) {
                return Err(Error::NonFinite { tensor: format!("pose gradient value {i}"), count: 1, step: it });
            }
            opt.step(&g, 1.0);
        }
        let (loss_after, frame) = best.expect("at least one evaluation");
        Ok(PoseFit { frame, loss_before: first.unwrap_or(loss_after), loss_after })
    }
}
