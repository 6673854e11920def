//! The pose-driven deformation network on the GPU, fast path: the first layer splits into a
//! triplane half computed once per avatar (`deform_triplane`) and a pose half that depends only
//! on the dominant joint, 22 vectors a frame (`deform_pose`); the rest runs fused per Gaussian
//! with weights in uniform buffers (`deform_mlp`). The backward runs in batches of
//! Gaussians: `deform_bwd_chain` takes each through the network and back and keeps per-layer
//! rows, `deform_bwd_reduce` and `deform_bwd_sum` turn them into the weight gradients (outer
//! products summed in chunks, in a fixed order), `deform_bwd_pose` the first layer's pose half,
//! `deform_bwd_triplane` the triplane's gradient (the only atomics), all in `deform_bwd.rs`;
//! `record_backward_plain` keeps the first, plain kernel (every parameter by atomics) as a
//! reference.
use crate::device::{Buffer, Device, Recorder};
use crate::{Error, Result};
use persona_kernels::net::{DeformNet, GROUPS, POSE_JOINTS};
use persona_kernels::consts::{deform_mlp::MISC_VEC4, MAX_HIDDEN as DEFORM_MAX_HIDDEN, MAX_LAYERS as DEFORM_MAX_LAYERS};
use persona_kernels::{DeformMlpPush, DeformMlpSpec, DeformPosePush, DeformTriplanePush};
pub use super::deform_bwd::{DeformGradsHost, GpuDeformGrads, BWD_BATCH};

/// A network's parameters on the GPU.
pub struct GpuDeformNet {
    pub channels: u32,
    pub res: u32,
    pub hidden: u32,
    pub layers: u32,
    pub triplane: Buffer,
    pub w0: Buffer,
    pub b0: Buffer,
    /// Hidden layers 1.. as 64 KiB uniform buffers (unused ones zero).
    pub hidden_w: Vec<Buffer>,
    /// GroupNorm parameters, hidden biases, the output layer (`deform_mlp`'s `Misc`).
    pub misc: Buffer,
    /// Every parameter but the triplane, packed in `deform_bwd`'s order (`pack_params`).
    pub params: Buffer,
    /// [22,21] u32
    pub ring: Buffer,
    /// [21,6] f32, written per frame
    pub pose6d: Buffer,
    /// [22,H] f32
    pub h_pose: Buffer,
}

pub(super) const UBO_BYTES: u64 = 65536;

/// `deform_bwd`'s order: W0 b0, (W_l b_l) for the hidden layers, W_out b_out, then (gamma_l
/// beta_l) for every hidden layer.
pub fn pack_params(net: &DeformNet) -> Vec<f32> {
    let mut out = Vec::new();
    for (w, b) in &net.layers {
        out.extend(w.iter().chain(b).map(|&x| x as f32));
    }
    for (g, b) in &net.norms {
        out.extend(g.iter().chain(b).map(|&x| x as f32));
    }
    out
}


/// `deform_mlp`'s `Misc` block: per hidden layer gamma, beta, bias (layer 0's bias is in the
/// pose half), then the output weights and bias (padded to a vec4).
pub fn pack_misc(net: &DeformNet) -> Vec<f32> {
    let l = net.norms.len();
    let h = net.layers[0].1.len();
    let mut out = Vec::new();
    for (i, (g, b)) in net.norms.iter().enumerate() {
        out.extend(g.iter().map(|&x| x as f32));
        out.extend(b.iter().map(|&x| x as f32));
        if i == 0 {
            out.extend(std::iter::repeat_n(0.0, h));
        } else {
            out.extend(net.layers[i].1.iter().map(|&x| x as f32));
        }
    }
    let (w, b) = &net.layers[l];
    out.extend(w.iter().map(|&x| x as f32));
    out.extend(b.iter().map(|&x| x as f32));
    out.push(0.0);
    out.resize((MISC_VEC4 * 4) as usize, 0.0);
    out
}

