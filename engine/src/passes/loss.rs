//! Image losses on the GPU, forward and backward in one recording: each term reads some
//! channels of a rendered image, adds its weighted gradient to the frame's cotangents, and
//! leaves its (unweighted) value in `values()` for after the step. Terms: weighted, masked L1
//! and 3DGS's SSIM (as the loss 1 - SSIM). Any term may read any rendered channel.
use super::render::Forward;
use super::render_bwd::Cotangents;
use crate::device::{Buffer, Device, Recorder, Texels};
use crate::{Error, Result};
use persona_kernels::{self as k, BlurPush, BlurSpec, DepthSilogPush, DepthSilogSpec, ImageView, L1LossPush, L1LossSpec, NormalLossPush, ReduceSumPush, SsimGradYPush, SsimGradYSpec, SsimMapYPush, SsimStatsXPush, TvLossPush};

/// Which rendered image a term reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channels {
    /// Feature channels `first .. first + count` (RGB is usually 0..3).
    Features { first: u32, count: u32 },
    Alpha,
    Depth,
}

/// The kind of a loss term.
pub enum LossKind {
    /// mean of weight * mask * |x - y|; weight and mask are [H,W] buffers (None: ones).
    L1 { weight: Option<Buffer>, mask: Option<Buffer> },
    /// mean of weight * mask * (x - y)^2 (with weight 0 in a loss: the MSE for PSNR).
    L2 { weight: Option<Buffer>, mask: Option<Buffer> },
    /// 1 - SSIM (11x11 Gaussian window, sigma 1.5, zero padding); with a weight map [H,W] the
    /// release's mean(w (1 - SSIM)) (its value is then 1 - that).
    Ssim { weight: Option<Buffer> },
    /// The release's NormalLoss on three channels of normals splatted on -1 against a [H,W,3]
    /// target in [0,1]: mean of (|u - w| + 1 - u . w) where both cover the pixel.
    Normal,
    /// The release's DepthLoss (scale-invariant log on min-max normalised depths) on one
    /// channel against a [H,W] target (0: invalid).
    DepthSilog,
    /// The release's TVReg (hand total variation) on the channels where the same render's
    /// alpha is above `threshold` (0.9): mean squared horizontal plus mean squared vertical
    /// difference between masked neighbours. It has no target (any buffer will do).
    Tv { threshold: f32 },
}

/// One weighted term: `weight * value` enters the total.
pub struct LossTerm {
    pub kind: LossKind,
    pub channels: Channels,
    /// [H,W,K] packed target.
    pub target: Buffer,
    pub weight: f32,
}

/// The release's image and mask terms (training and pose fits): 0.8 L1 and 0.2 (1 - SSIM) on
/// the render's colour (channels 0..3) against `rgb` [H,W,3], times `image_weight` (and the
/// per-pixel `pixel_weight` [H,W], the photo's seams, where given), then the mask L1 on alpha
/// against `mask` [H,W] at `mask_weight`.
pub fn image_and_mask_terms(rgb: &Buffer, mask: &Buffer, image_weight: f32, mask_weight: f32, pixel_weight: Option<&Buffer>) -> Vec<LossTerm> {
    let mut t = image_terms(Channels::Features { first: 0, count: 3 }, rgb, image_weight, pixel_weight);
    t.push(LossTerm { kind: LossKind::L1 { weight: None, mask: None }, channels: Channels::Alpha, target: mask.clone(), weight: mask_weight });
    t
}

/// The release's ImgLoss without LPIPS: 0.8 L1 and 0.2 (1 - SSIM) of `channels` against
/// `target` [H,W,3], times `weight`, per pixel times `pixel_weight` where given.
pub fn image_terms(channels: Channels, target: &Buffer, weight: f32, pixel_weight: Option<&Buffer>) -> Vec<LossTerm> {
    let pw = pixel_weight.cloned();
    vec![
        LossTerm { kind: LossKind::L1 { weight: pw.clone(), mask: None }, channels, target: target.clone(), weight: 0.8 * weight },
        LossTerm { kind: LossKind::Ssim { weight: pw }, channels, target: target.clone(), weight: 0.2 * weight },
    ]
}

