//! CPU twins of the seam map's kernels (the release's `get_boundary` and `img_boundary`):
//! `seam_edges` (Sobel on the canonical positions rendered as colours, the face left out, the
//! opaque box), `seam_dilate` (a square of ones, the photo's image weight), `seam_images` and
//! `composite_over` (the albedo term's colour over the albedo).

/// The mean over three channels of the normalised Sobel gradient's norm at every pixel of
/// `image` [H,W,stride] (channels `offset..offset + 3`), replicate border.
pub fn sobel_magnitude(image: &[f64], stride: usize, offset: usize, w: usize, h: usize) -> Vec<f64> {
    let at = |x: i64, y: i64, c: usize| {
        let (xx, yy) = (x.clamp(0, w as i64 - 1) as usize, y.clamp(0, h as i64 - 1) as usize);
        image[(yy * w + xx) * stride + offset + c]
    };
    let mut out = vec![0.0; w * h];
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            let mut mag = 0.0;
            for c in 0..3 {
                let gx = (at(x + 1, y - 1, c) - at(x - 1, y - 1, c)) + 2.0 * (at(x + 1, y, c) - at(x - 1, y, c)) + (at(x + 1, y + 1, c) - at(x - 1, y + 1, c));
                let gy = (at(x - 1, y + 1, c) - at(x - 1, y - 1, c)) + 2.0 * (at(x, y + 1, c) - at(x, y - 1, c)) + (at(x + 1, y + 1, c) - at(x + 1, y - 1, c));
                mag += (gx * gx + gy * gy).sqrt() / 8.0;
            }
            out[y as usize * w + x as usize] = mag / 3.0;
        }
    }
    out
}

/// The release's dilation side for an opaque box of `size` pixels: round(ratio * size), half
/// to even as Python's, made odd; as a half side, at most 64.
pub fn dilation_radius(ratio: f32, size: u32) -> u32 {
    let k = ((ratio * size as f32) as f64).round_ties_even() as u32;
    let k = if k.is_multiple_of(2) { k + 1 } else { k };
    (k / 2).min(64)
}

/// The seam boundary [H,W] (0 / 1) and the photo's image weight [H,W] (1, or `low` on a seam):
/// Sobel edges above `threshold` off the face, dilated by the square `dilation_radius` gives
/// for the box of `alpha > 0.9` (no dilation without such a pixel).
#[allow(clippy::too_many_arguments)]
pub fn seam_boundary(image: &[f64], stride: usize, offset: usize, alpha: &[f64], face: &[f64], w: usize, h: usize, threshold: f64, ratio: f32, low: f64) -> (Vec<f64>, Vec<f64>) {
    let mag = sobel_magnitude(image, stride, offset, w, h);
    let edges: Vec<f64> = (0..w * h).map(|p| (mag[p] > threshold && face[p] == 0.0) as u8 as f64).collect();
    let opaque: Vec<usize> = (0..w * h).filter(|&p| alpha[p] > 0.9).collect();
    let r = if opaque.is_empty() {
        0
    } else {
        let (xs, ys) = (opaque.iter().map(|p| p % w), opaque.iter().map(|p| p / w));
        let span = |v: Vec<usize>| v.iter().max().unwrap() - v.iter().min().unwrap() + 1;
        dilation_radius(ratio, span(xs.collect()).max(span(ys.collect())) as u32) as i64
    };
    let max_along = |src: &[f64], axis: usize| {
        let mut out = vec![0.0f64; w * h];
        for y in 0..h as i64 {
            for x in 0..w as i64 {
                let mut m = 0.0f64;
                for d in -r..=r {
                    let (xx, yy) = if axis == 0 { (x + d, y) } else { (x, y + d) };
                    if xx >= 0 && yy >= 0 && xx < w as i64 && yy < h as i64 {
                        m = m.max(src[yy as usize * w + xx as usize]);
                    }
                }
                out[y as usize * w + x as usize] = m;
            }
        }
        out
    };
    let b = max_along(&max_along(&edges, 0), 1);
    let weight = b.iter().map(|&m| 1.0 - (1.0 - low) * m).collect();
    (b, weight)
}

