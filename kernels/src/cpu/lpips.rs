//! CPU twin of the LPIPS kernels (`lpips_input_*`, `conv_*`, `maxpool_*`, `lpips_head`), f64,
//! on planar [C,H,W] tensors; `lpips` chains them as the GPU pass does, forward and backward.
use crate::lpips::{out_size, ConvShape, Layer, LpipsNet};

pub const SHIFT: [f64; 3] = [-0.030, -0.088, -0.188];
pub const SCALE: [f64; 3] = [0.458, 0.448, 0.450];
pub const EPS: f64 = 1e-10;

/// A backbone's weights: per convolution [Cout, Cin, k, k] and [Cout]; per tap [C].
#[derive(Clone, Debug)]
pub struct Weights {
    pub net: LpipsNet,
    pub convs: Vec<(Vec<f64>, Vec<f64>)>,
    pub lins: Vec<Vec<f64>>,
}

/// One image in [0,1] ([3,H,W]) to the backbone's input.
pub fn input_fwd(img: &[f64]) -> Vec<f64> {
    let p = img.len() / 3;
    (0..3 * p).map(|i| (2.0 * img[i] - 1.0 - SHIFT[i / p]) / SCALE[i / p]).collect()
}

/// The backbone input's gradient back to the [0,1] image.
pub fn input_bwd(g: &[f64]) -> Vec<f64> {
    let p = g.len() / 3;
    (0..3 * p).map(|i| g[i] * 2.0 / SCALE[i / p]).collect()
}

/// ReLU(bias + W * x) for x [Cin,H,W]; returns [Cout,Ho,Wo].
pub fn conv_fwd(x: &[f64], h: u32, w: u32, c: &ConvShape, weight: &[f64], bias: &[f64]) -> (Vec<f64>, u32, u32) {
    let (ho, wo) = (out_size(h, c.ksize, c.stride, c.pad).unwrap(), out_size(w, c.ksize, c.stride, c.pad).unwrap());
    let (h, w, k) = (h as i64, w as i64, c.ksize as usize);
    let mut out = vec![0.0; (c.cout * ho * wo) as usize];
    for co in 0..c.cout as usize {
        for oy in 0..ho as usize {
            for ox in 0..wo as usize {
                let mut s = bias[co];
                for ci in 0..c.cin as usize {
                    for ky in 0..k {
                        for kx in 0..k {
                            let iy = (oy * c.stride as usize + ky) as i64 - c.pad as i64;
                            let ix = (ox * c.stride as usize + kx) as i64 - c.pad as i64;
                            if iy >= 0 && iy < h && ix >= 0 && ix < w {
                                s += weight[((co * c.cin as usize + ci) * k + ky) * k + kx] * x[(ci as i64 * h * w + iy * w + ix) as usize];
                            }
                        }
                    }
                }
                out[(co * ho as usize + oy) * wo as usize + ox] = s.max(0.0);
            }
        }
    }
    (out, ho, wo)
}

/// d loss / d input of a convolution from g = d loss / d pre-ReLU output ([Cout,Ho,Wo]),
/// plus `add` when given, times the ReLU mask of `act` when given.
pub fn conv_bwd(g: &[f64], h: u32, w: u32, c: &ConvShape, weight: &[f64], add: Option<&[f64]>, act: Option<&[f64]>) -> Vec<f64> {
    let (ho, wo) = (out_size(h, c.ksize, c.stride, c.pad).unwrap() as usize, out_size(w, c.ksize, c.stride, c.pad).unwrap() as usize);
    let (hw, k) = ((h * w) as usize, c.ksize as usize);
    let mut d = add.map_or(vec![0.0; c.cin as usize * hw], |a| a.to_vec());
    for co in 0..c.cout as usize {
        for oy in 0..ho {
            for ox in 0..wo {
                let gv = g[(co * ho + oy) * wo + ox];
                for ci in 0..c.cin as usize {
                    for ky in 0..k {
                        for kx in 0..k {
                            let iy = (oy * c.stride as usize + ky) as i64 - c.pad as i64;
                            let ix = (ox * c.stride as usize + kx) as i64 - c.pad as i64;
                            if iy >= 0 && iy < h as i64 && ix >= 0 && ix < w as i64 {
                                d[ci * hw + iy as usize * w as usize + ix as usize] += weight[((co * c.cin as usize + ci) * k + ky) * k + kx] * gv;
                            }
                        }
                    }
                }
            }
        }
    }
    if let Some(a) = act {
        mask(&mut d, a);
    }
    d
}