/// The images a loss reads: features [H,W,C], alpha and depth [H,W].
pub struct Images<'a> {
    pub width: u32,
    pub height: u32,
    pub channels: u32,
    pub features: &'a Buffer,
    pub alpha: &'a Buffer,
    pub depth: &'a Buffer,
}

/// A weighted sum of loss terms over one image size.
pub struct Loss {
    dev: Device,
    width: u32,
    height: u32,
    terms: Vec<LossTerm>,
    /// [terms] unweighted values: L1 mean, and for SSIM terms the SSIM itself (loss is 1 - it).
    values: Buffer,
    /// A term's partial sums (one per invocation of its kernel), for the reduction.
    elems: Buffer,
    partial: Buffer,
    planes: Buffer,
    blurred: Buffer,
    /// The depth term's per-workgroup records (depth_silog).
    depth_partials: Buffer,
}

impl Loss {
    pub fn new(dev: &Device, width: u32, height: u32, terms: Vec<LossTerm>) -> Result<Loss> {
        let px = width as u64 * height as u64;
        let kmax = terms.iter().map(|t| count(t.channels) as u64).max().unwrap_or(1);
        for (i, t) in terms.iter().enumerate() {
            let want = px * count(t.channels) as u64 * 4;
            if t.target.size() < want && !matches!(t.kind, LossKind::Tv { .. }) {
                return Err(Error::Invalid(format!("loss term {i}: target holds {} bytes, {want} expected ([H,W,K] f32)", t.target.size())));
            }
        }
        Ok(Loss {
            dev: dev.clone(),
            width,
            height,
            values: Buffer::new(dev, "loss.values", terms.len().max(1) as u64 * 4)?,
            // Each term's sums: l1_loss, normal_loss and tv_loss one per 4 pixels (rounded up to
            // whole workgroups), ssim_map_y one per run of 16 rows.
            elems: Buffer::new(dev, "loss.elems", (px.div_ceil(1024) * 256).max(kmax * width as u64 * height.div_ceil(k::consts::ssim_map_y::MAP_RUN) as u64) * 4)?,
            // Two halves for the reduction's ping-pong, each room for the first level's sums.
            partial: Buffer::new(dev, "loss.partial", 2 * ((px * kmax).div_ceil(4096) * 4).next_multiple_of(16))?,
            // SSIM: its statistics blurred along x in `blurred`, the map's partials in `planes`.
            planes: Buffer::new(dev, "loss.planes", px * kmax * 3 * 4)?,
            blurred: Buffer::new(dev, "loss.blurred", px * kmax * 5 * 4)?,
            depth_partials: Buffer::new(dev, "loss.depth_partials", (k::consts::depth_silog::MAX_GROUPS * k::consts::depth_silog::RECORD * 4) as u64)?,
            terms,
        })
    }

    pub fn terms(&self) -> &[LossTerm] {
        &self.terms
    }

    /// Changes term `i`'s weight for the next recording (a frame's geometry weight).
    pub fn set_weight(&mut self, i: usize, weight: f32) {
        self.terms[i].weight = weight;
    }

    /// Each term's unweighted value (SSIM terms: the SSIM), after the recording ran.
    pub fn values(&self) -> Result<Vec<f32>> {
        self.values.read_vec(&self.dev, self.terms.len())
    }

    /// The weighted total `sum_i w_i * loss_i` (SSIM terms count as 1 - SSIM).
    pub fn total(&self) -> Result<f64> {
        Ok(self.weighted()?.iter().sum())
    }

    /// Each term as it enters `total`: `w_i * loss_i` (SSIM's as `w_i * (1 - SSIM)`).
    pub fn weighted(&self) -> Result<Vec<f64>> {
        let v = self.values()?;
        Ok(self.terms.iter().zip(&v).map(|(t, &x)| t.weight as f64 * if matches!(t.kind, LossKind::Ssim { .. }) { 1.0 - x as f64 } else { x as f64 }).collect())
    }

    /// Records every term on a forward render's images: zeroes `cot`, then adds each gradient.
    /// Terms at weight 0 other than L2 are skipped (value 0).
    pub fn record(&self, rec: &mut Recorder, pp: &Forward, cot: &Cotangents) -> Result<()> {
        self.record_images(rec, &Images { width: pp.width, height: pp.height, channels: pp.channels, features: &pp.features, alpha: &pp.alpha, depth: &pp.depth }, cot)
    }

