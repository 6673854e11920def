//! The pose-driven deformation network on the GPU: the first layer splits into a triplane half
//! computed once per avatar (`record_triplane`: `deform_sample`, then `deform_dense` on W0's
//! triplane columns) and a pose half that depends only on the dominant joint, 22 vectors a
//! frame (`deform_pose`); the hidden layers run as dense layers (`deform_dense`: several
//! Gaussians per invocation on a CPU device, their inputs in registers, the weights in uniform
//! buffers, each layer taking the previous one's GroupNorm and ReLU on its input) and the
//! output layer (`deform_norm`), over feature-major arrays. `deform_pack` lays the weights out
//! for `deform_dense` after each optimiser step. The backward (in
//! `deform_bwd.rs`) runs in batches of Gaussians through the same kernels, the transposed
//! layers and `deform_norm_bwd`, then sums the weight gradients (`deform_bwd_reduce`,
//! `deform_bwd_sum`, in a fixed order), the first layer's pose half (`deform_bwd_pose`) and the
//! triplane's gradient (`deform_bwd_triplane`, the only atomics; in a fixed order in the
//! deterministic mode and on a CPU device, `deform_tri.rs`); `record_backward_plain` keeps
//! the first, plain kernel (every parameter by atomics) as a reference.
use crate::device::{Buffer, Device, Recorder, Texels};
use crate::{Error, Result};
use persona_kernels::net::{DeformNet, GROUPS, POSE_JOINTS};
use persona_kernels::consts::{DENSE_W_VEC4, MISC_VEC4, MAX_HIDDEN as DEFORM_MAX_HIDDEN, MAX_LAYERS as DEFORM_MAX_LAYERS};
use persona_kernels::{BufferRef, DeformDensePush, DeformDenseSpec, DeformNormPush, DeformNormSpec, DeformPackHalfPush, DeformPackPush, DeformPosePush, DeformSamplePush, DeformSampleSpec, F32Buf, F32In, U32In};
use std::sync::Mutex;
pub use super::deform_bwd::{DeformGradsHost, GpuDeformGrads, BWD_BATCH};

/// The stages `record_frame` records (the network's share of a frame).
pub const FRAME_STAGES: [&str; 3] = ["deform_pose", "deform_norm", "deform_dense"];

/// Most items one `deform_dense` and `deform_bwd_reduce` invocation takes in a CPU device's
/// layout (`DeviceInfo::cpu_layouts`; in a GPU's, 1: its registers hold one item's inputs, and
/// the weights come through the constant cache). See `cpu_items`.
const CPU_ITEMS: u32 = 16;

/// Items per invocation on a CPU device: llvmpipe compiles for the host's CPU, and each weight
/// fetch serves as many multiply-adds as there are items, as long as their accumulators stay in
/// registers. With AVX-512's 32 vector registers 16 items (`bench deform`'s `deform_dense`
/// 258 -> 218 ms on a Zen 5, the backward's 1,631-1,697 -> 1,460-1,546 ms); with AVX2's 16, 8
/// (more spill).
fn cpu_items() -> u32 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        return 16;
    }
    8
}
/// Whether a frame's network (`Player`, `persona bench frame --deform`, `bench deform`) runs its
/// hidden layers in half precision (`GpuDeformNet::with_half_precision`): on a GPU with 16-bit
/// floats; never on a CPU device, which emulates them. `PERSONA_FP16=1` asks for it wherever
/// the device has them, `PERSONA_FP16=0` keeps f32.
pub fn frame_half_precision(dev: &Device) -> bool {
    let info = dev.info();
    match std::env::var("PERSONA_FP16").as_deref() {
        Ok("1") => info.float16,
        Ok("0") => false,
        _ => info.float16 && info.kind != "CPU",
    }
}

/// Bytes of a packed layer's weights and of its biases (multiples of 256).
const W_BYTES: u64 = DENSE_W_VEC4 as u64 * 16;
const B_BYTES: u64 = DEFORM_MAX_HIDDEN as u64 * 4;
const LAYER_BYTES: u64 = W_BYTES + B_BYTES;
pub(super) const MISC_BYTES: u64 = MISC_VEC4 as u64 * 16;

/// A dense layer's input as a hidden layer's pre-norm value (`record_dense`): its GroupNorm and
/// ReLU first, with the first layer's pose half of each Gaussian's dominant joint added for
/// layer 0.
#[derive(Clone, Copy)]
pub(super) struct DenseNorm<'a> {
    pub layer: u32,
    pub dominant: Option<&'a Buffer>,
}

