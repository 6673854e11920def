//! LPIPS v0.1 on the GPU, forward and backward in one recording: the two images through a
//! backbone as one batch (`conv_fwd` with ReLU, `maxpool_fwd`), each tapped layer through its
//! linear head (`lpips_head`, which also writes its gradient), the sum of the heads' spatial
//! means, and the gradient back to the rendered image (`conv_bwd`, `maxpool_bwd`,
//! `lpips_input_bwd`), added to its cotangent with the term's weight.
use super::loss::record_sum;
use crate::device::{Buffer, Device, Recorder, Texels};
use crate::{Error, Result};
use persona_kernels::lpips::{Layer, LpipsNet};
use persona_kernels::{
    self as k, BufferRef, ConvBwdPush, ConvRowsPush, ConvRowsSpec, Kernel, ConvFwdPush, ImageView, LpipsHeadPush, LpipsInputBwdPush, LpipsInputFwdPush, MaxpoolBwdPush, MaxpoolBwdSpec, MaxpoolFwdPush, MaxpoolFwdSpec,
};

pub use super::lpips_weights::LpipsWeights;

struct GpuConv {
    /// [Cin*k*k, Cout]: the forward's A, one output channel per column.
    weight: Buffer,
    /// [Cout*k*k, Cin]: the backward's A.
    weight_t: Buffer,
    bias: Buffer,
}

/// One layer as planned for a size: its input's shape and its output buffer.
struct Planned {
    layer: Layer,
    /// (channels, height, width) of its input.
    input: (u32, u32, u32),
    /// (channels, height, width) of its output.
    output: (u32, u32, u32),
    /// [2, C, H, W] output of both images (taps: none, they read the previous output).
    out: Option<Buffer>,
    /// [C, H, W] gradient of its input (image 0); for a tap, of the tapped tensor.
    grad_in: Option<Buffer>,
    conv: usize,
    tap: usize,
}

/// LPIPS for one image size and backbone.
pub struct Lpips {
    dev: Device,
    net: LpipsNet,
    width: u32,
    height: u32,
    convs: Vec<GpuConv>,
    lins: Vec<Buffer>,
    layers: Vec<Planned>,
    /// [2, 3, H, W] the backbone's input.
    input: Buffer,
    /// Gradient at the deepest tap ([C, H, W], masked).
    top: Buffer,
    /// [sum of tap pixels] each pixel's share of the distance.
    terms: Buffer,
    partial: Buffer,
    /// [1] f32 the distance, after the recording ran.
    value: Buffer,
    /// Stride-1 "same" convolutions (forward and input gradient) through `conv_rows`, the
    /// register tile for CPU devices, instead of the shared-memory tile.
    rows: bool,
}

/// The wide tile (128 rows) for products of more than 64 rows, else the narrow one (32): a
/// 64-row product on the wide tile would leave half of it idle.
fn conv_kernel<'a>(rows: u32, wide: &'a Kernel, narrow: &'a Kernel) -> &'a Kernel {
    if rows > 64 { wide } else { narrow }
}

fn conv_groups_ok(cols: u64, what: &str) -> Result<()> {
    if cols.div_ceil(persona_kernels::CONV_FWD.items_per_group[0] as u64) > 65535 {
        return Err(Error::Invalid(format!("LPIPS: {what} has {cols} pixel columns, more than one dispatch covers (4,194,240); use a smaller image")));
    }
    Ok(())
}

