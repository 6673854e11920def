//! The deformation network's backward (`passes::deform`'s second half): gradient buffers,
//! the batched path (`deform_bwd_chain`, `deform_bwd_reduce`, `deform_bwd_sum`,
//! `deform_bwd_pose`, `deform_bwd_triplane`) and the first, plain kernel kept as a reference.
use super::deform::{GpuDeformNet, UBO_BYTES};
use crate::device::{Buffer, Device, Recorder};
use crate::Result;
use persona_kernels::consts::{self, deform_mlp::MISC_VEC4};
use persona_kernels::net::POSE_JOINTS;
use persona_kernels::{self as k, DeformBwdChainPush, DeformBwdChainSpec, DeformBwdPosePush, DeformBwdPush, DeformBwdReducePush, DeformBwdSumPush, DeformBwdTriplanePush, NoSpec};

/// Gaussians one backward batch takes (its rows: about 61 MB at the default network).
pub const BWD_BATCH: u32 = 8192;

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

impl GpuDeformNet {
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
}
