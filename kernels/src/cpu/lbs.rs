//! CPU twins of `lbs_fwd`, `lbs_bwd` and `lbs_bwd_transforms`, in f64.

/// Influences per Gaussian.
pub const INFLUENCES: usize = 8;

/// Posed means [N,3] from canonical means (+ offsets) [N,3], influences [N,8] and transforms
/// [J,12] (row-major 3x4).
pub fn lbs_fwd(means: &[f64], offsets: Option<&[f64]>, joints: &[u32], weights: &[f64], transforms: &[f64]) -> Vec<f64> {
    let n = means.len() / 3;
    let mut out = vec![0.0; 3 * n];
    for i in 0..n {
        let x: [f64; 3] = [0, 1, 2].map(|k| means[3 * i + k] + offsets.map_or(0.0, |o| o[3 * i + k]));
        for h in 0..INFLUENCES {
            let (j, w) = (joints[i * INFLUENCES + h] as usize, weights[i * INFLUENCES + h]);
            if w == 0.0 {
                continue;
            }
            let a = &transforms[12 * j..12 * j + 12];
            for r in 0..3 {
                out[3 * i + r] += w * (a[4 * r] * x[0] + a[4 * r + 1] * x[1] + a[4 * r + 2] * x[2] + a[4 * r + 3]);
            }
        }
    }
    out
}

/// Gradients of `sum(v_posed * posed)`: with respect to the canonical means (= offsets) [N,3]
/// and the transforms [J,12].
pub fn lbs_bwd(means: &[f64], offsets: Option<&[f64]>, joints: &[u32], weights: &[f64], transforms: &[f64], v_posed: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let n = means.len() / 3;
    let mut v_means = vec![0.0; 3 * n];
    let mut v_t = vec![0.0; transforms.len()];
    for i in 0..n {
        let x: [f64; 3] = [0, 1, 2].map(|k| means[3 * i + k] + offsets.map_or(0.0, |o| o[3 * i + k]));
        let g = &v_posed[3 * i..3 * i + 3];
        for h in 0..INFLUENCES {
            let (j, w) = (joints[i * INFLUENCES + h] as usize, weights[i * INFLUENCES + h]);
            if w == 0.0 {
                continue;
            }
            let a = &transforms[12 * j..12 * j + 12];
            for c in 0..3 {
                v_means[3 * i + c] += w * (a[c] * g[0] + a[4 + c] * g[1] + a[8 + c] * g[2]);
            }
            for r in 0..3 {
                v_t[12 * j + 4 * r] += w * g[r] * x[0];
                v_t[12 * j + 4 * r + 1] += w * g[r] * x[1];
                v_t[12 * j + 4 * r + 2] += w * g[r] * x[2];
                v_t[12 * j + 4 * r + 3] += w * g[r];
            }
        }
    }
    (v_means, v_t)
}

/// `expr_fwd`: adds each expressive Gaussian's expression offset `dirs[m] . expr` ([M,3,E]
/// directions, `index` [M] into the Gaussians) into the canonical offsets [N,3].
pub fn expr_fwd(expr: &[f64], index: &[u32], dirs: &[f64], offsets: &mut [f64]) {
    let e = expr.len();
    for (m, &i) in index.iter().enumerate() {
        for k in 0..3 {
            let row = &dirs[(3 * m + k) * e..(3 * m + k + 1) * e];
            offsets[3 * i as usize + k] += row.iter().zip(expr).map(|(d, c)| d * c).sum::<f64>();
        }
    }
}

/// `expr_bwd`: the gradient [E] of the expression coefficients from the canonical offsets'
/// gradient `v_offsets` [N,3]: g_c = sum over m of dirs[m,:,c] . v_offsets[index[m]] (`expr_fwd`
/// is linear in the coefficients).
pub fn expr_bwd(e: usize, index: &[u32], dirs: &[f64], v_offsets: &[f64]) -> Vec<f64> {
    let mut g = vec![0.0; e];
    for (m, &i) in index.iter().enumerate() {
        for k in 0..3 {
            for (c, gc) in g.iter_mut().enumerate() {
                *gc += dirs[(3 * m + k) * e + c] * v_offsets[3 * i as usize + k];
            }
        }
    }
    g
}