    /// `record` on images that need not come from a render (the photo's seam term).
    pub fn record_images(&self, rec: &mut Recorder, pp: &Images, cot: &Cotangents) -> Result<()> {
        let (w, h, c) = (pp.width, pp.height, pp.channels);
        if (w, h) != (self.width, self.height) || (cot.width, cot.height, cot.channels) != (w, h, c) {
            return Err(Error::Invalid(format!("loss for {}x{} on a {w}x{h} frame", self.width, self.height)));
        }
        rec.stage("loss");
        rec.fill(&cot.features, 0);
        rec.fill(&cot.alpha, 0);
        rec.fill(&cot.depth, 0);
        // The backward leaves the depth image's terms out when no term reads it.
        let depth = self.terms.iter().any(|t| matches!(t.channels, Channels::Depth));
        cot.depth_cotangent.store(depth, std::sync::atomic::Ordering::Relaxed);
        let px = w * h;
        for (i, t) in self.terms.iter().enumerate() {
            // An L1 term that SSIM's gradient pass takes along (`fuses_l1`) is recorded there.
            if self.fuses_l1(i + 1) {
                continue;
            }
            // A term at weight 0 changes nothing (the photo's auxiliary terms, a missing map's
            // geometry term): skipped, its value 0. The MSE kept for PSNR is the exception.
            if t.weight == 0.0 && !matches!(t.kind, LossKind::L2 { .. }) {
                rec.update(&self.values, 4 * i as u64, bytemuck::bytes_of(&0f32));
                continue;
            }
            let (image, v_image, view) = match t.channels {
                Channels::Features { first, count } => {
                    if first + count > c || count == 0 {
                        return Err(Error::Invalid(format!("loss term {i}: channels {first}..{} of {c}", first + count)));
                    }
                    (&pp.features, &cot.features, ImageView { stride: c, offset: first, channels: count, pixels: px })
                }
                Channels::Alpha => (&pp.alpha, &cot.alpha, ImageView { stride: 1, offset: 0, channels: 1, pixels: px }),
                Channels::Depth => (&pp.depth, &cot.depth, ImageView { stride: 1, offset: 0, channels: 1, pixels: px }),
            };
            let n = px as u64 * view.channels as u64;
            let scale = t.weight / n as f32;
            match &t.kind {
                LossKind::L1 { weight, mask } | LossKind::L2 { weight, mask } => {
                    let push = L1LossPush {
                        image: image.gpu(),
                        target: t.target.gpu(),
                        weight: weight.as_ref().map_or(Default::default(), |b| b.gpu()),
                        mask: mask.as_ref().map_or(Default::default(), |b| b.gpu()),
                        v_image: v_image.gpu(),
                        terms: self.elems.gpu(),
                        view,
                        grad_scale: scale,
                        squared: matches!(t.kind, LossKind::L2 { .. }) as u32,
                    };
                    // In the texel layout an absent weight or mask binding holds the image.
                    let (wt, mk) = (weight.as_ref().unwrap_or(image), mask.as_ref().unwrap_or(image));
                    let texels = [Texels::floats(image), Texels::floats(&t.target), Texels::floats(wt), Texels::floats(mk)];
                    // The channel count as a specialization constant, so that the channel loop unrolls
                    // (`bench train-step --avatar --photo`'s l1_loss 0.87 of its time on Mesa
                    // 25.0.7, 0.80 on 22.3.6); a pipeline for each count up to 16.
                    let channels = if view.channels <= 16 { view.channels } else { 0 };
                    rec.dispatch_lane_texels_spec(&k::L1_LOSS_TEXELS, &push, &L1LossSpec { channels }, &texels, px as u64)?;
                    self.reduce(rec, sums(&k::L1_LOSS, px), n, i)?;
                }
                LossKind::Normal => {
                    if view.channels != 3 {
                        return Err(Error::Invalid(format!("loss term {i}: the normal loss takes 3 channels, given {}", view.channels)));
                    }
                    let push = NormalLossPush { image: image.gpu(), target: t.target.gpu(), v_image: v_image.gpu(), terms: self.elems.gpu(), view, grad_scale: scale, _pad: 0 };
                    rec.dispatch_lane_texels(&k::NORMAL_LOSS_TEXELS, &push, &[Texels::floats(image), Texels::floats(&t.target)], px as u64)?;
                    self.reduce(rec, sums(&k::NORMAL_LOSS, px), n, i)?;
                }
                LossKind::DepthSilog => {
                    if view.channels != 1 {
                        return Err(Error::Invalid(format!("loss term {i}: the depth loss takes 1 channel, given {}", view.channels)));
                    }
                    // Four stages (depth_silog): chunks' minima and maxima, their moments, the
                    // loss and each pixel's gradient, the shares through the minimum and maximum.
                    let groups = px.div_ceil(4096).clamp(1, k::consts::depth_silog::MAX_GROUPS);
                    // Each stage walks a chunk in strides of LOCAL: keep it under lavapipe's
                    // 65,535 loop iterations an invocation.
                    if px.div_ceil(groups * k::consts::depth_silog::LOCAL) > 60_000 {
                        return Err(Error::Invalid(format!("loss term {i}: the depth loss takes at most 61 million pixels, given {px}")));
                    }
                    let push = DepthSilogPush { image: image.gpu(), target: t.target.gpu(), v_image: v_image.gpu(), value: self.values.gpu_at(4 * i as u64), partials: self.depth_partials.gpu(), view, weight: t.weight, groups };
                    // The walks read texels where storage loads are lane loops (Mesa 22.3: 0.78
                    // of the storage kernel's time by the median of five pairs, 0.57-1.05).
                    let texels = [Texels::floats(image), Texels::floats(&t.target)];
                    for stage in 0..4 {
                        rec.dispatch_lane_texels_spec(&k::DEPTH_SILOG_TEXELS, &push, &DepthSilogSpec { stage }, &texels, if stage == 3 { 1 } else { groups as u64 })?;
                    }
                }
                LossKind::Tv { threshold } => {
                    let inv = |k: u32| if k == 0 { 0.0 } else { 1.0 / (view.channels * k) as f32 };
                    let push = TvLossPush {
                        image: image.gpu(),
                        alpha: pp.alpha.gpu(),
                        v_image: v_image.gpu(),
                        terms: self.elems.gpu(),
                        view,
                        width: w,
                        threshold: *threshold,
                        inv_nx: inv(h * (w - 1)),
                        inv_ny: inv((h - 1) * w),
                        weight: t.weight,
                        _pad: 0,
                    };
                    rec.dispatch_lane_texels(&k::TV_LOSS_TEXELS, &push, &[Texels::floats(image), Texels::floats(pp.alpha)], px as u64)?;
                    record_sum(rec, &self.elems, sums(&k::TV_LOSS, px) as u32, 1.0, &self.partial, &self.values, 4 * i as u64)?;
                }
                LossKind::Ssim { weight } => {
                    // The five statistics blurred along x into `blurred`; along y and the map,
                    // its partials into `planes`; those blurred along x into `blurred`; along y
                    // and the gradient (ssim_stats_x, ssim_map_y, blur, ssim_grad_y).
                    let wt = weight.as_ref().unwrap_or(&self.blurred);
                    // Texel fetches only where storage loads are lane loops (Mesa 22.3): on
                    // Mesa 25.0.7 the storage variants took the four SSIM kernels 48.6 -> 41.5 ms
                    // (`bench train-step --avatar`, PERSONA_KERNEL_STAGES=1; session 24), before
                    // the blur and ssim_grad_y read four floats a texel (`vec4_texels`).
                    let ssim_buffers = [image, &t.target, &self.planes, &self.blurred, wt];
                    let texels = rec.lane_texels(&ssim_buffers);
                    let stats = SsimStatsXPush { image: image.gpu(), target: t.target.gpu(), stats: self.blurred.gpu(), view, width: w, height: h };
                    let items = n / w as u64 * (w as u64).div_ceil(k::consts::ssim_stats_x::STATS_RUN as u64);
                    if texels {
                        rec.dispatch_texels(&k::SSIM_STATS_X_TEXELS, &stats, &Default::default(), &[Texels::floats(image), Texels::floats(&t.target)], items)?;
                    } else {
                        rec.dispatch(&stats, items)?;
                    }
                    let map = SsimMapYPush {
                        stats: self.blurred.gpu(),
                        weight: weight.as_ref().map_or(Default::default(), |b| b.gpu()),
                        map: self.elems.gpu(),
                        partials: self.planes.gpu(),
                        width: w,
                        height: h,
                        channels: view.channels,
                        weighted: weight.is_some() as u32,
                    };
                    // Two columns an invocation where the width is even (ssim_map_y, ssim_grad_y);
                    // in ssim_grad_y's texel variant four where it is a multiple of 4, each
                    // row's four partials one vec4 texel (`bench train-step --avatar` on Mesa
                    // 22.3.6: ssim_grad_y 0.70-1.00 of its time, median 0.80). ssim_map_y, with
                    // five statistics a row and so five times the state, went 1.3x slower so.
                    let columns = |run: u32, per: u32| view.channels as u64 * (w / per) as u64 * h.div_ceil(run) as u64;
                    let pairs = if w % 2 == 0 { 2 } else { 1 };
                    let items = columns(k::consts::ssim_map_y::MAP_RUN, pairs);
                    if texels {
                        rec.dispatch_texels(&k::SSIM_MAP_Y_TEXELS, &map, &Default::default(), &[Texels::floats(&self.blurred), Texels::floats(wt)], items)?;
                    } else {
                        rec.dispatch(&map, items)?;
                    }
                    // One sum of the map per invocation.
                    self.reduce(rec, items, n, i)?;
                    self.blur_x(rec, 3 * view.channels, &self.planes, &self.blurred)?;
                    // With the L1 term before it (the release's ImgLoss), its sums in `elems`.
                    let l1 = self.fuses_l1(i);
                    let grad = SsimGradYPush {
                        image: image.gpu(),
                        target: t.target.gpu(),
                        partials: self.blurred.gpu(),
                        weight: if l1 { weight.as_ref().map_or(Default::default(), |b| b.gpu()) } else { Default::default() },
                        v_image: v_image.gpu(),
                        l1_sums: if l1 { self.elems.gpu() } else { Default::default() },
                        view,
                        width: w,
                        height: h,
                        grad_scale: -scale,
                        l1_scale: if l1 { self.terms[i - 1].weight / n as f32 } else { 0.0 },
                    };
                    // The four-column texel variant on Mesa 25 as well (`vec4_texels`: 0.73-0.79
                    // of its time at three channels, the same at sixteen).
                    let grad_texels = rec.vec4_texels(&ssim_buffers, w % 4 == 0);
                    let (partials, _) = Texels::floats_from(&self.blurred, 0, grad_texels && w % 4 == 0);
                    let quad = (partials.floats_per_texel() == 4) as u32;
                    let items = columns(k::consts::ssim_grad_y::GRAD_RUN, if quad == 1 { 4 } else { pairs });
                    if grad_texels {
                        let t4 = [Texels::floats(image), Texels::floats(&t.target), partials, Texels::floats(wt)];
                        rec.dispatch_texels(&k::SSIM_GRAD_Y_TEXELS, &grad, &SsimGradYSpec { quad }, &t4, items)?;
                    } else {
                        rec.dispatch(&grad, items)?;
                    }
                    if l1 {
                        self.reduce(rec, items, n, i - 1)?;
                    }
                }
            }
        }
        Ok(())
    }

