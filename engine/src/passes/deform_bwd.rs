//! The deformation network's backward (`passes::deform`'s second half): gradient buffers,
//! the batched path (per batch: the forward again through `deform_sample`, `deform_dense` and
//! `deform_norm`, back through `deform_norm_bwd` and the transposed dense layers, then
//! `deform_bwd_triplane`, `deform_bwd_reduce` and `deform_bwd_sum`; `deform_bwd_pose` once) and
//! the first, plain kernel kept as a reference.
use super::deform::{GpuDeformNet, MISC_BYTES};
use super::deform_tri::TriGather;
use crate::device::{Buffer, Device, Recorder, Texels};
use crate::Result;
use persona_kernels::consts;
use persona_kernels::net::POSE_JOINTS;
use persona_kernels::{self as k, BufferRef, DeformBwdPosePush, DeformBwdPush, DeformBwdReducePush, DeformBwdReduceSpec, DeformBwdSumPush, DeformBwdSumSpec, DeformBwdTriplanePush, DeformNormBwdPush, DeformNormBwdSpec, DeformNormPush, DeformNormSpec, F32Buf, F32In, NoSpec};

/// Gaussians one backward batch takes (its rows: about 61 MB at the default network).
pub const BWD_BATCH: u32 = 8192;

// The chunk sums' buffer holds a batch's `CHUNK` chunks, more than the tiles' `TCHUNK` ones.
const _: () = assert!(consts::deform_bwd_reduce::TCHUNK >= consts::deform_bwd_reduce::CHUNK);

/// Most rounds of items one `deform_norm_bwd` invocation sums in a CPU device's layout
/// (`NormSums`; `bench deform --backward` on two cores: 4 rounds 2-5% slower than 8, 16 the same).
const NORM_ROUNDS: u32 = 8;

/// Where a CPU device's `deform_norm_bwd` (ROUNDS) sums each invocation's rounds: [slots, 2, H]
/// (d xhat, d) and [slots, H] (dz), for `slots` of the largest batch.
struct NormSums {
    gb: Buffer,
    bias: Buffer,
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
    /// [row, min(n, BWD_BATCH)] the batch's feature-major arrays; chunk sums; [22,H] per-joint dz_0.
    rows: Buffer,
    partial: Buffer,
    s_joint: Buffer,
    n: u32,
    /// The weight reductions take `rows` in tiles (`deform_bwd_reduce_tiles`, read as texels
    /// where storage loads are lane loops or four floats come a texel, else `_storage`): a CPU
    /// device's layout, where `rows` fits the device's texel buffer limit.
    texels: bool,
    /// The triplane's gradient summed in a fixed order instead of by float atomics
    /// (`deterministic_gradients`, and `gradients` on a CPU device).
    ordered: Option<TriGather>,
    /// A CPU device's layout: the GroupNorms' parameter gradients and the biases' summed by
    /// `deform_norm_bwd` itself; else by the weight reductions.
    norm_sums: Option<NormSums>,
}