/// One dense layer as `deform_pack` reads it: W[r, k] at `w_off + r rs + k cs` of the packed
/// parameters, `rows` outputs of `k` inputs; the i-th entry of `GpuDeformNet::dense` is packed
/// at `i LAYER_BYTES` of `dense_w`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Dense {
    pub w_off: u32,
    pub rs: u32,
    pub cs: u32,
    pub bias: Option<u32>,
    pub rows: u32,
    pub k: u32,
}

/// The triplane as the kernels hold it, texel-major [3, R, R, C] (a texel's channels side by
/// side: one or two cache lines per bilinear tap), from the avatar file's channel-major
/// [3, C, R, R]. `channel_major` is the inverse.
pub fn texel_major<T: Copy>(t: &[T], c: usize, r: usize) -> Vec<T> {
    let rr = r * r;
    (0..t.len()).map(|i| {
        let (k, texel, ch) = (i / (rr * c), i / c % rr, i % c);
        t[(k * c + ch) * rr + texel]
    }).collect()
}

/// The avatar file's channel-major triplane [3, C, R, R] from the kernels' texel-major one.
pub fn channel_major<T: Copy>(t: &[T], c: usize, r: usize) -> Vec<T> {
    let rr = r * r;
    (0..t.len()).map(|i| {
        let (k, ch, texel) = (i / (c * rr), i / rr % c, i % rr);
        t[(k * rr + texel) * c + ch]
    }).collect()
}

/// A network's parameters on the GPU.
pub struct GpuDeformNet {
    pub channels: u32,
    pub res: u32,
    pub hidden: u32,
    pub layers: u32,
    /// Texel-major (`texel_major`).
    pub triplane: Buffer,
    pub w0: Buffer,
    pub b0: Buffer,
    /// The dense layers as `deform_dense` reads them (`dense`, in that order).
    pub dense_w: Buffer,
    /// GroupNorm parameters, hidden biases, the output layer (`deform_norm`'s `Misc`).
    pub misc: Buffer,
    /// Every parameter but the triplane, packed in `deform_bwd`'s order (`pack_params`).
    pub params: Buffer,
    /// [22,21] u32
    pub ring: Buffer,
    /// [21,6] f32, written per frame
    pub pose6d: Buffer,
    /// [22,H] f32
    pub h_pose: Buffer,
    /// The forward's dense layers: W0's triplane columns, then the hidden layers 1..; the
    /// backward's: the hidden layers transposed, then W0's triplane columns transposed.
    pub(super) dense: Vec<Dense>,
    /// The forward's feature-major arrays, grown to the largest count seen.
    scratch: Mutex<Option<Buffer>>,
    /// Items per invocation of `deform_dense` and `deform_bwd_reduce`.
    pub(super) items: u32,
    /// The dense layers' weights in half precision (`deform_pack_half`, `dense`'s order at the
    /// same strides as `dense_w`): present when a frame's hidden layers run in half precision
    /// (`with_half_precision`).
    dense_w16: Option<Buffer>,
}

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