impl Lpips {
    pub fn new(dev: &Device, weights: &LpipsWeights, width: u32, height: u32) -> Result<Lpips> {
        let net = weights.net;
        if net.sizes(height, width).is_none() {
            return Err(Error::Invalid(format!("LPIPS-{}: a {width}x{height} image is too small (at least {m}x{m})", net.name(), m = net.min_size())));
        }
        let mut convs = Vec::new();
        for (c, (w, b)) in net.convs().iter().zip(&weights.convs) {
            // conv_bwd divides by the stride with shifts.
            assert!(c.stride.is_power_of_two());
            let (kk, cin, cout) = ((c.ksize * c.ksize) as usize, c.cin as usize, c.cout as usize);
            let mut fwd = vec![0f32; w.len()];
            let mut bwd = vec![0f32; w.len()];
            for co in 0..cout {
                for ci in 0..cin {
                    for t in 0..kk {
                        let v = w[(co * cin + ci) * kk + t];
                        fwd[(ci * kk + t) * cout + co] = v;
                        bwd[(co * kk + t) * cin + ci] = v;
                    }
                }
            }
            convs.push(GpuConv {
                weight: Buffer::from_slice(dev, "lpips.weight", &fwd)?,
                weight_t: Buffer::from_slice(dev, "lpips.weight_t", &bwd)?,
                bias: Buffer::from_slice(dev, "lpips.bias", b)?,
            });
        }
        let lins = weights.lins.iter().map(|l| Buffer::from_slice(dev, "lpips.lin", l)).collect::<Result<Vec<_>>>()?;
        let mut layers = Vec::new();
        let (mut shape, mut conv, mut tap, mut tap_px) = ((3u32, height, width), 0, 0, 0u64);
        let px = |s: (u32, u32, u32)| s.0 as u64 * s.1 as u64 * s.2 as u64;
        for (layer, &(h, w)) in net.layers().into_iter().zip(&net.sizes(height, width).unwrap()) {
            let output = match layer {
                Layer::Conv(c) => (c.cout, h, w),
                _ => (shape.0, h, w),
            };
            let out = match layer {
                Layer::Tap => None,
                _ => {
                    conv_groups_ok(2 * h as u64 * w as u64, "a layer")?;
                    Some(Buffer::new(dev, "lpips.act", 2 * px(output) * 4)?)
                }
            };
            if let Layer::Tap = layer {
                tap_px += h as u64 * w as u64;
            }
            let grad_in = match layer {
                Layer::Tap => None,
                _ => Some(Buffer::new(dev, "lpips.grad", px(shape) * 4)?),
            };
            layers.push(Planned { layer, input: shape, output, out, grad_in, conv, tap });
            match layer {
                Layer::Conv(_) => conv += 1,
                Layer::Tap => tap += 1,
                Layer::Pool { .. } => {}
            }
            shape = output;
        }
        Ok(Lpips {
            dev: dev.clone(),
            net,
            width,
            height,
            convs,
            lins,
            input: Buffer::new(dev, "lpips.input", 2 * 3 * width as u64 * height as u64 * 4)?,
            top: Buffer::new(dev, "lpips.top", px(shape) * 4)?,
            terms: Buffer::new(dev, "lpips.terms", tap_px * 4)?,
            partial: Buffer::new(dev, "lpips.partial", 2 * (tap_px.div_ceil(4096) * 4).next_multiple_of(16))?,
            value: Buffer::new(dev, "lpips.value", 16)?,
            layers,
            rows: dev.info().cpu_layouts,
        })
    }

    /// The same LPIPS with the stride-1 convolutions on `conv_rows` (the default on a CPU
    /// device) or on the shared-memory tile (a GPU's): both give the same values, so tests run
    /// both on any device.
    pub fn with_row_kernel(mut self, rows: bool) -> Lpips {
        self.rows = rows;
        self
    }