impl GpuDeformNet {
    pub fn upload(dev: &Device, net: &DeformNet, ring: &[[u8; POSE_JOINTS]]) -> Result<GpuDeformNet> {
        let hidden = net.layers[0].1.len();
        let layers = net.norms.len();
        let input = 3 * net.channels + 6 * POSE_JOINTS;
        let shapes_ok = layers >= 1
            && net.layers.len() == layers + 1
            && hidden.is_multiple_of(4 * GROUPS)
            && hidden as u32 <= DEFORM_MAX_HIDDEN
            && layers as u32 <= DEFORM_MAX_LAYERS
            && net.layers[0].0.len() == hidden * input
            && net.layers[1..layers].iter().all(|(w, b)| w.len() == hidden * hidden && b.len() == hidden)
            && net.layers[layers].0.len() == 3 * hidden
            && net.layers[layers].1.len() == 3;
        if net.channels == 0 || net.channels > 32 {
            return Err(Error::Invalid(format!("deformation network: {} triplane channels; 1 to 32", net.channels)));
        }
        if !shapes_ok {
            return Err(Error::Invalid(format!(
                "deformation network: 1 to {DEFORM_MAX_LAYERS} hidden layers, all {hidden} wide (a multiple of {}: {GROUPS} GroupNorm groups of 4-wide vectors, at most {DEFORM_MAX_HIDDEN}), input {input}, output 3",
                4 * GROUPS
            )));
        }
        let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        let ring_u32: Vec<u32> = ring.iter().flatten().map(|&x| x as u32).collect();
        Ok(GpuDeformNet {
            channels: net.channels as u32,
            res: net.res as u32,
            hidden: hidden as u32,
            layers: layers as u32,
            triplane: Buffer::from_slice(dev, "deform.triplane", &f32s(&net.triplane))?,
            w0: Buffer::from_slice(dev, "deform.w0", &f32s(&net.layers[0].0))?,
            b0: Buffer::from_slice(dev, "deform.b0", &f32s(&net.layers[0].1))?,
            hidden_w: (1..=3)
                .map(|l| {
                    let mut w = if l < layers { f32s(&net.layers[l].0) } else { Vec::new() };
                    w.resize((UBO_BYTES / 4) as usize, 0.0);
                    Buffer::from_slice(dev, &format!("deform.w{l}"), &w)
                })
                .collect::<Result<_>>()?,
            misc: Buffer::from_slice(dev, "deform.misc", &pack_misc(net))?,
            params: Buffer::from_slice(dev, "deform.params", &pack_params(net))?,
            ring: Buffer::from_slice(dev, "deform.ring", &ring_u32)?,
            pose6d: Buffer::new(dev, "deform.pose6d", (6 * POSE_JOINTS * 4) as u64)?,
            h_pose: Buffer::new(dev, "deform.h_pose", 22 * hidden as u64 * 4)?,
        })
    }

    /// Records copies from `params` (the packed parameters, `deform_bwd`'s order) into the fast
    /// path's buffers (`w0`, `b0`, the hidden layers' uniform buffers, `misc`): after an
    /// optimiser stepped `params`, the forward sees the new values.
    pub fn record_sync_from_params(&self, rec: &mut Recorder) {
        let (h, l) = (self.hidden as u64, self.layers as u64);
        let input = 3 * self.channels as u64 + 6 * POSE_JOINTS as u64;
        let mut at = 0u64;
        let mut layer_at = Vec::new();
        for i in 0..=l {
            let (rows, fan) = if i == l { (3, h) } else { (h, if i == 0 { input } else { h }) };
            layer_at.push((at, rows * fan, rows));
            at += rows * fan + rows;
        }
        let norms_at = at;
        let f = 4u64;
        let (w0_at, w0_len, _) = layer_at[0];
        rec.copy(&self.params, w0_at * f, &self.w0, 0, w0_len * f);
        rec.copy(&self.params, (w0_at + w0_len) * f, &self.b0, 0, h * f);
        for i in 1..l {
            let (w_at, w_len, rows) = layer_at[i as usize];
            rec.copy(&self.params, w_at * f, &self.hidden_w[i as usize - 1], 0, w_len * f);
            // The hidden biases live in `misc` after each layer's gamma and beta.
            rec.copy(&self.params, (w_at + w_len) * f, &self.misc, (3 * h * i + 2 * h) * f, rows * f);
        }
        for i in 0..l {
            // gamma_i, beta_i are adjacent in both layouts.
            rec.copy(&self.params, (norms_at + 2 * h * i) * f, &self.misc, 3 * h * i * f, 2 * h * f);
        }
        let (out_at, out_len, _) = layer_at[l as usize];
        rec.copy(&self.params, out_at * f, &self.misc, 3 * h * l * f, (out_len + 3) * f);
    }

