//! CPU twins of `laplacian_reg` and `laplacian_reg_bwd`: the release's LaplacianReg on a mesh's
//! neighbour lists (at most 10 neighbours per vertex, weights -1/n), in f64.

/// Neighbours kept per vertex.
pub const MAX_NEIGHBORS: usize = 10;

/// Each vertex's neighbours (vertices sharing a triangle with it) in ascending order, cut to
/// the first `MAX_NEIGHBORS` (the release keeps the first 10 of a Python set's order), padded
/// with the vertex itself at weight 0: (`idx` [N,10], `w` [N,10] with -1/n for the kept ones).
pub fn neighbors(n: usize, faces: &[u32]) -> (Vec<u32>, Vec<f64>) {
    let mut adj: Vec<Vec<u32>> = vec![Vec::new(); n];
    for t in faces.chunks(3) {
        for a in 0..3 {
            for b in 0..3 {
                if a != b {
                    adj[t[a] as usize].push(t[b]);
                }
            }
        }
    }
    let mut idx = vec![0u32; n * MAX_NEIGHBORS];
    let mut w = vec![0.0; n * MAX_NEIGHBORS];
    for v in 0..n {
        let a = &mut adj[v];
        a.sort_unstable();
        a.dedup();
        let k = a.len().min(MAX_NEIGHBORS);
        for j in 0..MAX_NEIGHBORS {
            idx[v * MAX_NEIGHBORS + j] = if j < k { a[j] } else { v as u32 };
            w[v * MAX_NEIGHBORS + j] = if j < k { -1.0 / k as f64 } else { 0.0 };
        }
    }
    (idx, w)
}

/// lap(x)_v = x_v + sum_k w[v,k] x_{idx[v,k]} for `x` [N,C].
pub fn laplacian(x: &[f64], c: usize, idx: &[u32], w: &[f64]) -> Vec<f64> {
    apply(x, c, idx, w, false)
}

/// lap (or, `transpose`, lap^T: each w[v,k] x_v scattered onto idx[v,k]) applied to `x` [N,C].
fn apply(x: &[f64], c: usize, idx: &[u32], w: &[f64], transpose: bool) -> Vec<f64> {
    let n = x.len() / c;
    let mut out = x.to_vec();
    for v in 0..n {
        for k in 0..MAX_NEIGHBORS {
            let (u, wt) = (idx[v * MAX_NEIGHBORS + k] as usize, w[v * MAX_NEIGHBORS + k]);
            let (to, from) = if transpose { (u, v) } else { (v, u) };
            for ch in 0..c {
                out[to * c + ch] += wt * x[from * c + ch];
            }
        }
    }
    out
}

/// The regulariser: r = lap(x) + base (a term's constant part, `template_base`, or none);
/// loss = mean_{v,c} r^2 vertex_weight_v; returns (loss, r, d loss / d x).
pub fn laplacian_reg(x: &[f64], c: usize, idx: &[u32], w: &[f64], base: Option<&[f64]>, vertex_weight: Option<&[f64]>) -> (f64, Vec<f64>, Vec<f64>) {
    let n = x.len() / c;
    let mut r = laplacian(x, c, idx, w);
    if let Some(b) = base {
        r.iter_mut().zip(b).for_each(|(r, b)| *r += b);
    }
    let vw = |v: usize| vertex_weight.map_or(1.0, |q| q[v]);
    let total = (n * c) as f64;
    let loss = (0..n * c).map(|i| r[i] * r[i] * vw(i / c)).sum::<f64>() / total;
    // d/dx = lap^T (2 r vw / (N C)).
    let g: Vec<f64> = (0..n * c).map(|i| 2.0 * r[i] * vw(i / c) / total).collect();
    let grad = apply(&g, c, idx, w, true);
    (loss, r, grad)
}

/// The release's term against a template for x = t + o (the template `t` [N,C] plus learnt
/// offsets `o`): r = lap(t + o) - lap(t) where `use_template`, else lap(t + o). lap is linear,
/// so r = lap(o) + (1 - use_template) lap(t): `laplacian_reg` of the offsets alone with this
/// constant part. Computed once in f64, it also spares float32 the cancellation of absolute
/// positions' Laplacians (the fixtures' note on the mean term).
pub fn template_base(t: &[f64], c: usize, idx: &[u32], w: &[f64], use_template: &[bool]) -> Vec<f64> {
    let mut base = laplacian(t, c, idx, w);
    for (v, &u) in use_template.iter().enumerate() {
        if u {
            base[v * c..v * c + c].iter_mut().for_each(|b| *b = 0.0);
        }
    }
    base
}