fn mask(d: &mut [f64], act: &[f64]) {
    for (v, a) in d.iter_mut().zip(act) {
        if !(*a > 0.0) {
            *v = 0.0;
        }
    }
}

/// Max-pool of [C,H,W]; also each output's argmax (index into the plane).
pub fn maxpool_fwd(x: &[f64], c: u32, h: u32, w: u32, ksize: u32, stride: u32) -> (Vec<f64>, Vec<usize>, u32, u32) {
    let (ho, wo) = (out_size(h, ksize, stride, 0).unwrap(), out_size(w, ksize, stride, 0).unwrap());
    let mut out = vec![0.0; (c * ho * wo) as usize];
    let mut arg = vec![0; out.len()];
    for p in 0..c as usize {
        for oy in 0..ho as usize {
            for ox in 0..wo as usize {
                let (y0, x0) = (oy * stride as usize, ox * stride as usize);
                let mut best = (x[p * (h * w) as usize + y0 * w as usize + x0], y0 * w as usize + x0);
                for ky in 0..ksize as usize {
                    for kx in 0..ksize as usize {
                        let at = (y0 + ky) * w as usize + x0 + kx;
                        let v = x[p * (h * w) as usize + at];
                        if v > best.0 {
                            best = (v, at);
                        }
                    }
                }
                let o = (p * ho as usize + oy) * wo as usize + ox;
                out[o] = best.0;
                arg[o] = best.1;
            }
        }
    }
    (out, arg, ho, wo)
}

/// Routes g ([C,Ho,Wo]) to the argmaxes, adds `add`, masks by the pool's input (a ReLU output).
pub fn maxpool_bwd(g: &[f64], arg: &[usize], x: &[f64], c: u32, h: u32, w: u32, add: Option<&[f64]>) -> Vec<f64> {
    let hw = (h * w) as usize;
    let mut d = add.map_or(vec![0.0; c as usize * hw], |a| a.to_vec());
    let per = g.len() / c as usize;
    for (o, &gv) in g.iter().enumerate() {
        d[(o / per) * hw + arg[o]] += gv;
    }
    mask(&mut d, x);
    d
}

/// One tap: the layer's share of the distance and grad_scale times its gradient w.r.t. f0
/// (masked by f0 > 0 when `masked`); f0, f1 are [C,P].
pub fn head(f0: &[f64], f1: &[f64], lin: &[f64], grad_scale: f64, masked: bool) -> (f64, Vec<f64>) {
    let c = lin.len();
    let p = f0.len() / c;
    let mut value = 0.0;
    let mut grad = vec![0.0; c * p];
    for q in 0..p {
        let r0 = (0..c).map(|k| f0[k * p + q].powi(2)).sum::<f64>().sqrt();
        let r1 = (0..c).map(|k| f1[k * p + q].powi(2)).sum::<f64>().sqrt();
        let (n0, n1) = (1.0 / (r0 + EPS), 1.0 / (r1 + EPS));
        let d: Vec<f64> = (0..c).map(|k| f0[k * p + q] * n0 - f1[k * p + q] * n1).collect();
        value += (0..c).map(|k| lin[k] * d[k] * d[k]).sum::<f64>() / p as f64;
        // share = sum_k w_k d_k^2 / P; d share / d u_k = 2 w_k d_k / P.
        let gu: Vec<f64> = (0..c).map(|k| 2.0 * lin[k] * d[k] / p as f64).collect();
        let dot: f64 = (0..c).map(|k| gu[k] * f0[k * p + q]).sum();
        let kk = if r0 > 0.0 { dot * n0 * n0 / r0 } else { 0.0 };
        for k in 0..c {
            let a = f0[k * p + q];
            let mut g = gu[k] * n0 - a * kk;
            if masked && !(a > 0.0) {
                g = 0.0;
            }
            grad[k * p + q] = grad_scale * g;
        }
    }
    (value, grad)
}