/// Where the batch's arrays start (in features: feature f of Gaussian b at f count + b) and
/// where things sit in the packed parameters. Per hidden layer: y (its output), dz (its
/// pre-norm value in the forward, its gradient in the backward), d (the ReLU-masked output
/// gradient), gx (d xhat, the backward's), sigma and mean (4 groups each); then the
/// triplane samples, the output's cotangent, the gradient dy of the layer being taken back and
/// the triplane features' gradient.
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
        4 * self.l * self.h + 6 * self.c + 4 + self.h + 8 * self.l
    }
    fn dy(&self) -> u32 {
        self.dout() + 4
    }
    fn sig(&self, l: u32) -> u32 {
        self.dy() + self.h + 8 * l
    }
    fn dtri(&self) -> u32 {
        self.sig(self.l)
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
    /// Gradient buffers sized for this network and `n` Gaussians. On a CPU device the
    /// triplane's gradient is summed in a fixed order (`TriGather`), which there is also the
    /// faster way (`bench deform --backward` on lavapipe: 97 against 200 ms on 22.3.6, 75
    /// against 168 on 25.0.7, for 152k Gaussians); on a GPU by float atomics.
    pub fn gradients(&self, dev: &Device, n: u32) -> Result<GpuDeformGrads> {
        self.gradients_by(dev, n, dev.info().cpu_layouts && n <= super::deform_tri::MAX_GAUSSIANS_CPU)
    }

    /// `gradients` whose backward is bitwise the same from run to run (the training's
    /// deterministic mode): the triplane's gradient is summed in a fixed order (`TriGather`).
    pub fn deterministic_gradients(&self, dev: &Device, n: u32) -> Result<GpuDeformGrads> {
        self.gradients_by(dev, n, true)
    }

    /// Gradient buffers whose triplane gradient is summed in a fixed order (`ordered`) or by
    /// float atomics.
    pub fn gradients_by(&self, dev: &Device, n: u32, ordered: bool) -> Result<GpuDeformGrads> {
        let rows = Buffer::new(dev, "deform.bwd_rows", n.clamp(1, BWD_BATCH) as u64 * self.layout().row_len() as u64 * 4)?;
        Ok(GpuDeformGrads {
            params: Buffer::new(dev, "deform.d_params", self.params.size())?,
            triplane: Buffer::new(dev, "deform.d_triplane", self.triplane.size())?,
            pose6d: Buffer::new(dev, "deform.d_pose6d", (6 * POSE_JOINTS * 4) as u64)?,
            texels: self.items > 1 && rows.fits_texel_view(),
            rows,
            partial: Buffer::new(dev, "deform.bwd_partial", (BWD_BATCH.div_ceil(consts::deform_bwd_reduce::CHUNK) * self.hidden * self.hidden.max(3 * self.channels).max(22)) as u64 * 4)?,
            s_joint: Buffer::new(dev, "deform.bwd_s_joint", 22 * self.hidden as u64 * 4)?,
            n,
            ordered: if ordered { Some(TriGather::new(dev, n, self.res, self.channels)?) } else { None },
            norm_sums: if self.items > 1 {
                let slots = norm_slots(n.clamp(1, BWD_BATCH), 1, 1) as u64;
                Some(NormSums { gb: Buffer::new(dev, "deform.bwd_norm_sums", slots * 2 * self.hidden as u64 * 4)?, bias: Buffer::new(dev, "deform.bwd_bias_sums", slots * self.hidden as u64 * 4)? })
            } else {
                None
            },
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
        let nobody = F32Buf::from_address(0);
        let misc = [(&self.misc, 0, MISC_BYTES)];
        let mut first = 0;
        while first < grads.n {
            let count = (grads.n - first).min(BWD_BATCH);
            let at = |f: u32| grads.rows.address() + f as u64 * count as u64 * 4;
            let buf = |f: u32| F32Buf::from_address(at(f));
            let inp = |f: u32| F32In::from_address(at(f));
            let pairs = self.norm_pairs(count);
            // The forward again, keeping what the backward needs.
            self.record_sample(rec, points, buf(lay.tri()), first, count)?;
            rec.stage("deform_dense");
            self.record_dense(rec, 0, inp(lay.tri()), buf(lay.dz(0)), count, None)?;
            for i in 0..l {
                rec.stage("deform_norm");
                let push = DeformNormPush {
                    z: inp(lay.dz(i)),
                    h_pose: self.h_pose.gpu(),
                    dominant: dominant.gpu(),
                    y: buf(lay.y(i)),
                    stats: buf(lay.sig(i)),
                    offsets: nobody,
                    first,
                    count,
                    texels: grads.rows.address(),
                };
                // Pairs, not QUADS: with its stores of y and the statistics four Gaussians an
                // invocation made it 1.4x slower on Mesa 22.3.6 (the frame's HEAD pass, which
                // stores only the offsets, 0.7x).
                let spec = DeformNormSpec { hidden: h, layers: l, layer: i, first: (i == 0) as u32, save: 1, head: 0, pairs, quads: 0 };
                if grads.texels && rec.lane_texels(&[&grads.rows]) {
                    rec.dispatch_bound(&k::DEFORM_NORM_TEXELS, &push, &spec, &misc, &[Texels::floats(&grads.rows), Texels::vec4s(&self.h_pose)], count.div_ceil(pairs + 1))?;
                } else {
                    rec.dispatch_uniform(&push, &spec, &misc, count.div_ceil(pairs + 1))?;
                }
                if i + 1 < l {
                    rec.stage("deform_dense");
                    self.record_dense(rec, i as usize + 1, inp(lay.y(i)), buf(lay.dz(i + 1)), count, None)?;
                }
            }
            // Back: the output layer, then each hidden layer's norm and its transposed weights.
            for i in (0..l).rev() {
                rec.stage("deform_norm_bwd");
                let push = DeformNormBwdPush {
                    dy: inp(lay.dy()),
                    g_offset: g_offset.gpu(),
                    dominant: dominant.gpu(),
                    h_pose: self.h_pose.gpu(),
                    stats: inp(lay.sig(i)),
                    z: buf(lay.dz(i)),
                    gx: buf(lay.gx(i)),
                    d: buf(lay.d(i)),
                    dout: buf(lay.dout()),
                    sums_gb: grads.norm_sums.as_ref().map_or(nobody, |s| s.gb.gpu()),
                    sums_bias: grads.norm_sums.as_ref().map_or(nobody, |s| s.bias.gpu()),
                    first,
                    count,
                    texels: grads.rows.address(),
                };
                let texels = grads.texels && rec.lane_texels(&[&grads.rows]);
                let (rows, quads) = if texels { self.norm_rows(&grads.rows, count, 0) } else { (Texels::floats(&grads.rows), 0) };
                let per = if quads == 1 { 4 } else { pairs + 1 };
                let rounds = if grads.norm_sums.is_some() { norm_rounds(count, per) } else { 0 };
                let spec = DeformNormBwdSpec { hidden: h, layers: l, layer: i, top: (i + 1 == l) as u32, pairs, first: (i == 0) as u32, rounds, quads };
                let items = if rounds > 0 { norm_slots(count, per, rounds) } else { count.div_ceil(per) };
                if texels {
                    rec.dispatch_bound(&k::DEFORM_NORM_BWD_TEXELS, &push, &spec, &misc, &[rows, Texels::vec4s(&self.h_pose)], items)?;
                } else {
                    rec.dispatch_uniform(&push, &spec, &misc, items)?;
                }
                if let Some(sums) = &grads.norm_sums {
                    // gamma's and beta's gradients ([slots, 2, H] into gn_at, gn_at + h), then the
                    // pre-norm bias's (the first layer's comes from the per-joint sums).
                    let slots = items;
                    let mut adds = vec![(&sums.gb, 2, lay.gn_at(i), h)];
                    if i > 0 {
                        adds.push((&sums.bias, 1, lay.b_at(i), 0));
                    }
                    for (src, a_n, dst_off, rs) in adds {
                        rec.stage("deform_bwd_sum");
                        let sum = DeformBwdSumPush { partial: src.gpu(), out_: grads.params.gpu(), chunks: slots, a_n, b_n: h, dst_off, rs, cs: 1 };
                        record_sum(rec, self.lane_texels_at(rec, src.address()), &sum)?;
                    }
                }
                rec.stage("deform_dense");
                if i > 0 {
                    self.record_dense(rec, (l + i - 1) as usize, inp(lay.dz(i)), buf(lay.dy()), count, None)?;
                } else {
                    // The triplane features' gradient: W0's triplane columns transposed times dz_0;
                    // for the ordered gather straight into its [N, 3C] array, item-major.
                    match &grads.ordered {
                        Some(o) => self.record_dense_item_major(rec, 2 * l as usize - 1, inp(lay.dz(0)), o.dtri_at(first), count)?,
                        None => self.record_dense(rec, 2 * l as usize - 1, inp(lay.dz(0)), buf(lay.dtri()), count, None)?,
                    }
                }
            }
            if grads.ordered.is_none() {
                let tri = DeformBwdTriplanePush {
                    points: points.gpu(),
                    dominant: dominant.gpu(),
                    rows: grads.rows.gpu(),
                    d_triplane: grads.triplane.gpu(),
                    first,
                    count,
                    dtri_at: lay.dtri(),
                    channels: c,
                    res: self.res,
                    _pad: 0,
                };
                rec.stage("deform_bwd_triplane");
                rec.dispatch_kernel(triplane_kernel, &tri, &NoSpec, count as u64 * 3)?;
            }
            let p = &grads.params;
            let mut jobs = Vec::new();
            for i in 0..l {
                let (src, fan, stride) = if i == 0 { (lay.tri(), 3 * c, lay.input()) } else { (lay.y(i - 1), h, h) };
                jobs.push(Job { a: (lay.dz(i), h), b: (src, fan, 0), dst: p, at: (lay.w_at(i), stride, 1) });
                if grads.norm_sums.is_none() {
                    if i > 0 {
                        jobs.push(Job { a: (lay.dz(i), h), b: (0, 1, 1), dst: p, at: (lay.b_at(i), 1, 0) });
                    }
                    jobs.push(Job { a: (lay.gx(i), h), b: (0, 1, 1), dst: p, at: (lay.gn_at(i), 1, 0) });
                    jobs.push(Job { a: (lay.d(i), h), b: (0, 1, 1), dst: p, at: (lay.gn_at(i) + h, 1, 0) });
                }
            }
            jobs.push(Job { a: (lay.dz(0), h), b: (0, 22, 2), dst: &grads.s_joint, at: (0, 1, h) });
            // The output layer's weights: y rows against the 3 cotangents (a_n = 3 would leave most
            // of an invocation's rows idle), written transposed.
            jobs.push(Job { a: (lay.y(l - 1), h), b: (lay.dout(), 3, 0), dst: p, at: (lay.w_at(l), 1, h) });
            jobs.push(Job { a: (lay.dout(), 3), b: (0, 1, 1), dst: p, at: (lay.b_at(l), 1, 0) });
            let chunk = consts::deform_bwd_reduce::CHUNK;
            for j in &jobs {
                let red = DeformBwdReducePush {
                    rows: grads.rows.gpu(),
                    dominant: dominant.gpu(),
                    partial: grads.partial.gpu(),
                    first,
                    count,
                    a_off: j.a.0,
                    a_n: j.a.1,
                    b_off: j.b.0,
                    b_n: j.b.1,
                };
                // A CPU device's layout: tiles of 16 x 32 over each lane's own chunk, read as texels
                // (the one-hot sums keep the row kernel). A GPU's: 2 rows per invocation, the
                // workgroup's lanes sharing B's loads.
                rec.stage("deform_bwd_reduce");
                let chunks = if grads.texels && j.b.2 != 2 {
                    let spec = DeformBwdReduceSpec { mode: j.b.2, mr: 16, rt: j.a.1.min(16), ct: j.b.1.min(32), vec4: 0 };
                    let groups = count.div_ceil(8 * consts::deform_bwd_reduce::TCHUNK);
                    let tiles = j.a.1.div_ceil(spec.rt) * j.b.1.div_ceil(spec.ct);
                    let items = (groups * tiles * 8) as u64;
                    // Four Gaussians a vec4 texel where the count is a multiple of 4 (then on
                    // Mesa 25 as well: `vec4_texels`).
                    let (texels, _) = Texels::floats_from(&grads.rows, 0, count % 4 == 0);
                    let vec4 = texels.floats_per_texel() == 4;
                    if rec.vec4_texels(&[&grads.rows], vec4) {
                        let spec = DeformBwdReduceSpec { vec4: vec4 as u32, ..spec };
                        rec.dispatch_texels(&k::DEFORM_BWD_REDUCE_TILES, &red, &spec, &[texels], items)?;
                    } else {
                        rec.dispatch_kernel(&k::DEFORM_BWD_REDUCE_TILES_STORAGE, &red, &spec, items)?;
                    }
                    8 * groups
                } else {
                    // Rows per invocation: 16 on a CPU device (each shared B load serves 16
                    // multiply-adds; the kernel's most), 2 on a GPU.
                    let mr = (2 * self.items).min(16);
                    let chunks = count.div_ceil(chunk);
                    rec.dispatch_spec(&red, &DeformBwdReduceSpec { mode: j.b.2, mr, rt: 16, ct: 32, vec4: 0 }, chunks as u64 * j.a.1.div_ceil(mr).div_ceil(8) as u64 * 8)?;
                    chunks
                };
                rec.stage("deform_bwd_sum");
                let sum = DeformBwdSumPush { partial: grads.partial.gpu(), out_: j.dst.gpu(), chunks, a_n: j.a.1, b_n: j.b.1, dst_off: j.at.0, rs: j.at.1, cs: j.at.2 };
                record_sum(rec, self.lane_texels_at(rec, grads.partial.address()), &sum)?;
            }
            first += count;
        }
        if let Some(o) = &grads.ordered {
            o.record_gather(rec, points, dominant, &grads.triplane)?;
        }
        rec.stage("deform_bwd_pose");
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
        let triplane = super::deform::channel_major(&grads.triplane.read_vec::<f32>(dev, tn)?, self.channels as usize, self.res as usize);
        Ok(DeformGradsHost { triplane, layers, norms, pose6d: grads.pose6d.read_vec(dev, 6 * POSE_JOINTS)? })
    }

    /// Floating-point operations of the batched backward for `n` Gaussians (multiply-adds
    /// count 2): the forward again (the first layer's triplane half, the hidden layers,
    /// the output) and its backward (the output, the hidden layers, the triplane columns), the
    /// reductions' outer products (the same matrices once more), GroupNorm about 10 per unit.
    pub fn backward_flops(&self, n: u64) -> f64 {
        let (h, l, c3) = (self.hidden as f64, self.layers as f64, 3.0 * self.channels as f64);
        let mats = c3 * h + (l - 1.0) * h * h + 3.0 * h;
        let per = 2.0 * mats * 3.0 + 20.0 * h * l + 2.0 * (2.0 * l * h + 22.0 * h);
        per * n as f64
    }
}

/// Records `deform_bwd_sum` for `sum`, its chunk sums at the start of `texels` where a CPU
/// device's layout reads them as texels: there four entries an invocation, one vec4 texel a
/// chunk, where the rows' length allows (`bench deform --backward`'s sums on Mesa 22.3.6:
/// 0.39-0.51 of their time, 61.8-109.4 -> 27.3-45.9 ms).
fn record_sum(rec: &mut Recorder, texels: Option<Buffer>, sum: &DeformBwdSumPush) -> Result<()> {
    let entries = sum.a_n as u64 * sum.b_n as u64;
    match texels {
        Some(buf) => {
            let (partial, _) = Texels::floats_from(&buf, 0, sum.b_n.is_multiple_of(4));
            let vec4 = (partial.floats_per_texel() == 4) as u32;
            rec.dispatch_texels(&k::DEFORM_BWD_SUM_TEXELS, sum, &DeformBwdSumSpec { vec4 }, &[partial], entries / if vec4 == 1 { 4 } else { 1 })
        }
        None => rec.dispatch_kernel(&k::DEFORM_BWD_SUM, sum, &DeformBwdSumSpec { vec4: 0 }, entries),
    }
}

/// `deform_norm_bwd`'s rounds an invocation for `count` items, `per` a round: as many as leave
/// two workgroups for each of the machine's threads (lavapipe runs one per core), at most
/// `NORM_ROUNDS`.
fn norm_rounds(count: u32, per: u32) -> u32 {
    let threads = std::thread::available_parallelism().map_or(2, |t| t.get()) as u32;
    (count / (per * 64 * 2 * threads)).clamp(1, NORM_ROUNDS)
}

/// `deform_norm_bwd`'s invocations (slots) with `rounds` for `count` items, `per` a round:
/// whole workgroups of 64.
fn norm_slots(count: u32, per: u32, rounds: u32) -> u32 {
    count.div_ceil(per * rounds * 64) * 64
}
