//! CPU twins of the image losses (`l1_loss`, `ssim_*`), f64, on [H,W,C] images.
//! SSIM is 3DGS's: per channel, 11x11 Gaussian window (sigma 1.5, normalised), zero padding
//! ("same" size), C1 = 0.01^2, C2 = 0.03^2, mean over channels and pixels.

pub const SSIM_RADIUS: usize = 5;
pub const SSIM_C1: f64 = 0.01 * 0.01;
pub const SSIM_C2: f64 = 0.03 * 0.03;

/// The normalised 11-tap Gaussian (sigma 1.5); the 2D window is its outer product.
pub fn ssim_window() -> [f64; 11] {
    let mut w = [0.0; 11];
    for (i, v) in w.iter_mut().enumerate() {
        let d = i as f64 - SSIM_RADIUS as f64;
        *v = (-d * d / (2.0 * 1.5 * 1.5)).exp();
    }
    let s: f64 = w.iter().sum();
    w.map(|v| v / s)
}

/// Separable zero-padded blur of one [H,W] plane.
pub fn blur(plane: &[f64], h: usize, w: usize) -> Vec<f64> {
    let k = ssim_window();
    let r = SSIM_RADIUS as isize;
    let mut tmp = vec![0.0; h * w];
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (t, kv) in k.iter().enumerate() {
                let xx = x as isize + t as isize - r;
                if xx >= 0 && (xx as usize) < w {
                    s += kv * plane[y * w + xx as usize];
                }
            }
            tmp[y * w + x] = s;
        }
    }
    let mut out = vec![0.0; h * w];
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (t, kv) in k.iter().enumerate() {
                let yy = y as isize + t as isize - r;
                if yy >= 0 && (yy as usize) < h {
                    s += kv * tmp[yy as usize * w + x];
                }
            }
            out[y * w + x] = s;
        }
    }
    out
}

fn plane(img: &[f64], h: usize, w: usize, c: usize, ch: usize) -> Vec<f64> {
    (0..h * w).map(|p| img[p * c + ch]).collect()
}

/// SSIM of `x` against `y` ([H,W,C]) and its gradient d SSIM / d x ([H,W,C]); also the map.
pub fn ssim(x: &[f64], y: &[f64], h: usize, w: usize, c: usize) -> (f64, Vec<f64>, Vec<f64>) {
    ssim_weighted(x, y, None, h, w, c)
}

/// `ssim` with a per-pixel weight map `weight` [H,W] on the SSIM map (the photo's seams): the
/// map is 1 - w (1 - SSIM), so 1 - the value is the release's mean(w (1 - SSIM)); the
/// gradient is the value's. Without a weight it is `ssim`.
pub fn ssim_weighted(x: &[f64], y: &[f64], weight: Option<&[f64]>, h: usize, w: usize, c: usize) -> (f64, Vec<f64>, Vec<f64>) {
    let n = (h * w * c) as f64;
    let mut grad = vec![0.0; h * w * c];
    let mut map = vec![0.0; h * w * c];
    let mut total = 0.0;
    for ch in 0..c {
        let xp = plane(x, h, w, c, ch);
        let yp = plane(y, h, w, c, ch);
        let mx = blur(&xp, h, w);
        let my = blur(&yp, h, w);
        let exx = blur(&xp.iter().map(|v| v * v).collect::<Vec<_>>(), h, w);
        let eyy = blur(&yp.iter().map(|v| v * v).collect::<Vec<_>>(), h, w);
        let exy = blur(&xp.iter().zip(&yp).map(|(a, b)| a * b).collect::<Vec<_>>(), h, w);
        let (mut d_mu, mut d_exx, mut d_exy) = (vec![0.0; h * w], vec![0.0; h * w], vec![0.0; h * w]);
        for q in 0..h * w {
            let (ux, uy) = (mx[q], my[q]);
            let sxx = exx[q] - ux * ux;
            let syy = eyy[q] - uy * uy;
            let sxy = exy[q] - ux * uy;
            let a = 2.0 * ux * uy + SSIM_C1;
            let b = 2.0 * sxy + SSIM_C2;
            let cden = ux * ux + uy * uy + SSIM_C1;
            let dden = sxx + syy + SSIM_C2;
            let m = a * b / (cden * dden);
            let wq = weight.map_or(1.0, |v| v[q]);
            let mw = if weight.is_some() { 1.0 - wq + wq * m } else { m };
            map[q * c + ch] = mw;
            total += mw;
            // Partials of m with respect to ux, sxx, sxy, then to ux, Exx, Exy.
            let dm_dux = (2.0 * uy * b) / (cden * dden) - m * 2.0 * ux / cden;
            let dm_dsxx = -m / dden;
            let dm_dsxy = 2.0 * a / (cden * dden);
            d_mu[q] = wq * (dm_dux + dm_dsxx * (-2.0 * ux) + dm_dsxy * (-uy));
            d_exx[q] = wq * dm_dsxx;
            d_exy[q] = wq * dm_dsxy;
        }
        let (bmu, bxx, bxy) = (blur(&d_mu, h, w), blur(&d_exx, h, w), blur(&d_exy, h, w));
        for p in 0..h * w {
            grad[p * c + ch] = (bmu[p] + 2.0 * xp[p] * bxx[p] + yp[p] * bxy[p]) / n;
        }
    }
    (total / n, grad, map)
}

