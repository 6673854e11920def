//! A procedural texture for the built-in avatar: part colours and patterns (stripes on the
//! shirt, checks on the trousers, darker shoes, eyes and mouth on the face) so that motion and
//! twisting are visible.
use crate::body::procedural::{PART_FACE, PART_HANDS};

pub fn procedural_colors(template: &[f32], parts: &[u8]) -> Vec<f32> {
    let n = parts.len();
    let mut out = Vec::with_capacity(3 * n);
    for i in 0..n {
        let (x, y, z) = (template[3 * i], template[3 * i + 1], template[3 * i + 2]);
        let skin = [0.88f32, 0.68, 0.55];
        let c = if parts[i] == PART_HANDS {
            skin
        } else if parts[i] == PART_FACE {
            let eye = ((x.abs() - 0.032).powi(2) + (y - 1.60).powi(2)).sqrt() < 0.011 && z > 0.07;
            let mouth = (y - 1.525).abs() < 0.006 && x.abs() < 0.025;
            if eye { [0.1, 0.1, 0.15] } else if mouth { [0.7, 0.25, 0.25] } else { skin }
        } else if y > 1.47 {
            skin // neck and head
        } else if y > 0.98 && x.abs() < 0.2 {
            // Shirt: horizontal stripes, and a colour change between front and back.
            let stripe = ((y * 25.0).floor() as i32).rem_euclid(2) == 0;
            let front = z > 0.0;
            match (stripe, front) {
                (true, true) => [0.15, 0.35, 0.75],
                (false, true) => [0.9, 0.9, 0.95],
                (true, false) => [0.75, 0.2, 0.2],
                (false, false) => [0.95, 0.85, 0.85],
            }
        } else if y > 1.30 {
            // Sleeves: a band pattern along the arm.
            if ((x.abs() * 30.0).floor() as i32).rem_euclid(2) == 0 { [0.15, 0.35, 0.75] } else { [0.9, 0.9, 0.95] }
        } else if y > 0.12 {
            // Trousers: checks.
            let check = (((x + 1.0) * 18.0).floor() as i32 + (y * 18.0).floor() as i32).rem_euclid(2) == 0;
            if check { [0.25, 0.25, 0.32] } else { [0.35, 0.33, 0.45] }
        } else {
            [0.45, 0.2, 0.1] // shoes
        };
        out.extend(c);
    }
    out
}

/// An RGB image [H,W,3] in [0,1] in texture space (row 0 at the top: v = 1).
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<f32>,
}

impl Texture {
    /// Bilinear sample at texture coordinates (u, v), v up (each texel's weight at least 1e-6,
    /// renormalised).
    pub fn sample(&self, u: f32, v: f32) -> [f32; 3] {
        let (w, h) = (self.width as usize, self.height as usize);
        let x = (u.clamp(0.0, 1.0) * w as f32 - 0.5).clamp(0.0, (w - 1) as f32);
        let y = ((1.0 - v.clamp(0.0, 1.0)) * h as f32 - 0.5).clamp(0.0, (h - 1) as f32);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let mut out = [0.0f32; 3];
        let mut total = 0.0f32;
        for (px, py, wt) in [(x0, y0, (1.0 - fx) * (1.0 - fy)), (x1, y0, fx * (1.0 - fy)), (x0, y1, (1.0 - fx) * fy), (x1, y1, fx * fy)] {
            let p = py * w + px;
            let wt = wt.max(1e-6);
            total += wt;
            (0..3).for_each(|c| out[c] += wt * self.rgb[3 * p + c]);
        }
        out.map(|v| v / total)
    }
}

/// Each Gaussian's colour [N,3] from `tex` at its texture coordinates `uvs` [N,2].
pub fn colors_from_texture(colors: &mut [f32], uvs: &[f32], tex: &Texture) {
    for (c, uv) in colors.chunks_mut(3).zip(uvs.chunks(2)) {
        c.copy_from_slice(&tex.sample(uv[0], uv[1]));
    }
}