/// LPIPS(a, b) for [3,H,W] images in [0,1], and d LPIPS / d a.
pub fn lpips(wt: &Weights, a: &[f64], b: &[f64], h: u32, w: u32) -> (f64, Vec<f64>) {
    let layers = wt.net.layers();
    // Forward: each layer's input (image 0) and shape, the pools' argmaxes, each tap's gradient.
    let (mut x0, mut x1) = (input_fwd(a), input_fwd(b));
    let (mut ch, mut hh, mut ww) = (3u32, h, w);
    let mut inputs: Vec<(Vec<f64>, u32, u32, u32)> = Vec::new();
    let mut args: Vec<Vec<usize>> = Vec::new();
    let mut taps: Vec<Vec<f64>> = Vec::new();
    let (mut conv_i, mut value) = (0, 0.0);
    for (li, l) in layers.iter().enumerate() {
        inputs.push((x0.clone(), ch, hh, ww));
        args.push(Vec::new());
        taps.push(Vec::new());
        match *l {
            Layer::Conv(c) => {
                let (wv, bv) = &wt.convs[conv_i];
                let (y0, ho, wo) = conv_fwd(&x0, hh, ww, &c, wv, bv);
                x1 = conv_fwd(&x1, hh, ww, &c, wv, bv).0;
                x0 = y0;
                (ch, hh, ww) = (c.cout, ho, wo);
                conv_i += 1;
            }
            Layer::Pool { ksize, stride } => {
                let (y0, arg, ho, wo) = maxpool_fwd(&x0, ch, hh, ww, ksize, stride);
                x1 = maxpool_fwd(&x1, ch, hh, ww, ksize, stride).0;
                x0 = y0;
                args[li] = arg;
                (hh, ww) = (ho, wo);
            }
            Layer::Tap => {
                let tap = layers[..li].iter().filter(|l| matches!(l, Layer::Tap)).count();
                // The deepest tap has no layer after it to apply its ReLU mask.
                let (v, g) = head(&x0, &x1, &wt.lins[tap], 1.0, li + 1 == layers.len());
                value += v;
                taps[li] = g;
            }
        }
    }
    // Backward, layer by layer from the deepest: a layer after a tap adds the tap's gradient
    // and masks by its input, as the GPU's backward kernels do.
    let mut d = taps.last().cloned().unwrap();
    for li in (0..layers.len() - 1).rev() {
        let (input, c, h, w) = &inputs[li];
        let after_tap = li > 0 && layers[li - 1] == Layer::Tap;
        let add = if after_tap { Some(&taps[li - 1][..]) } else { None };
        match layers[li] {
            Layer::Conv(cs) => {
                let conv = layers[..li].iter().filter(|l| matches!(l, Layer::Conv(_))).count();
                let relu_input = li > 0 && matches!(layers[li - 1], Layer::Conv(_) | Layer::Tap);
                d = conv_bwd(&d, *h, *w, &cs, &wt.convs[conv].0, add, relu_input.then_some(&input[..]));
            }
            Layer::Pool { .. } => d = maxpool_bwd(&d, &args[li], input, *c, *h, *w, add),
            Layer::Tap => {}
        }
    }
    (value, input_bwd(&d))
}
