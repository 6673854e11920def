//! CPU twins of `normals_fwd_faces`, `normals_fwd` and its backward (`normals_bwd_faces`,
//! `normals_bwd_verts`), f64.
use super::vec3::{cross, sub};

fn p(x: &[f64], i: usize) -> [f64; 3] {
    [x[3 * i], x[3 * i + 1], x[3 * i + 2]]
}

/// `normals_fwd_faces`: each triangle's edge cross product (b - a) x (c - a) [F,3].
pub fn normals_fwd_faces(positions: &[f64], faces: &[u32]) -> Vec<[f64; 3]> {
    faces.chunks(3).map(|f| {
        let (a, b, c) = (p(positions, f[0] as usize), p(positions, f[1] as usize), p(positions, f[2] as usize));
        cross(sub(b, a), sub(c, a))
    }).collect()
}

/// Unit area-weighted vertex normals [N,3] and their unnormalised sums (`normals_fwd`: each
/// vertex's incident faces' cross products, in face order).
pub fn normals_fwd(positions: &[f64], faces: &[u32]) -> (Vec<f64>, Vec<f64>) {
    let n = positions.len() / 3;
    let mut raw = vec![0.0; 3 * n];
    for (f, x) in faces.chunks(3).zip(normals_fwd_faces(positions, faces)) {
        for &v in f {
            for k in 0..3 {
                raw[3 * v as usize + k] += x[k];
            }
        }
    }
    let mut out = vec![0.0; 3 * n];
    for i in 0..n {
        let u = p(&raw, i);
        let l = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
        if l > 0.0 {
            for k in 0..3 {
                out[3 * i + k] = u[k] / l;
            }
        }
    }
    (out, raw)
}

/// Gradient of `sum(v_normals * normals)` with respect to the positions: each face's gradient
/// at its three corners (`normals_bwd_faces`), added at the vertices in face order
/// (`normals_bwd_verts`).
pub fn normals_bwd(positions: &[f64], faces: &[u32], v_normals: &[f64]) -> Vec<f64> {
    let (normals, raw) = normals_fwd(positions, faces);
    let n = positions.len() / 3;
    let v_raw: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let u = p(&raw, i);
            let l = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
            if l == 0.0 {
                return [0.0; 3];
            }
            let (nv, g) = (p(&normals, i), p(v_normals, i));
            let d = nv[0] * g[0] + nv[1] * g[1] + nv[2] * g[2];
            [0, 1, 2].map(|k| (g[k] - nv[k] * d) / l)
        })
        .collect();
    let mut out = vec![0.0; 3 * n];
    for f in faces.chunks(3) {
        let (ia, ib, ic) = (f[0] as usize, f[1] as usize, f[2] as usize);
        let v = [0, 1, 2].map(|k| v_raw[ia][k] + v_raw[ib][k] + v_raw[ic][k]);
        let (a, b, c) = (p(positions, ia), p(positions, ib), p(positions, ic));
        for (i, g) in [(ia, cross(v, sub(c, b))), (ib, cross(sub(c, a), v)), (ic, cross(v, sub(b, a)))] {
            for k in 0..3 {
                out[3 * i + k] += g[k];
            }
        }
    }
    out
}