    /// The `conv_rows` kernel for a convolution of this shape producing `channels` channels,
    /// if it takes it: stride 1, output the input's size, on a device whose subgroups
    /// broadcast; the narrow variant (4 channels per workgroup) for channel counts that are
    /// not whole workgroups of 32 (the first layer's input gradient: 3).
    fn rows_kernel(&self, c: &persona_kernels::lpips::ConvShape, channels: u32) -> Option<&'static Kernel> {
        let i = self.dev.info();
        // A subgroup within a workgroup (64 invocations): the broadcasts read only its lanes.
        let fits = self.rows && i.subgroup_broadcast && (1..=64).contains(&i.subgroup_size) && c.stride == 1 && 2 * c.pad + 1 == c.ksize;
        let wide = channels % k::CONV_ROWS.items_per_group[1] == 0;
        fits.then_some(if wide { &k::CONV_ROWS } else { &k::CONV_ROWS_NARROW })
    }

    /// Records a `conv_rows` kernel over `push.batch` images (`new` has checked that the
    /// layer's dispatch fits: the shared-memory tile needs more workgroups than this one).
    fn record_rows(&self, rec: &mut Recorder, kernel: &Kernel, push: ConvRowsPush, ksize: u32) -> Result<()> {
        let segs = push.width.div_ceil(k::consts::conv_rows::NP) * push.height * push.batch;
        // Pairs of inputs where rows start at even offsets, pairs of weights where no
        // workgroup's channels pass cout (channel counts in whole workgroups: MR is even).
        let pairs = (push.width % 2 == 0) as u32;
        let wpairs = (push.cout % kernel.items_per_group[1] == 0) as u32;
        let spec = ConvRowsSpec { ks: ksize, sg: self.dev.info().subgroup_size, pairs, wpairs, wvec4: 0, ivec4: 0 };
        // The input as texels where its buffer fits the device's texel limit (a gather per
        // eight lanes on lavapipe instead of a loop over them), and the weights as vec4 texels
        // where a tap's four channels are one (cout a multiple of 4, the array on a vec4).
        let input = rec.buffer_at(push.input_.address()).filter(|b| b.fits_texel_view());
        let weights = rec.buffer_at(push.weight.address()).filter(|b| b.fits_texel_view());
        if let (Some(buf), Some(wbuf)) = (input, weights) {
            let texels = if kernel.name() == k::CONV_ROWS_NARROW.name() { &k::CONV_ROWS_NARROW_TEXELS } else { &k::CONV_ROWS_TEXELS };
            let w_off = push.weight.address() - wbuf.address();
            // Where broadcasts are loops over the lanes (Mesa 22.3: LPIPS twice as fast);
            // Mesa 25's broadcasts beat the vec4 fetches (4.9 against 7.5 s for `bench lpips`).
            let wvec4 = (self.dev.info().lane_loops && push.cout % 4 == 0 && w_off % 16 == 0) as u32;
            // The input as vec4 texels where rows start on a vec4 (a fetch of four floats
            // costs about what one of a float does on lavapipe).
            let (in_texels, in_at) = Texels::floats_from(&buf, push.input_.address() - buf.address(), push.width % 4 == 0);
            let push = ConvRowsPush { in_at, w_at: (w_off / 16) as u32, ..push };
            let spec = ConvRowsSpec { wvec4, ivec4: (in_texels.floats_per_texel() == 4) as u32, ..spec };
            return rec.dispatch_texels(texels, &push, &spec, &[in_texels, Texels::vec4s(&wbuf)], (segs, push.cout));
        }
        rec.dispatch_kernel(kernel, &push, &spec, (segs, push.cout))
    }

    pub fn net(&self) -> LpipsNet {
        self.net
    }

    /// The distance, after the recording ran.
    pub fn value(&self) -> Result<f32> {
        Ok(self.value.read_vec::<f32>(&self.dev, 1)?[0])
    }

    /// [1] f32 where the recording leaves the distance.
    pub fn value_buffer(&self) -> &Buffer {
        &self.value
    }

    /// Multiply-adds of the forward (both images) and of the backward (image 0).
    pub fn macs(&self) -> (u64, u64) {
        let mut fwd = 0;
        for l in &self.layers {
            if let Layer::Conv(c) = l.layer {
                fwd += 2 * c.macs(l.output.1, l.output.2);
            }
        }
        (fwd, fwd / 2)
    }

    /// LPIPS(a, b) for two [H,W,3] images in [0,1] in one recording, and d/da when asked.
    pub fn compute(&self, a: &[f32], b: &[f32], grad: bool) -> Result<(f32, Option<Vec<f32>>)> {
        let n = 3 * self.width as usize * self.height as usize;
        if a.len() != n || b.len() != n {
            return Err(Error::Invalid(format!("LPIPS for {}x{}: images of {} and {} values, {n} expected", self.width, self.height, a.len(), b.len())));
        }
        let dev = &self.dev;
        let (img, target) = (Buffer::from_slice(dev, "lpips.a", a)?, Buffer::from_slice(dev, "lpips.b", b)?);
        let v = if grad { Some(Buffer::from_slice(dev, "lpips.v_a", &vec![0f32; n])?) } else { None };
        let mut rec = dev.recorder()?;
        let view = ImageView { stride: 3, offset: 0, channels: 3, pixels: self.width * self.height };
        self.record(&mut rec, &img, view, &target, v.as_ref().map(|v| (v, 1.0)))?;
        rec.submit()?;
        let g = v.map(|v| v.read_vec::<f32>(dev, n)).transpose()?;
        Ok((self.value()?, g))
    }

    /// Records LPIPS(image at `view`, target [H,W,3]); with `grad = Some((v_image, weight))`
    /// also adds weight * d LPIPS / d image into `v_image` (the image's layout).
    pub fn record(&self, rec: &mut Recorder, image: &Buffer, view: ImageView, target: &Buffer, grad: Option<(&Buffer, f32)>) -> Result<()> {
        self.record_scaled(rec, image, view, target, grad, None)
    }

    /// `record` with the gradient's weight also multiplied by `factor[0]` ([1] f32, written
    /// earlier in the recording) where given.
    pub fn record_scaled(&self, rec: &mut Recorder, image: &Buffer, view: ImageView, target: &Buffer, grad: Option<(&Buffer, f32)>, factor: Option<&Buffer>) -> Result<()> {
        let px = self.width * self.height;
        if view.pixels != px || view.channels != 3 || view.offset + 3 > view.stride {
            return Err(Error::Invalid(format!("LPIPS for {}x{} RGB, given {} pixels of {} channels", self.width, self.height, view.pixels, view.channels)));
        }
        if target.size() < px as u64 * 12 {
            return Err(Error::Invalid(format!("LPIPS target holds {} bytes, {} expected ([H,W,3] f32)", target.size(), px as u64 * 12)));
        }
        rec.stage("lpips_input");
        rec.dispatch(&LpipsInputFwdPush { image: image.gpu(), target: target.gpu(), batch: self.input.gpu(), view }, px)?;
        let (want_grad, weight) = grad.map_or((false, 0.0), |(_, w)| (true, w));
        let mut x = &self.input;
        let mut tap_offset = 0u64;
        let n = self.layers.len();
        for (li, l) in self.layers.iter().enumerate() {
            let (ci, h, w) = l.input;
            let (co, ho, wo) = l.output;
            match l.layer {
                Layer::Conv(c) => {
                    let g = &self.convs[l.conv];
                    let out = l.out.as_ref().unwrap();
                    let push = ConvFwdPush {
                        input_: x.gpu(), weight: g.weight.gpu(), bias: g.bias.gpu(), output_: out.gpu(),
                        batch: 2, cin: ci, cout: co, height: h, width: w, out_h: ho, out_w: wo, ksize: c.ksize, stride: c.stride, pad: c.pad,
                    };
                    rec.stage("conv_fwd");
                    if let Some(kernel) = self.rows_kernel(&c, co) {
                        let push = ConvRowsPush {
                            input_: x.gpu(), weight: g.weight.gpu(), bias: g.bias.gpu(), act: Default::default(), output_: out.gpu(),
                            batch: 2, cin: ci, cout: co, height: h, width: w, flip: 0, bias_relu: 1, accumulate: 0, mask: 0, in_at: 0, w_at: 0, _tail: [0; 4],
                        };
                        self.record_rows(rec, kernel, push, c.ksize)?;
                    } else {
                        rec.dispatch_kernel(conv_kernel(co, &k::CONV_FWD, &k::CONV_FWD_NARROW), &push, &Default::default(), (2 * ho * wo, co))?;
                    }
                    x = out;
                }
                Layer::Pool { ksize, stride } => {
                    let out = l.out.as_ref().unwrap();
                    let push = MaxpoolFwdPush { input_: x.gpu(), output_: out.gpu(), planes: 2 * ci, height: h, width: w, out_h: ho, out_w: wo, ksize, stride, _pad: 0 };
                    rec.stage("maxpool_fwd");
                    rec.dispatch_lane_texels_spec(&k::MAXPOOL_FWD_TEXELS, &push, &MaxpoolFwdSpec { ks: ksize }, &[Texels::floats(x)], 2 * co as u64 * ho as u64 * wo as u64)?;
                    x = out;
                }
                Layer::Tap => {
                    let p = h * w;
                    let grad = if li + 1 == n { &self.top } else { self.layers[li + 1].grad_in.as_ref().unwrap() };
                    let push = LpipsHeadPush {
                        feat: x.gpu(), lin: self.lins[l.tap].gpu(), terms: self.terms.gpu_at(tap_offset * 4), grad: grad.gpu(), factor: factor.map_or(Default::default(), |b| b.gpu()),
                        channels: ci, pixels: p, grad_scale: weight, mask: (li + 1 == n) as u32, want_grad: want_grad as u32, _pad: 0,
                    };
                    rec.stage("lpips_head");
                    rec.dispatch_lane_texels(&k::LPIPS_HEAD_TEXELS, &push, &[Texels::floats(x), Texels::floats(&self.lins[l.tap])], p)?;
                    tap_offset += p as u64;
                }
            }
        }
        rec.stage("lpips_sum");
        record_sum(rec, &self.terms, tap_offset as u32, 1.0, &self.partial, &self.value, 0)?;
        let Some((v_image, _)) = grad else { return Ok(()) };
        // The gradient of layer li's output is the gradient of the next non-tap layer's input.
        let grad_of_output = |li: usize| -> &Buffer {
            let j = if li + 1 < n && self.layers[li + 1].layer == Layer::Tap { li + 2 } else { li + 1 };
            if j >= n { &self.top } else { self.layers[j].grad_in.as_ref().unwrap() }
        };
        for li in (0..n).rev() {
            let l = &self.layers[li];
            let (ci, h, w) = l.input;
            let (co, ho, wo) = l.output;
            let after_tap = li > 0 && self.layers[li - 1].layer == Layer::Tap;
            let input = if li == 0 { &self.input } else { self.layers[..li].iter().rev().find_map(|p| p.out.as_ref()).unwrap() };
            let Some(grad_in) = l.grad_in.as_ref() else { continue };
            match l.layer {
                Layer::Conv(c) => {
                    let relu_input = li > 0 && matches!(self.layers[li - 1].layer, Layer::Conv(_) | Layer::Tap);
                    let push = ConvBwdPush {
                        grad_out: grad_of_output(li).gpu(), weight_t: self.convs[l.conv].weight_t.gpu(), act: input.gpu(), grad_in: grad_in.gpu(),
                        cin: ci, cout: co, height: h, width: w, out_h: ho, out_w: wo, ksize: c.ksize, stride: c.stride, pad: c.pad,
                        accumulate: after_tap as u32, mask: relu_input as u32, _pad: 0,
                    };
                    rec.stage("conv_bwd");
                    if let Some(kernel) = self.rows_kernel(&c, ci) {
                        // The transposed convolution: the output's gradient convolved with the
                        // flipped taps, channels swapped (weight_t's layout).
                        let push = ConvRowsPush {
                            input_: grad_of_output(li).gpu(), weight: self.convs[l.conv].weight_t.gpu(), bias: Default::default(), act: input.gpu(), output_: grad_in.gpu(),
                            batch: 1, cin: co, cout: ci, height: h, width: w, flip: 1, bias_relu: 0, accumulate: after_tap as u32, mask: relu_input as u32, in_at: 0, w_at: 0, _tail: [0; 4],
                        };
                        self.record_rows(rec, kernel, push, c.ksize)?;
                    } else {
                        // A first layer (3 channels) without a tile; the others on the tile.
                        let kernel = if ci <= 4 { &k::CONV_BWD_DIRECT } else { conv_kernel(ci, &k::CONV_BWD, &k::CONV_BWD_NARROW) };
                        rec.dispatch_kernel(kernel, &push, &Default::default(), (h * w, ci))?;
                    }
                }
                Layer::Pool { ksize, stride } => {
                    let push = MaxpoolBwdPush {
                        input_: input.gpu(), grad_out: grad_of_output(li).gpu(), grad_in: grad_in.gpu(),
                        planes: ci, height: h, width: w, out_h: ho, out_w: wo, ksize, stride, accumulate: after_tap as u32,
                    };
                    rec.stage("maxpool_bwd");
                    if ksize == stride {
                        // Windows that do not overlap (VGG's): one invocation a window's cell.
                        let cells = ci as u64 * h.div_ceil(ksize) as u64 * w.div_ceil(ksize) as u64;
                        rec.dispatch_kernel(&k::MAXPOOL_BWD_WINDOWS, &push, &MaxpoolBwdSpec { ks: ksize }, cells)?;
                    } else {
                        rec.dispatch(&push, ci as u64 * h as u64 * w as u64)?;
                    }
                }
                Layer::Tap => {}
            }
        }
        rec.stage("lpips_input_bwd");
        let push = LpipsInputBwdPush { grad_batch: self.layers[0].grad_in.as_ref().unwrap().gpu(), v_image: v_image.gpu(), view };
        rec.dispatch(&push, px)?;
        Ok(())
    }
}