/// The seam term's images from the render `image` [H,W,stride]: (colour * b, aux * b), each
/// [H,W,3], the auxiliary colour at channels `aux..aux + 3`.
pub fn seam_images(image: &[f64], stride: usize, aux: usize, boundary: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let px = boundary.len();
    let pick = |first: usize| (0..3 * px).map(|e| image[(e / 3) * stride + first + e % 3] * boundary[e / 3]).collect();
    (pick(0), pick(aux))
}

/// `composite_over`: the colour of `image` [H,W,stride] (channels 0..3) with alpha [H,W] moved
/// from background `old` to `new` (each [H,W,3]), and the cotangents of the image's colour and
/// of alpha for x's cotangent `v_x` [H,W,3].
pub fn composite_over(image: &[f64], stride: usize, alpha: &[f64], old: &[f64], new: &[f64], v_x: &[f64]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let px = alpha.len();
    let (mut x, mut v_img, mut v_a) = (vec![0.0; 3 * px], vec![0.0; 3 * px], vec![0.0; px]);
    for p in 0..px {
        for c in 0..3 {
            let d = new[3 * p + c] - old[3 * p + c];
            x[3 * p + c] = image[p * stride + c] + (1.0 - alpha[p]) * d;
            v_img[3 * p + c] = v_x[3 * p + c];
            v_a[p] -= v_x[3 * p + c] * d;
        }
    }
    (x, v_img, v_a)
}

/// `face_composite` mode 0: a face render [H,W,stride] (`face_features`' channels, 4 or 16)
/// over `bg` [H,W,3] by its coverage m (channel 3). Returns x ([H,W,3]: the initial colour's;
/// with `patch`, [H,W,9]: also the colour's and (colour, detached, over bg) * b), y ([H,W,3],
/// patch: (auxiliary colour over bg) * b) and m [H,W].
pub fn face_composite(render: &[f64], stride: usize, bg: &[f64], boundary: &[f64], patch: bool) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let px = bg.len() / 3;
    let k = if patch { 9 } else { 3 };
    let (mut x, mut y, mut m) = (vec![0.0; k * px], vec![0.0; 3 * px], vec![0.0; px]);
    for p in 0..px {
        let r = &render[p * stride..];
        m[p] = r[3];
        for c in 0..3 {
            let behind = bg[3 * p + c] * (1.0 - r[3]);
            x[k * p + c] = r[c] + behind;
            if patch {
                let b = boundary[p];
                x[k * p + 3 + c] = r[4 + c] + behind;
                x[k * p + 6 + c] = (r[7 + c] + behind) * b;
                y[3 * p + c] = (r[10 + c] + behind) * b;
            }
        }
    }
    (x, y, m)
}

/// `face_composite` mode 1: the render's cotangent [H,W,stride] from x's and m's (`v_m` only
/// with `patch`; m is detached inside the seam pair, and y is a constant).
pub fn face_composite_bwd(stride: usize, bg: &[f64], boundary: &[f64], patch: bool, v_x: &[f64], v_m: &[f64]) -> Vec<f64> {
    let px = bg.len() / 3;
    let k = if patch { 9 } else { 3 };
    let mut v = vec![0.0; stride * px];
    for p in 0..px {
        let r = &mut v[p * stride..(p + 1) * stride];
        let mut g_m = if patch { v_m[p] } else { 0.0 };
        for c in 0..3 {
            let mut g = v_x[k * p + c];
            r[c] = g;
            if patch {
                let gc = v_x[k * p + 3 + c];
                r[4 + c] = gc;
                r[7 + c] = v_x[k * p + 6 + c] * boundary[p];
                g += gc;
            }
            g_m -= g * bg[3 * p + c];
        }
        r[3] = g_m;
    }
    v
}