/// Bakes per-vertex values [N,3] of a mesh (`faces` [F,3], its texture layout `uv`) into a
/// `size` x `size` texture: each texel centre inside a triangle's texture-space image takes
/// the barycentric blend of its corners (`nearest`: the corner with the largest weight, for
/// labels). Returns the texture and its coverage mask [H,W] in {0,1}; `dilate` texels around
/// the charts are then filled from their covered neighbours (the "inpainted" texture).
pub fn bake_texture(faces: &[u32], uv: &super::subdivide::UvMesh, values: &[f32], size: u32, nearest: bool, dilate: u32) -> (Texture, Vec<f32>) {
    let s = size as usize;
    let mut rgb = vec![0.0f32; 3 * s * s];
    let mut mask = vec![0.0f32; s * s];
    for (f, tri) in faces.chunks(3).enumerate() {
        let t: Vec<[f64; 2]> = (0..3)
            .map(|k| {
                let i = uv.faces[3 * f + k] as usize;
                // Texel space: x = u S, y = (1 - v) S.
                [uv.coords[2 * i] * s as f64, (1.0 - uv.coords[2 * i + 1]) * s as f64]
            })
            .collect();
        let area = (t[1][0] - t[0][0]) * (t[2][1] - t[0][1]) - (t[2][0] - t[0][0]) * (t[1][1] - t[0][1]);
        if area.abs() < 1e-12 {
            continue;
        }
        let (x0, x1) = (t.iter().map(|p| p[0]).fold(f64::MAX, f64::min), t.iter().map(|p| p[0]).fold(f64::MIN, f64::max));
        let (y0, y1) = (t.iter().map(|p| p[1]).fold(f64::MAX, f64::min), t.iter().map(|p| p[1]).fold(f64::MIN, f64::max));
        for y in (y0.floor().max(0.0) as usize)..=(y1.ceil().min(s as f64 - 1.0) as usize) {
            for x in (x0.floor().max(0.0) as usize)..=(x1.ceil().min(s as f64 - 1.0) as usize) {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let edge = |a: [f64; 2], b: [f64; 2]| ((b[0] - a[0]) * (py - a[1]) - (px - a[0]) * (b[1] - a[1])) / area;
                let w = [edge(t[1], t[2]), edge(t[2], t[0]), edge(t[0], t[1])];
                if w.iter().any(|&x| x < -1e-9) {
                    continue;
                }
                let p = y * s + x;
                let best = (0..3).max_by(|&a, &b| w[a].total_cmp(&w[b])).unwrap_or(0);
                for c in 0..3 {
                    rgb[3 * p + c] = if nearest {
                        values[3 * tri[best] as usize + c]
                    } else {
                        (0..3).map(|k| w[k] as f32 * values[3 * tri[k] as usize + c]).sum()
                    };
                }
                mask[p] = 1.0;
            }
        }
    }
    // Dilation: uncovered texels next to filled ones take their mean, ring by ring.
    let mut filled: Vec<bool> = mask.iter().map(|&m| m > 0.5).collect();
    for _ in 0..dilate {
        let prev = filled.clone();
        for y in 0..s {
            for x in 0..s {
                let p = y * s + x;
                if prev[p] {
                    continue;
                }
                let mut acc = [0.0f32; 3];
                let mut n = 0;
                for (dx, dy) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                    let (qx, qy) = (x as i64 + dx, y as i64 + dy);
                    if qx >= 0 && qy >= 0 && (qx as usize) < s && (qy as usize) < s && prev[qy as usize * s + qx as usize] {
                        let q = qy as usize * s + qx as usize;
                        (0..3).for_each(|c| acc[c] += rgb[3 * q + c]);
                        n += 1;
                    }
                }
                if n > 0 {
                    (0..3).for_each(|c| rgb[3 * p + c] = acc[c] / n as f32);
                    filled[p] = true;
                }
            }
        }
    }
    (Texture { width: size, height: size, rgb }, mask)
}