/// Weighted, masked L2: mean over pixels and channels of `weight * mask * (x - y)^2`, and its
/// gradient with respect to `x`. `weight` and `mask` are [H,W] (None: ones).
/// (What `l1_loss` computes with `squared`.)
pub fn l2(x: &[f64], y: &[f64], weight: Option<&[f64]>, mask: Option<&[f64]>, c: usize) -> (f64, Vec<f64>) {
    weighted_error(x, y, weight, mask, c, |d| (d * d, 2.0 * d))
}

/// Weighted, masked L1, the same with `|x - y|` (`l1_loss`).
pub fn l1(x: &[f64], y: &[f64], weight: Option<&[f64]>, mask: Option<&[f64]>, c: usize) -> (f64, Vec<f64>) {
    weighted_error(x, y, weight, mask, c, |d| (d.abs(), if d > 0.0 { 1.0 } else if d < 0.0 { -1.0 } else { 0.0 }))
}

/// Mean over elements of s * e(x - y) with s the pixel's weight times mask, and its gradient;
/// `e` gives the error and its derivative.
fn weighted_error(x: &[f64], y: &[f64], weight: Option<&[f64]>, mask: Option<&[f64]>, c: usize, e: impl Fn(f64) -> (f64, f64)) -> (f64, Vec<f64>) {
    let n = x.len() as f64;
    let mut grad = vec![0.0; x.len()];
    let mut total = 0.0;
    for i in 0..x.len() {
        let p = i / c;
        let s = weight.map_or(1.0, |v| v[p]) * mask.map_or(1.0, |v| v[p]);
        let (v, dv) = e(x[i] - y[i]);
        total += s * v;
        grad[i] = s * dv / n;
    }
    (total / n, grad)
}

/// `normal_loss` (the release's NormalLoss) on the raw splatted normals `u` [H,W,3] (background
/// -1) against `target` [H,W,3] in [0,1] ((normal + 1) / 2 * valid): the loss and d loss / d u.
pub fn normal_loss(u: &[f64], target: &[f64]) -> (f64, Vec<f64>) {
    let px = u.len() / 3;
    let n = (3 * px) as f64;
    let mut loss = 0.0;
    let mut grad = vec![0.0; 3 * px];
    for p in 0..px {
        let (a, t) = (&u[3 * p..3 * p + 3], &target[3 * p..3 * p + 3]);
        if a.iter().all(|&x| x == -1.0) || t.iter().all(|&x| x == 0.0) {
            continue;
        }
        let w: Vec<f64> = t.iter().map(|x| 2.0 * x - 1.0).collect();
        let dot: f64 = (0..3).map(|c| a[c] * w[c]).sum();
        for c in 0..3 {
            let d = a[c] - w[c];
            loss += d.abs() + 1.0 - dot;
            let sign = if d > 0.0 { 1.0 } else if d < 0.0 { -1.0 } else { 0.0 };
            grad[3 * p + c] = (sign - 3.0 * w[c]) / n;
        }
    }
    (loss / n, grad)
}

/// `depth_silog` (the release's DepthLoss): scale-invariant log error of min-max normalised
/// depths over the pixels where both are positive; the loss and d loss / d depth.
pub fn depth_silog(depth: &[f64], target: &[f64]) -> (f64, Vec<f64>) {
    let px = depth.len();
    let mut grad = vec![0.0; px];
    let s1: Vec<usize> = (0..px).filter(|&p| depth[p] > 0.0 && target[p] > 0.0).collect();
    if s1.is_empty() {
        return (0.0, grad);
    }
    let first = |better: &dyn Fn(f64, f64) -> bool| s1.iter().copied().fold(s1[0], |b, p| if better(depth[p], depth[b]) { p } else { b });
    let (imin, imax) = (first(&|a, b| a < b), first(&|a, b| a > b));
    let (omin, omax) = (depth[imin], depth[imax]);
    let tmin = s1.iter().map(|&p| target[p]).fold(f64::MAX, f64::min);
    let tmax = s1.iter().map(|&p| target[p]).fold(f64::MIN, f64::max);
    let (dout, dtgt) = (omax - omin + 1e-4, tmax - tmin + 1e-4);
    let s2: Vec<(usize, f64, f64)> = s1
        .iter()
        .map(|&p| (p, (depth[p] - omin) / dout, (target[p] - tmin) / dtgt))
        .filter(|&(_, no, nt)| no > 0.0 && nt > 0.0)
        .map(|(p, no, nt)| (p, no, nt.ln() - no.ln()))
        .collect();
    if s2.is_empty() {
        return (0.0, grad);
    }
    let n2 = s2.len() as f64;
    let mean = s2.iter().map(|x| x.2).sum::<f64>() / n2;
    let mean2 = s2.iter().map(|x| x.2 * x.2).sum::<f64>() / n2;
    let loss = (mean2 - 0.5 * mean * mean).max(0.0).sqrt();
    if loss <= 1e-12 {
        return (loss, grad);
    }
    let (mut to_min, mut to_max) = (0.0, 0.0);
    for &(p, no, g) in &s2 {
        let gno = -((g - 0.5 * mean) / (loss * n2)) / no;
        grad[p] += gno / dout;
        to_min += gno * (no - 1.0) / dout;
        to_max -= gno * no / dout;
    }
    grad[imin] += to_min;
    grad[imax] += to_max;
    (loss, grad)
}