    /// The L1 terms that an SSIM term's gradient pass takes along (`fuses_l1`), at the current
    /// weights.
    pub fn fused_l1_terms(&self) -> Vec<usize> {
        (1..self.terms.len()).filter(|&i| self.fuses_l1(i)).map(|i| i - 1).collect()
    }

    /// Whether term `i` is an SSIM term whose gradient pass also takes term `i - 1`: an L1 term
    /// on the same channels, target and pixel weight, unmasked, both of non-zero weight (the
    /// release's ImgLoss, `image_terms`). The pass reads the image and target elements the L1
    /// kernel would read again, and adds both gradients in one read-modify-write.
    fn fuses_l1(&self, i: usize) -> bool {
        if i == 0 || i >= self.terms.len() {
            return false;
        }
        let (a, b) = (&self.terms[i - 1], &self.terms[i]);
        let same = |x: &Option<Buffer>, y: &Option<Buffer>| match (x, y) {
            (None, None) => true,
            (Some(x), Some(y)) => x.address() == y.address(),
            _ => false,
        };
        match (&a.kind, &b.kind) {
            (LossKind::L1 { weight: wa, mask: None }, LossKind::Ssim { weight: wb }) => {
                a.weight != 0.0 && b.weight != 0.0 && a.channels == b.channels && a.target.address() == b.target.address() && same(wa, wb)
            }
            _ => false,
        }
    }