/// `deform_norm`'s `Misc` block: per hidden layer gamma and beta, then the output weights and
/// bias (padded to a vec4). The hidden biases are in `dense_w` (layer 0's in the pose half).
pub fn pack_misc(net: &DeformNet) -> Vec<f32> {
    let l = net.norms.len();
    let mut out = Vec::new();
    for (g, b) in &net.norms {
        out.extend(g.iter().map(|&x| x as f32));
        out.extend(b.iter().map(|&x| x as f32));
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
        let dense = dense_layers(hidden as u32, layers as u32, net.channels as u32);
        let g = GpuDeformNet {
            channels: net.channels as u32,
            res: net.res as u32,
            hidden: hidden as u32,
            layers: layers as u32,
            triplane: Buffer::from_slice(dev, "deform.triplane", &texel_major(&f32s(&net.triplane), net.channels, net.res))?,
            w0: Buffer::from_slice(dev, "deform.w0", &f32s(&net.layers[0].0))?,
            b0: Buffer::from_slice(dev, "deform.b0", &f32s(&net.layers[0].1))?,
            dense_w: Buffer::new(dev, "deform.dense_w", dense.len() as u64 * LAYER_BYTES)?,
            misc: Buffer::from_slice(dev, "deform.misc", &pack_misc(net))?,
            params: Buffer::from_slice(dev, "deform.params", &pack_params(net))?,
            ring: Buffer::from_slice(dev, "deform.ring", &ring_u32)?,
            pose6d: Buffer::new(dev, "deform.pose6d", (6 * POSE_JOINTS * 4) as u64)?,
            h_pose: Buffer::new(dev, "deform.h_pose", 22 * hidden as u64 * 4)?,
            dense,
            scratch: Mutex::new(None),
            items: if dev.info().cpu_layouts { cpu_items() } else { 1 },
            dense_w16: None,
        };
        let mut rec = dev.recorder()?;
        g.record_pack(&mut rec)?;
        rec.submit()?;
        Ok(g)
    }

    /// The same network with `items` items per invocation of the dense layers and the weight
    /// reductions (1 to 16; the default is 8 or 16 on a CPU device, 1 on a GPU): all give the
    /// same values, so tests run the GPU's on a CPU device too.
    pub fn with_items_per_invocation(mut self, items: u32) -> GpuDeformNet {
        self.items = items.clamp(1, CPU_ITEMS);
        self
    }

    /// The same network with a frame's hidden layers (`record_frame`) in half precision or not
    /// (the default): `deform_dense_fp16`, weights and inputs rounded to halves, sums of eight
    /// products in half precision, for GPUs, whose half-precision multiply-adds run at twice
    /// the rate (a CPU device emulates them: slower). The offsets differ from f32's by about
    /// 1e-3 of their size. Needs `DeviceInfo::float16`; the triplane's layer, the backward and
    /// training stay f32 (a trainer never asks for it).
    pub fn with_half_precision(mut self, dev: &Device, on: bool) -> Result<GpuDeformNet> {
        if !on {
            self.dense_w16 = None;
            return Ok(self);
        }
        if !dev.info().float16 {
            return Err(Error::Invalid(format!("half-precision network: {} has no 16-bit float arithmetic (shaderFloat16)", dev.info().name)));
        }
        self.dense_w16 = Some(Buffer::new(dev, "deform.dense_w16", self.dense.len() as u64 * LAYER_BYTES)?);
        let mut rec = dev.recorder()?;
        self.record_pack(&mut rec)?;
        rec.submit()?;
        Ok(self)
    }

    /// Whether a frame's hidden layers run in half precision (`with_half_precision`).
    pub fn half_precision(&self) -> bool {
        self.dense_w16.is_some()
    }

    /// Records `deform_pack` for every dense layer from `params` into `dense_w` (and
    /// `deform_pack_half` into `dense_w16` where present).
    pub fn record_pack(&self, rec: &mut Recorder) -> Result<()> {
        rec.stage("deform_pack");
        for (i, d) in self.dense.iter().enumerate() {
            let push = DeformPackPush {
                params: self.params.gpu(),
                packed: self.dense_w.gpu_at(i as u64 * LAYER_BYTES),
                w_off: d.w_off,
                rs: d.rs,
                cs: d.cs,
                b_off: d.bias.unwrap_or(0),
                has_bias: d.bias.is_some() as u32,
                rows: d.rows,
                k: d.k,
                _pad: 0,
            };
            rec.dispatch(&push, LAYER_BYTES / 4)?;
            if let Some(w16) = &self.dense_w16 {
                let push = DeformPackHalfPush {
                    params: self.params.gpu(),
                    packed: w16.gpu_at(i as u64 * LAYER_BYTES),
                    w_off: d.w_off,
                    rs: d.rs,
                    cs: d.cs,
                    rows: d.rows,
                    k: d.k,
                    _pad: 0,
                };
                rec.dispatch(&push, W_BYTES / 8)?;
            }
        }
        Ok(())
    }

    /// Records `deform_dense` for dense layer `which` (an index into `dense`): `x` [k, count]
    /// in, `out` [rows, count] written. With `norm`, x is hidden layer `norm.layer`'s pre-norm
    /// value, taken through its GroupNorm and ReLU first.
    pub(super) fn record_dense(&self, rec: &mut Recorder, which: usize, x: F32In, out: F32Buf, count: u32, norm: Option<DenseNorm>) -> Result<()> {
        self.record_dense_in(rec, which, x, out, count, norm, None, false)
    }

    /// `record_dense` writing `out` item-major ([count, rows]).
    pub(super) fn record_dense_item_major(&self, rec: &mut Recorder, which: usize, x: F32In, out: F32Buf, count: u32) -> Result<()> {
        self.record_dense_in(rec, which, x, out, count, None, None, true)
    }

    /// `record_dense` in half precision with the weights of `w16` (`dense_w16`), or f32.
    #[allow(clippy::too_many_arguments)]
    fn record_dense_in(&self, rec: &mut Recorder, which: usize, x: F32In, out: F32Buf, count: u32, norm: Option<DenseNorm>, w16: Option<&Buffer>, item_major: bool) -> Result<()> {
        let d = self.dense[which];
        let n = norm.unwrap_or(DenseNorm { layer: 0, dominant: None });
        let spec = DeformDenseSpec { k: d.k, mr: self.items, norm: norm.is_some() as u32, layer: n.layer, first: n.dominant.is_some() as u32, bcast: 0, item_major: item_major as u32, xvec4: 0 };
        let push = DeformDensePush {
            x,
            h_pose: self.h_pose.gpu(),
            dominant: n.dominant.map_or(U32In::from_address(0), |b| b.gpu()),
            out_: out,
            count,
            rows: d.rows,
            x_at: 0,
            w_at: 0,
        };
        let at = which as u64 * LAYER_BYTES;
        let uniforms = [(&self.dense_w, at, W_BYTES), (&self.dense_w, at + W_BYTES, B_BYTES), (&self.misc, 0, MISC_BYTES)];
        let items = count.div_ceil(self.items);
        if let Some(w16) = w16 {
            // A GPU's layout, one item an invocation, the inputs from storage, on any device (a
            // CPU device runs it in tests; llvmpipe took minutes to compile 16 items' halves).
            let uniforms = [(w16, at, W_BYTES / 2), uniforms[1], uniforms[2]];
            let spec = DeformDenseSpec { mr: 1, ..spec };
            return rec.dispatch_bound(&persona_kernels::DEFORM_DENSE_FP16, &push, &spec, &uniforms, &[], count);
        }
        if let Some(buf) = self.texels_at(rec, x.address()) {
            debug_assert_eq!(at % 16, 0, "a layer starts on a vec4");
            // Four items' feature a vec4 texel where items come in fours (one fetch costs
            // about what a float's does on lavapipe).
            let (x_texels, x_at) = Texels::floats_from(&buf, x.address() - buf.address(), count % 4 == 0 && self.items % 4 == 0);
            let push = DeformDensePush { x_at, w_at: (at / 16) as u32, ..push };
            let spec = DeformDenseSpec { bcast: rec.broadcast_lanes(), xvec4: (x_texels.floats_per_texel() == 4) as u32, ..spec };
            return rec.dispatch_bound(&persona_kernels::DEFORM_DENSE_TEXELS, &push, &spec, &uniforms, &[x_texels, Texels::vec4s(&self.dense_w), Texels::vec4s(&self.h_pose)], items);
        }
        rec.dispatch_uniform(&push, &spec, &uniforms, items)
    }

    /// The buffer holding device address `at`, where a CPU device's layout reads it as texels
    /// (the `_texels` variants: a gather per eight lanes on lavapipe instead of a loop over
    /// them): when it fits the device's texel buffer limit.
    pub(super) fn texels_at(&self, rec: &Recorder, at: u64) -> Option<Buffer> {
        rec.buffer_at(at).filter(|b| self.items > 1 && b.fits_texel_view())
    }

    /// `texels_at` where storage loads are lane loops (`Recorder::lane_texels`, Mesa 22.3): the
    /// per-item kernels (`deform_sample`, `deform_norm`, `deform_norm_bwd`, `deform_bwd_sum`)
    /// read storage buffers on Mesa 25, where a texel fetch is a helper call each (the network
    /// backward's norms 172-190 -> 124-130 ms on 25.0.7).
    pub(super) fn lane_texels_at(&self, rec: &Recorder, at: u64) -> Option<Buffer> {
        self.texels_at(rec, at).filter(|b| rec.lane_texels(&[b]))
    }

    /// The forward's scratch for `n` Gaussians: [max(3C, 2H), n] f32 (grown when needed).
    fn scratch(&self, dev_rec: &Recorder, n: u32) -> Result<Buffer> {
        let need = (3 * self.channels).max(2 * self.hidden) as u64 * n.max(1) as u64 * 4;
        let mut s = self.scratch.lock().unwrap();
        if s.as_ref().is_none_or(|b| b.size() < need) {
            *s = Some(Buffer::new(&dev_rec.device(), "deform.scratch", need)?);
        }
        Ok(s.as_ref().unwrap().clone())
    }

    /// Records copies from `params` (the packed parameters, `deform_bwd`'s order) into the
    /// forward's buffers (`w0`, `b0`, `misc`) and the dense layers' pack (`dense_w`): after an
    /// optimiser stepped `params`, the forward sees the new values.
    pub fn record_sync_from_params(&self, rec: &mut Recorder) -> Result<()> {
        let (h, l) = (self.hidden as u64, self.layers as u64);
        let input = 3 * self.channels as u64 + 6 * POSE_JOINTS as u64;
        let mut at = 0u64;
        let mut layer_at = Vec::new();
        for i in 0..=l {
            let (rows, fan) = if i == l { (3, h) } else { (h, if i == 0 { input } else { h }) };
            layer_at.push((at, rows * fan));
            at += rows * fan + rows;
        }
        let norms_at = at;
        let f = 4u64;
        let (w0_at, w0_len) = layer_at[0];
        rec.copy(&self.params, w0_at * f, &self.w0, 0, w0_len * f);
        rec.copy(&self.params, (w0_at + w0_len) * f, &self.b0, 0, h * f);
        // The gammas and betas are laid out alike in both, and the output layer follows them.
        rec.copy(&self.params, norms_at * f, &self.misc, 0, 2 * h * l * f);
        let (out_at, out_len) = layer_at[l as usize];
        rec.copy(&self.params, out_at * f, &self.misc, 2 * h * l * f, (out_len + 3) * f);
        self.record_pack(rec)
    }

    /// Records the pose-independent half of the first layer for `n` points [N,3] into `h_tri`
    /// [H,N] (feature-major).
    pub fn record_triplane(&self, rec: &mut Recorder, points: &Buffer, h_tri: &Buffer, n: u32) -> Result<()> {
        let tri = self.scratch(rec, n)?;
        self.record_sample(rec, points, tri.gpu(), 0, n)?;
        rec.stage("deform_dense");
        self.record_dense(rec, 0, tri.gpu(), h_tri.gpu(), n, None)
    }

    /// Records `deform_sample`: the triplane samples of Gaussians `first..first + count` into
    /// `tri` [3C, count].
    pub(super) fn record_sample(&self, rec: &mut Recorder, points: &Buffer, tri: F32Buf, first: u32, count: u32) -> Result<()> {
        rec.stage("deform_sample");
        let push = DeformSamplePush { triplane: self.triplane.gpu(), points: points.gpu(), tri, first, count, channels: self.channels, res: self.res };
        let spec = DeformSampleSpec { pairs: self.channels.is_multiple_of(2) as u32, vec4: self.channels.is_multiple_of(4) as u32, two: 0 };
        match self.lane_texels_at(rec, self.triplane.address()) {
            Some(buf) => {
                // Two Gaussians an invocation where each feature's pair is one aligned 64-bit
                // store (the output's offset in its buffer is then a multiple of 8 bytes).
                let two = (spec.vec4 == 1 && count.is_multiple_of(2) && tri.address().is_multiple_of(8)) as u32;
                let items = if two == 1 { count / 2 } else { count };
                rec.dispatch_texels(&persona_kernels::DEFORM_SAMPLE_TEXELS, &push, &DeformSampleSpec { two, ..spec }, &[Texels::floats(&buf), Texels::vec4s(&buf)], items as u64)
            }
            None => rec.dispatch_spec(&push, &spec, count as u64),
        }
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

    /// Records the per-frame network: offsets [N,3] from `h_tri` ([H,N], `record_triplane`) and
    /// the dominant joints [N] u32: each hidden layer's GroupNorm and ReLU inside the next dense
    /// layer, the last one's with the output layer (`deform_norm`).
    pub fn record_frame(&self, rec: &mut Recorder, h_tri: &Buffer, dominant: &Buffer, offsets: &Buffer, n: u32) -> Result<()> {
        rec.stage("deform_pose");
        self.record_pose_half(rec)?;
        let s = self.scratch(rec, n)?;
        let halves = [s.gpu_at::<F32Buf>(0), s.gpu_at::<F32Buf>(self.hidden as u64 * n as u64 * 4)];
        let mut z: F32In = h_tri.gpu();
        for l in 0..self.layers - 1 {
            rec.stage("deform_dense");
            let out = halves[l as usize % 2];
            self.record_dense_in(rec, l as usize + 1, z, out, n, Some(DenseNorm { layer: l, dominant: (l == 0).then_some(dominant) }), self.dense_w16.as_ref(), false)?;
            z = F32In::from_address(out.address());
        }
        let nobody = F32Buf::from_address(0);
        let last = self.layers - 1;
        let push = DeformNormPush { z, h_pose: self.h_pose.gpu(), dominant: dominant.gpu(), y: nobody, stats: nobody, offsets: offsets.gpu(), first: 0, count: n, texels: 0 };
        rec.stage("deform_norm");
        let pairs = self.norm_pairs(n);
        let spec = DeformNormSpec { hidden: self.hidden, layers: self.layers, layer: last, first: (last == 0) as u32, save: 0, head: 1, pairs, quads: 0 };
        let misc = [(&self.misc, 0, MISC_BYTES)];
        match self.lane_texels_at(rec, z.address()) {
            Some(buf) => {
                let (rows, quads) = self.norm_rows(&buf, n, z.address() - buf.address());
                let spec = DeformNormSpec { quads, ..spec };
                let items = n.div_ceil(if quads == 1 { 4 } else { pairs + 1 });
                rec.dispatch_bound(&persona_kernels::DEFORM_NORM_TEXELS, &DeformNormPush { texels: buf.address(), ..push }, &spec, &misc, &[rows, Texels::vec4s(&self.h_pose)], items)
            }
            None => rec.dispatch_uniform(&push, &spec, &misc, n.div_ceil(pairs + 1)),
        }
    }

    /// Whether `deform_norm` and `deform_norm_bwd` take two Gaussians per invocation (their
    /// PAIRS) for a batch of `count`: in a CPU device's layout, where they halve its loads and
    /// stores, and for an even count.
    pub(super) fn norm_pairs(&self, count: u32) -> u32 {
        (self.items > 1 && count.is_multiple_of(2)) as u32
    }

    /// The texel view their `_texels` variants read the rows through, for a batch of `count`
    /// whose arrays start `offset` bytes into `buffer`, and their QUADS: vec4s, four Gaussians
    /// per invocation and one texel a feature, where they take pairs, the count is a multiple
    /// of 4 and every [H, count] array then starts on a vec4 (`Texels::floats_from`); else
    /// floats.
    pub(super) fn norm_rows<'a>(&self, buffer: &'a Buffer, count: u32, offset: u64) -> (Texels<'a>, u32) {
        let (rows, _) = Texels::floats_from(buffer, offset, self.norm_pairs(count) == 1 && count.is_multiple_of(4));
        let quads = (rows.floats_per_texel() == 4) as u32;
        (rows, quads)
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

    /// Floating-point operations of one frame for `n` Gaussians (multiply-adds count 2):
    /// the hidden layers, the output layer, GroupNorm about 10 per unit, the pose half.
    pub fn frame_flops(&self, n: u64) -> f64 {
        let h = self.hidden as f64;
        let per = (self.layers as f64 - 1.0) * 2.0 * h * h + 2.0 * 3.0 * h + 10.0 * h * self.layers as f64 + h;
        per * n as f64 + 22.0 * h * 2.0 * 126.0
    }
}

/// Where each dense layer's weights sit in the packed parameters (`pack_params`), in
/// `dense_w`'s order: the forward's W0 triplane columns and hidden layers 1.., then the backward's
/// transposed hidden layers and transposed W0 triplane columns (see `GpuDeformNet::dense`).
fn dense_layers(h: u32, l: u32, c: u32) -> Vec<Dense> {
    let input = 3 * c + 6 * POSE_JOINTS as u32;
    let w_at = |i: u32| if i == 0 { 0 } else { h * input + h + (i - 1) * (h * h + h) };
    let mut out = Vec::new();
    out.push(Dense { w_off: 0, rs: input, cs: 1, bias: None, rows: h, k: 3 * c });
    for i in 1..l {
        out.push(Dense { w_off: w_at(i), rs: h, cs: 1, bias: Some(w_at(i) + h * h), rows: h, k: h });
    }
    for i in 1..l {
        out.push(Dense { w_off: w_at(i), rs: 1, cs: h, bias: None, rows: h, k: h });
    }
    out.push(Dense { w_off: 0, rs: 1, cs: input, bias: None, rows: 3 * c, k: h });
    out
}
