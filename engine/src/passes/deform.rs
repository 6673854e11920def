//! The pose-driven deformation network on the GPU, fast path: the first layer splits into a
//! triplane half computed once per avatar (`deform_triplane`) and a pose half that depends only
//! on the dominant joint, 22 vectors a frame (`deform_pose`); the rest runs fused per Gaussian
//! with weights staged in shared memory (`deform_mlp`). The backward runs in batches of
//! Gaussians: `deform_bwd_chain` takes each through the network and back and keeps per-layer
//! rows, `deform_bwd_reduce` and `deform_bwd_sum` turn them into the weight gradients (outer
//! products summed in chunks, in a fixed order), `deform_bwd_pose` the first layer's pose half,
//! `deform_bwd_triplane` the triplane's gradient (the only atomics). `record_backward_plain` keeps the first, plain
//! kernel (every parameter by atomics) as a reference.
use crate::device::{Buffer, Device, Recorder};
use crate::{Error, Result};
use persona_kernels::net::{DeformNet, GROUPS, POSE_JOINTS};
use persona_kernels::consts::{self, deform_mlp::MISC_VEC4, MAX_HIDDEN as DEFORM_MAX_HIDDEN, MAX_LAYERS as DEFORM_MAX_LAYERS};
use persona_kernels::{self as k, DeformBwdChainPush, DeformBwdChainSpec, DeformBwdTriplanePush, DeformBwdPosePush, DeformBwdPush, DeformBwdReducePush, DeformBwdSumPush, DeformMlpPush, DeformMlpSpec, DeformPosePush, DeformTriplanePush, NoSpec};

/// Gaussians one backward batch takes (its rows: about 58 MB at the default network).
pub const BWD_BATCH: u32 = 8192;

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

const UBO_BYTES: u64 = 65536;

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

/// Gradients read back from `record_backward`, shaped like the network's tensors.
#[derive(Clone, Debug)]
pub struct DeformGradsHost {
    pub triplane: Vec<f32>,
    pub layers: Vec<(Vec<f32>, Vec<f32>)>,
    pub norms: Vec<(Vec<f32>, Vec<f32>)>,
    pub pose6d: Vec<f32>,
}

/// Gradient buffers of a network, and the backward's working memory for `n` Gaussians.
pub struct GpuDeformGrads {
    pub params: Buffer,
    pub triplane: Buffer,
    pub pose6d: Buffer,
    /// [min(n, BWD_BATCH), row] `deform_bwd_chain`'s rows; chunk sums; [22,H] per-joint dz_0.
    rows: Buffer,
    partial: Buffer,
    s_joint: Buffer,
    n: u32,
}

/// Where things sit in a `deform_bwd_chain` row and in the packed parameters (the shaders'
/// `*_at` functions).
#[derive(Clone, Copy)]
struct Layout {
    h: u32,
    l: u32,
    c: u32,
}

impl Layout {
    fn input(&self) -> u32 {
        3 * self.c + 6 * POSE_JOINTS as u32
    }
    fn row_len(&self) -> u32 {
        4 * self.l * self.h + 6 * self.c + 4 + self.h + 4 * self.l
    }
    fn dtri(&self) -> u32 {
        self.dout() + 4 + self.h + 4 * self.l
    }
    fn y(&self, l: u32) -> u32 {
        l * self.h
    }
    fn dz(&self, l: u32) -> u32 {
        (self.l + l) * self.h
    }
    fn d(&self, l: u32) -> u32 {
        (2 * self.l + l) * self.h
    }
    fn gx(&self, l: u32) -> u32 {
        (3 * self.l + l) * self.h
    }
    fn tri(&self) -> u32 {
        4 * self.l * self.h
    }
    fn dout(&self) -> u32 {
        self.tri() + 3 * self.c
    }
    fn w_at(&self, l: u32) -> u32 {
        if l == 0 { 0 } else { self.h * self.input() + self.h + (l - 1) * (self.h * self.h + self.h) }
    }
    fn b_at(&self, l: u32) -> u32 {
        self.w_at(l) + if l == 0 { self.h * self.input() } else if l == self.l { 3 * self.h } else { self.h * self.h }
    }
    fn gn_at(&self, l: u32) -> u32 {
        self.w_at(self.l) + 3 * self.h + 3 + 2 * l * self.h
    }
}