    /// The separable blur's pass along x of `planes` planes, `src` into `dst`.
    fn blur_x(&self, rec: &mut Recorder, planes: u32, src: &Buffer, dst: &Buffer) -> Result<()> {
        // One invocation per run of `RUN` pixels of a row (blur.comp).
        let push = BlurPush { src: src.gpu(), dst: dst.gpu(), planes, width: self.width, height: self.height, _pad: 0 };
        let items = planes as u64 * self.height as u64 * self.width.div_ceil(k::consts::blur::RUN) as u64;
        // Four inputs a texel where rows start on one (blur.comp's VEC4; then on Mesa 25 as well).
        let (texels, _) = Texels::floats_from(src, 0, self.width.is_multiple_of(4));
        let vec4 = texels.floats_per_texel() == 4;
        if rec.vec4_texels(&[src, dst], vec4) {
            rec.dispatch_texels(&k::BLUR_TEXELS, &push, &BlurSpec { vec4: vec4 as u32 }, &[texels], items)
        } else {
            rec.dispatch(&push, items)
        }
    }

    /// The mean over `n` elements of a term whose kernel left `sums` partial sums in
    /// `elems`, into `values[term]`, in a fixed order.
    fn reduce(&self, rec: &mut Recorder, sums: u64, n: u64, term: usize) -> Result<()> {
        if n == 0 {
            return Err(Error::Invalid("loss over an empty image".into()));
        }
        record_sum(rec, &self.elems, sums as u32, 1.0 / n as f32, &self.partial, &self.values, 4 * term as u64)
    }
}

