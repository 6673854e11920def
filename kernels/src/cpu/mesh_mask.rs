//! CPU twins of the part-mask kernels: `mesh_mask` (a mesh rasterised as a coverage mask, the
//! release's `pix_to_face != -1`), `tv_loss` (its TVReg on a masked image) and `gather_rows`.

use super::View;

/// Coverage of triangles `tris` [T,3] over `verts` [V,3] seen through `cam` (its filters unused): [H,W] 1 where a pixel
/// centre lies inside some triangle (edges included, either winding), else 0; a triangle with
/// a vertex at z <= near covers nothing. Also [H,W] `ambiguous`: pixels whose centre lies within
/// `eps` pixels of a covering triangle's edge line, where float32 may decide either way.
pub fn mesh_mask(verts: &[f64], tris: &[u32], cam: &View, eps: f64) -> (Vec<f64>, Vec<bool>) {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut mask = vec![0.0; w * h];
    let mut ambiguous = vec![false; w * h];
    let project = |v: u32| {
        let x = &verts[3 * v as usize..3 * v as usize + 3];
        let p: [f64; 3] = std::array::from_fn(|r| cam.rot[r][0] * x[0] + cam.rot[r][1] * x[1] + cam.rot[r][2] * x[2] + cam.trans[r]);
        (p[2] > cam.near, [cam.fx * p[0] / p[2] + cam.cx, cam.fy * p[1] / p[2] + cam.cy])
    };
    let edge = |a: [f64; 2], b: [f64; 2], p: [f64; 2]| (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
    for t in tris.chunks(3) {
        let (ok0, a) = project(t[0]);
        let (ok1, b) = project(t[1]);
        let (ok2, c) = project(t[2]);
        let area = edge(a, b, c);
        if !(ok0 && ok1 && ok2) || area == 0.0 {
            continue;
        }
        let s = area.signum();
        for y in 0..h {
            for x in 0..w {
                let p = [x as f64 + 0.5, y as f64 + 0.5];
                // Signed distances to the three edge lines, positive inside.
                let d = [(b, c), (c, a), (a, b)].map(|(u, v)| s * edge(u, v, p) / ((v[0] - u[0]).hypot(v[1] - u[1])).max(1e-30));
                if d.iter().all(|&e| e >= 0.0) {
                    mask[y * w + x] = 1.0;
                }
                if d.iter().all(|&e| e >= -eps) && d.iter().any(|&e| e.abs() < eps) {
                    ambiguous[y * w + x] = true;
                }
            }
        }
    }
    (mask, ambiguous)
}

/// The release's TVReg on one image `img` [K,H,W] (channel-major, as the fixtures) with the mask
/// `m` [K,H,W] (0/1): the mean of (I_p - I_right)^2 m_p m_right over K H (W-1) entries plus the
/// mean of (I_p - I_below)^2 m_p m_below over K (H-1) W; returns it and its gradient.
pub fn tv_loss(img: &[f64], m: &[f64], k: usize, h: usize, w: usize) -> (f64, Vec<f64>) {
    let mut grad = vec![0.0; img.len()];
    let mut loss = 0.0;
    let nx = (k * h * w.saturating_sub(1)) as f64;
    let ny = (k * h.saturating_sub(1) * w) as f64;
    for c in 0..k {
        for y in 0..h {
            for x in 0..w {
                let p = (c * h + y) * w + x;
                for (q, n) in [(x + 1 < w).then_some((p + 1, nx)), (y + 1 < h).then_some((p + w, ny))].into_iter().flatten() {
                    let (d, mm) = (img[p] - img[q], m[p] * m[q]);
                    loss += d * d * mm / n;
                    grad[p] += 2.0 * d * mm / n;
                    grad[q] -= 2.0 * d * mm / n;
                }
            }
        }
    }
    (loss, grad)
}

/// `gather_rows`: `dst[j] = src[idx[j]]` over `channels` values per row (strides as given).
pub fn gather_rows(src: &[f32], src_stride: usize, idx: &[u32], channels: usize) -> Vec<f32> {
    idx.iter().flat_map(|&r| src[r as usize * src_stride..r as usize * src_stride + channels].to_vec()).collect()
}

/// `gather_rows` scattering: `dst[idx[j]] += src[j]` (`src` [M,channels], `dst` [N,dst_stride]).
pub fn scatter_add_rows(src: &[f32], idx: &[u32], channels: usize, dst: &mut [f32], dst_stride: usize) {
    for (j, &r) in idx.iter().enumerate() {
        for c in 0..channels {
            dst[r as usize * dst_stride + c] += src[j * channels + c];
        }
    }
}
