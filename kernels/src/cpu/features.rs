//! CPU twins of `pack_features` and `unpack_features_bwd`: the training render's sixteen
//! per-Gaussian channels (colour, normal with y and z negated, segmentation, camera z, the
//! auxiliary colour, the canonical position as a colour for the seam map) and their gradient
//! back to the logits, normals and posed means.

/// Channels per Gaussian.
pub const CHANNELS: usize = 16;
/// Where the auxiliary colour and the seam map's canonical position start.
pub const AUX: usize = 10;
pub const CANONICAL: usize = 13;

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// What `pack_features` reads per Gaussian, each [N,3].
pub struct PackInputs<'a> {
    pub color_logits: &'a [f64],
    pub seg_logits: &'a [f64],
    pub aux_logits: &'a [f64],
    pub normals: &'a [f64],
    pub means: &'a [f64],
    pub canonical: &'a [f64],
    pub offsets: &'a [f64],
}

/// [N,16]: the seam map is ((x - centre) * inv_half_extent + 1) / 2 per axis.
pub fn pack_features(x: &PackInputs, centre: [f64; 3], inv_half_extent: f64) -> Vec<f64> {
    let n = x.means.len() / 3;
    let mut out = vec![0.0; CHANNELS * n];
    for i in 0..n {
        let f = &mut out[CHANNELS * i..CHANNELS * (i + 1)];
        for c in 0..3 {
            let k = 3 * i + c;
            f[c] = sigmoid(x.color_logits[k]);
            f[3 + c] = if c == 0 { 1.0 } else { -1.0 } * x.normals[k];
            f[6 + c] = sigmoid(x.seg_logits[k]);
            f[AUX + c] = sigmoid(x.aux_logits[k]);
            f[CANONICAL + c] = ((x.canonical[k] + x.offsets[k] - centre[c]) * inv_half_extent + 1.0) / 2.0;
        }
        f[9] = x.means[3 * i + 2];
    }
    out
}

/// The gradients of `sum(v_features * pack_features(...))`, each [N,3]: colour logits,
/// segmentation logits, auxiliary logits, normals, posed means. With `aux_to_color` the
/// auxiliary channels' gradient goes to the colour logits instead (through the colour's
/// sigmoid) and the auxiliary logits get none.
pub fn unpack_features_bwd(features: &[f64], v_features: &[f64], aux_to_color: bool) -> [Vec<f64>; 5] {
    let n = features.len() / CHANNELS;
    let mut out: [Vec<f64>; 5] = std::array::from_fn(|_| vec![0.0; 3 * n]);
    for i in 0..n {
        let (f, g) = (&features[CHANNELS * i..CHANNELS * (i + 1)], &v_features[CHANNELS * i..CHANNELS * (i + 1)]);
        for c in 0..3 {
            let k = 3 * i + c;
            let g_col = g[c] + if aux_to_color { g[AUX + c] } else { 0.0 };
            out[0][k] = g_col * f[c] * (1.0 - f[c]);
            out[1][k] = g[6 + c] * f[6 + c] * (1.0 - f[6 + c]);
            out[2][k] = if aux_to_color { 0.0 } else { g[AUX + c] * f[AUX + c] * (1.0 - f[AUX + c]) };
            out[3][k] = if c == 0 { 1.0 } else { -1.0 } * g[3 + c];
        }
        out[4][3 * i + 2] = g[9];
    }
    out
}

/// Channels of the face patch's render (`face_features`): the initial colour * f, f, the
/// colour * f (these reach the geometry), the colour, the auxiliary colour * f, the canonical
/// position's colour * f.
pub const FACE_CHANNELS: usize = 16;
pub const FACE_GEOMETRY_CHANNELS: usize = 7;

/// `face_features` mode 0: [N,16] from the training render's features [N,stride] (colour at
/// 0, the auxiliary colour at `AUX`, the canonical positions at `CANONICAL`), the face flags
/// [N] and the initial colours [N,3].
pub fn face_features(features: &[f64], stride: usize, face: &[f64], init: &[f64]) -> Vec<f64> {
    let n = face.len();
    let mut out = vec![0.0; FACE_CHANNELS * n];
    for i in 0..n {
        let (s, f, o) = (&features[stride * i..], face[i], &mut out[FACE_CHANNELS * i..FACE_CHANNELS * (i + 1)]);
        for c in 0..3 {
            o[c] = init[3 * i + c] * f;
            o[4 + c] = s[c] * f;
            o[7 + c] = s[c];
            o[10 + c] = s[AUX + c] * f;
            o[13 + c] = s[CANONICAL + c] * f;
        }
        o[3] = f;
    }
    out
}

/// `face_features` mode 1: the colour channels' gradient [N,3] from the face render's
/// feature gradient [N,16] (the auxiliary and canonical channels are treated as constants).
pub fn face_features_bwd(face: &[f64], v_face: &[f64]) -> Vec<f64> {
    (0..3 * face.len()).map(|k| face[k / 3] * v_face[FACE_CHANNELS * (k / 3) + 4 + k % 3] + v_face[FACE_CHANNELS * (k / 3) + 7 + k % 3]).collect()
}