/// How many sums `kernel` (l1_loss, normal_loss, tv_loss) leaves for `px` pixels: one per
/// invocation of every workgroup it runs (each takes `items_per_group / 256` pixels).
fn sums(kernel: &k::Kernel, px: u32) -> u64 {
    (px as u64).div_ceil(kernel.items_per_group[0] as u64) * 256
}

/// Records `scale * sum(src[0..n])` into `dst` at byte `dst_offset`, in a fixed order (the same
/// bits every run); `partial` holds two halves of at least `ceil(n / 4096)` floats.
pub fn record_sum(rec: &mut Recorder, src: &Buffer, n: u32, scale: f32, partial: &Buffer, dst: &Buffer, dst_offset: u64) -> Result<()> {
    let mut from: (&Buffer, u64, u32) = (src, 0, n);
    let mut scale = scale;
    let half = partial.size() / 2;
    let mut ping = 0u64;
    loop {
        let blocks = from.2.div_ceil(k::REDUCE_SUM.items_per_group[0]);
        let last = blocks <= 1;
        let to = if last { (dst, dst_offset) } else { (partial, ping) };
        let push = ReduceSumPush { src: from.0.gpu_at(from.1), dst: to.0.gpu_at(to.1), n: from.2, scale, src_at: (from.1 / 4) as u32, _pad: 0 };
        rec.dispatch_lane_texels(&k::REDUCE_SUM_TEXELS, &push, &[Texels::floats(from.0)], from.2.max(1))?;
        if last {
            return Ok(());
        }
        from = (to.0, to.1, blocks);
        scale = 1.0;
        ping = if ping == 0 { half } else { 0 };
    }
}

fn count(c: Channels) -> u32 {
    match c {
        Channels::Features { count, .. } => count,
        Channels::Alpha | Channels::Depth => 1,
    }
}