    /// Records the pose-independent half of the first layer for `n` points [N,3] into `h_tri` [N,H].
    pub fn record_triplane(&self, rec: &mut Recorder, points: &Buffer, h_tri: &Buffer, n: u32) -> Result<()> {
        rec.stage("deform_triplane");
        let push = DeformTriplanePush {
            triplane: self.triplane.gpu(),
            points: points.gpu(),
            w0: self.w0.gpu(),
            h_tri: h_tri.gpu(),
            n,
            channels: self.channels,
            res: self.res,
            hidden: self.hidden,
        };
        rec.dispatch(&push, n as u64)
    }

    /// Records the upload of the frame's 6D pose ([21,6]) into the command stream.
    pub fn record_pose(&self, rec: &mut Recorder, pose6d: &[f64]) {
        let v: Vec<f32> = pose6d.iter().map(|&x| x as f32).collect();
        rec.update(&self.pose6d, 0, bytemuck::cast_slice(&v));
    }

    /// Writes the frame's 6D pose ([21,6], host to GPU before recording).
    pub fn set_pose(&self, dev: &Device, pose6d: &[f64]) -> Result<()> {
        let v: Vec<f32> = pose6d.iter().map(|&x| x as f32).collect();
        self.pose6d.write(dev, 0, bytemuck::cast_slice(&v))
    }

    /// Records the per-frame network: offsets [N,3] from `h_tri` and the dominant joints [N] u32.
    pub fn record_frame(&self, rec: &mut Recorder, h_tri: &Buffer, dominant: &Buffer, offsets: &Buffer, n: u32) -> Result<()> {
        rec.stage("deform_mlp");
        self.record_pose_half(rec)?;
        let mlp = DeformMlpPush { h_tri: h_tri.gpu(), h_pose: self.h_pose.gpu(), dominant: dominant.gpu(), offsets: offsets.gpu(), n, _pad: 0 };
        let w = &self.hidden_w;
        let uniforms = [(&w[0], 0, UBO_BYTES), (&w[1], 0, UBO_BYTES), (&w[2], 0, UBO_BYTES), (&self.misc, 0, MISC_VEC4 as u64 * 16)];
        rec.dispatch_uniform(&mlp, &DeformMlpSpec { hidden: self.hidden, layers: self.layers }, &uniforms, n)
    }

    /// Records the first layer's pose half for the frame's pose (`deform_pose`: h_pose).
    pub(super) fn record_pose_half(&self, rec: &mut Recorder) -> Result<()> {
        let pose = DeformPosePush {
            w0: self.w0.gpu(),
            b0: self.b0.gpu(),
            pose6d: self.pose6d.gpu(),
            ring: self.ring.gpu(),
            h_pose: self.h_pose.gpu(),
            channels: self.channels,
            hidden: self.hidden,
        };
        rec.dispatch(&pose, 22 * self.hidden as u64)
    }

    /// Floating-point operations of one frame for `n` Gaussians (multiply-adds count 2).
    pub fn frame_flops(&self, n: u64) -> f64 {
        let h = self.hidden as f64;
        let per = (self.layers as f64 - 1.0) * 2.0 * h * h + 2.0 * 3.0 * h + 10.0 * h * self.layers as f64 + h;
        per * n as f64 + 22.0 * h * 2.0 * 126.0
    }
}