/// One reduction of the batch rows: A's columns [a_off, a_off + a_n) against B's (mode 0),
/// ones (1) or the dominant joint's one-hot (2), added at `dst[dst_off + r rs + c cs]`.
struct Job<'a> {
    a: (u32, u32),
    b: (u32, u32, u32),
    dst: &'a Buffer,
    at: (u32, u32, u32),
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

    /// Gradient buffers sized for this network and `n` Gaussians.
    pub fn gradients(&self, dev: &Device, n: u32) -> Result<GpuDeformGrads> {
        Ok(GpuDeformGrads {
            params: Buffer::new(dev, "deform.d_params", self.params.size())?,
            triplane: Buffer::new(dev, "deform.d_triplane", self.triplane.size())?,
            pose6d: Buffer::new(dev, "deform.d_pose6d", (6 * POSE_JOINTS * 4) as u64)?,
            rows: Buffer::new(dev, "deform.bwd_rows", n.clamp(1, BWD_BATCH) as u64 * self.layout().row_len() as u64 * 4)?,
            partial: Buffer::new(dev, "deform.bwd_partial", (BWD_BATCH.div_ceil(consts::deform_bwd_reduce::CHUNK) * self.hidden * self.hidden.max(3 * self.channels).max(22)) as u64 * 4)?,
            s_joint: Buffer::new(dev, "deform.bwd_s_joint", 22 * self.hidden as u64 * 4)?,
            n,
        })
    }

    fn layout(&self) -> Layout {
        Layout { h: self.hidden, l: self.layers, c: self.channels }
    }

    /// Records the first layer's pose half for the frame's pose (`deform_pose`: h_pose).
    fn record_pose_half(&self, rec: &mut Recorder) -> Result<()> {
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

    /// Records the backward of `sum(g_offset * offset)` for the points and dominant joints into
    /// `grads` (zeroed first), in batches of `BWD_BATCH` Gaussians; the fast path's buffers
    /// (`w0`, `b0`) must hold the parameters' values (`record_sync_from_params`).
    pub fn record_backward(&self, rec: &mut Recorder, points: &Buffer, dominant: &Buffer, g_offset: &Buffer, grads: &GpuDeformGrads, float_atomics: bool) -> Result<()> {
        rec.stage("deform_bwd");
        for b in [&grads.params, &grads.triplane, &grads.pose6d, &grads.s_joint] {
            rec.fill(b, 0);
        }
        self.record_pose_half(rec)?;
        let lay = self.layout();
        let (h, l, c) = (lay.h, lay.l, lay.c);
        let triplane_kernel = if float_atomics { &k::DEFORM_BWD_TRIPLANE } else { &k::DEFORM_BWD_TRIPLANE_CAS };
        let mut first = 0;
        while first < grads.n {
            let count = (grads.n - first).min(BWD_BATCH);
            let push = DeformBwdChainPush {
                triplane: self.triplane.gpu(),
                points: points.gpu(),
                dominant: dominant.gpu(),
                h_pose: self.h_pose.gpu(),
                w0: self.w0.gpu(),
                g_offset: g_offset.gpu(),
                rows: grads.rows.gpu(),
                first,
                count,
                channels: c,
                res: self.res,
            };
            rec.stage("deform_bwd_chain");
            let w = &self.hidden_w;
            let uniforms = [(&w[0], 0, UBO_BYTES), (&w[1], 0, UBO_BYTES), (&w[2], 0, UBO_BYTES), (&self.misc, 0, MISC_VEC4 as u64 * 16)];
            rec.dispatch_uniform(&push, &DeformBwdChainSpec { hidden: h, layers: l, tri4: (3 * c).div_ceil(4) }, &uniforms, count)?;
            let tri = DeformBwdTriplanePush {
                points: points.gpu(),
                dominant: dominant.gpu(),
                rows: grads.rows.gpu(),
                d_triplane: grads.triplane.gpu(),
                first,
                count,
                row_len: lay.row_len(),
                dtri_at: lay.dtri(),
                channels: c,
                res: self.res,
            };
            rec.stage("deform_bwd_triplane");
            rec.dispatch_kernel(triplane_kernel, &tri, &NoSpec, count as u64 * 3 * c as u64)?;
            rec.stage("deform_bwd_reduce");
            let p = &grads.params;
            let mut jobs = Vec::new();
            for i in 0..l {
                let (src, fan, stride) = if i == 0 { (lay.tri(), 3 * c, lay.input()) } else { (lay.y(i - 1), h, h) };
                jobs.push(Job { a: (lay.dz(i), h), b: (src, fan, 0), dst: p, at: (lay.w_at(i), stride, 1) });
                if i > 0 {
                    jobs.push(Job { a: (lay.dz(i), h), b: (0, 1, 1), dst: p, at: (lay.b_at(i), 1, 0) });
                }
                jobs.push(Job { a: (lay.gx(i), h), b: (0, 1, 1), dst: p, at: (lay.gn_at(i), 1, 0) });
                jobs.push(Job { a: (lay.d(i), h), b: (0, 1, 1), dst: p, at: (lay.gn_at(i) + h, 1, 0) });
            }
            jobs.push(Job { a: (lay.dz(0), h), b: (0, 22, 2), dst: &grads.s_joint, at: (0, 1, h) });
            jobs.push(Job { a: (lay.dout(), 3), b: (lay.y(l - 1), h, 0), dst: p, at: (lay.w_at(l), h, 1) });
            jobs.push(Job { a: (lay.dout(), 3), b: (0, 1, 1), dst: p, at: (lay.b_at(l), 1, 0) });
            let chunks = count.div_ceil(consts::deform_bwd_reduce::CHUNK);
            for j in &jobs {
                let red = DeformBwdReducePush {
                    rows: grads.rows.gpu(),
                    dominant: dominant.gpu(),
                    partial: grads.partial.gpu(),
                    first,
                    count,
                    row_len: lay.row_len(),
                    a_off: j.a.0,
                    a_n: j.a.1,
                    b_off: j.b.0,
                    b_n: j.b.1,
                    b_mode: j.b.2,
                };
                rec.dispatch(&red, chunks as u64 * j.a.1.div_ceil(8) as u64 * j.b.1.div_ceil(8) as u64)?;
                let sum = DeformBwdSumPush { partial: grads.partial.gpu(), out_: j.dst.gpu(), chunks, a_n: j.a.1, b_n: j.b.1, dst_off: j.at.0, rs: j.at.1, cs: j.at.2 };
                rec.dispatch(&sum, j.a.1 as u64 * j.b.1 as u64)?;
            }
            first += count;
        }
        let pose = DeformBwdPosePush {
            s_joint: grads.s_joint.gpu(),
            ring: self.ring.gpu(),
            pose6d: self.pose6d.gpu(),
            params: self.params.gpu(),
            d_params: grads.params.gpu(),
            d_pose6d: grads.pose6d.gpu(),
            channels: c,
            hidden: h,
        };
        rec.dispatch(&pose, (h + 126 * h + 126) as u64)
    }

    /// Working memory of `record_backward_plain` for `n` Gaussians.
    pub fn plain_scratch(&self, dev: &Device, n: u32) -> Result<Buffer> {
        Buffer::new(dev, "deform.bwd_scratch", n as u64 * consts::deform_bwd::SCRATCH as u64 * 4)
    }

    /// `record_backward` by the first, plain kernel (each Gaussian through the whole network
    /// again, atomics per parameter and Gaussian), kept as a reference: slow at any size.
    #[allow(clippy::too_many_arguments)]
    pub fn record_backward_plain(&self, rec: &mut Recorder, points: &Buffer, dominant: &Buffer, g_offset: &Buffer, grads: &GpuDeformGrads, scratch: &Buffer, float_atomics: bool) -> Result<()> {
        rec.stage("deform_bwd");
        rec.fill(&grads.params, 0);
        rec.fill(&grads.triplane, 0);
        rec.fill(&grads.pose6d, 0);
        let push = DeformBwdPush {
            triplane: self.triplane.gpu(),
            points: points.gpu(),
            dominant: dominant.gpu(),
            ring: self.ring.gpu(),
            pose6d: self.pose6d.gpu(),
            params: self.params.gpu(),
            g_offset: g_offset.gpu(),
            d_params: grads.params.gpu(),
            d_triplane: grads.triplane.gpu(),
            d_pose6d: grads.pose6d.gpu(),
            scratch: scratch.gpu(),
            n: grads.n,
            channels: self.channels,
            res: self.res,
            hidden: self.hidden,
            layers: self.layers,
            _pad: 0,
        };
        let kernel = if float_atomics { &k::DEFORM_BWD } else { &k::DEFORM_BWD_CAS };
        rec.dispatch_kernel(kernel, &push, &NoSpec, grads.n)
    }

    /// Reads gradients back into the network's shapes.
    pub fn read_gradients(&self, dev: &Device, grads: &GpuDeformGrads) -> Result<DeformGradsHost> {
        let (h, l) = (self.hidden as usize, self.layers as usize);
        let input = 3 * self.channels as usize + 6 * POSE_JOINTS;
        let flat: Vec<f32> = grads.params.read_vec(dev, (self.params.size() / 4) as usize)?;
        let mut at = 0;
        let mut take = |len: usize| {
            let v = flat[at..at + len].to_vec();
            at += len;
            v
        };
        let mut layers = Vec::new();
        for i in 0..=l {
            let (rows, fan) = if i == l { (3, h) } else { (h, if i == 0 { input } else { h }) };
            let w = take(rows * fan);
            layers.push((w, take(rows)));
        }
        let norms = (0..l).map(|_| (take(h), take(h))).collect();
        let tn = (3 * self.channels * self.res * self.res) as usize;
        Ok(DeformGradsHost { triplane: grads.triplane.read_vec(dev, tn)?, layers, norms, pose6d: grads.pose6d.read_vec(dev, 6 * POSE_JOINTS)? })
    }

    /// Floating-point operations of the batched backward for `n` Gaussians (multiply-adds
    /// count 2): the chain's forward again (the first layer's triplane half, the hidden layers,
    /// the output) and its backward (the output, the hidden layers, the triplane columns), the
    /// reductions' outer products (the same matrices once more), GroupNorm about 10 per unit.
    pub fn backward_flops(&self, n: u64) -> f64 {
        let (h, l, c3) = (self.hidden as f64, self.layers as f64, 3.0 * self.channels as f64);
        let mats = c3 * h + (l - 1.0) * h * h + 3.0 * h;
        let per = 2.0 * mats * 3.0 + 20.0 * h * l + 2.0 * (2.0 * l * h + 22.0 * h);
        per * n as f64
    }

    /// Floating-point operations of one frame for `n` Gaussians (multiply-adds count 2).
    pub fn frame_flops(&self, n: u64) -> f64 {
        let h = self.hidden as f64;
        let per = (self.layers as f64 - 1.0) * 2.0 * h * h + 2.0 * 3.0 * h + 10.0 * h * self.layers as f64 + h;
        per * n as f64 + 22.0 * h * 2.0 * 126.0
    }
}
