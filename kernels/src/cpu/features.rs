//! CPU twins of `pack_features` and `unpack_features_bwd`: the training render's ten
//! per-Gaussian channels (colour, normal with y and z negated, segmentation, camera z) and
//! their gradient back to the logits, normals and posed means.

/// Channels per Gaussian.
pub const CHANNELS: usize = 10;

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// [N,10] from colour and segmentation logits [N,3], unit normals [N,3] and posed means [N,3].
pub fn pack_features(color_logits: &[f64], seg_logits: &[f64], normals: &[f64], means: &[f64]) -> Vec<f64> {
    let n = means.len() / 3;
    let mut out = vec![0.0; CHANNELS * n];
    for i in 0..n {
        let f = &mut out[CHANNELS * i..CHANNELS * (i + 1)];
        for c in 0..3 {
            f[c] = sigmoid(color_logits[3 * i + c]);
            f[3 + c] = if c == 0 { 1.0 } else { -1.0 } * normals[3 * i + c];
            f[6 + c] = sigmoid(seg_logits[3 * i + c]);
        }
        f[9] = means[3 * i + 2];
    }
    out
}

/// The gradients of `sum(v_features * pack_features(...))`: (colour logits, segmentation
/// logits, normals, posed means), each [N,3].
pub fn unpack_features_bwd(features: &[f64], v_features: &[f64]) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = features.len() / CHANNELS;
    let (mut vc, mut vs, mut vn, mut vm) = (vec![0.0; 3 * n], vec![0.0; 3 * n], vec![0.0; 3 * n], vec![0.0; 3 * n]);
    for i in 0..n {
        let (f, g) = (&features[CHANNELS * i..CHANNELS * (i + 1)], &v_features[CHANNELS * i..CHANNELS * (i + 1)]);
        for c in 0..3 {
            vc[3 * i + c] = g[c] * f[c] * (1.0 - f[c]);
            vs[3 * i + c] = g[6 + c] * f[6 + c] * (1.0 - f[6 + c]);
            vn[3 * i + c] = if c == 0 { 1.0 } else { -1.0 } * g[3 + c];
        }
        vm[3 * i + 2] = g[9];
    }
    (vc, vs, vn, vm)
}
