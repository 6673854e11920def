//! CPU twin of `project_fwd` (`glsl/common/project.glsl`), in f64.
use super::View;
use crate::TILE;

/// One projected Gaussian.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Splat {
    pub visible: bool,
    pub uv: [f64; 2],
    /// Inverse of the filtered 2D covariance: xx, xy, yy.
    pub conic: [f64; 3],
    /// Opacity after the 3D filter and the 2D compensation.
    pub opacity: f64,
    pub z: f64,
    /// Tile box (x0, y0, x1, y1), end exclusive.
    pub rect: [u32; 4],
}

impl Splat {
    pub fn tile_count(&self) -> u32 {
        (self.rect[2] - self.rect[0]) * (self.rect[3] - self.rect[1])
    }
}

pub fn project_splat(v: &View, mean: [f64; 3], sigma: f64, opacity: f64) -> Splat {
    let mut s = Splat::default();
    let r = &v.rot;
    let p = [0, 1, 2].map(|k| r[k][0] * mean[0] + r[k][1] * mean[1] + r[k][2] * mean[2] + v.trans[k]);
    if !(p[2] > v.near) {
        return s;
    }

    let mut var = sigma * sigma;
    let mut o = opacity;
    if v.filter3d > 0.0 {
        let v3 = var + v.filter3d;
        o *= (var / v3).powf(1.5);
        var = v3;
    }

    let (w, h) = (v.width as f64, v.height as f64);
    let lim_xn = v.cx / v.fx + 0.3 * w / (2.0 * v.fx);
    let lim_xp = (w - v.cx) / v.fx + 0.3 * w / (2.0 * v.fx);
    let lim_yn = v.cy / v.fy + 0.3 * h / (2.0 * v.fy);
    let lim_yp = (h - v.cy) / v.fy + 0.3 * h / (2.0 * v.fy);
    let rz = 1.0 / p[2];
    let tx = p[2] * (p[0] * rz).clamp(-lim_xn, lim_xp);
    let ty = p[2] * (p[1] * rz).clamp(-lim_yn, lim_yp);
    let (j00, j02) = (v.fx * rz, -v.fx * tx * rz * rz);
    let (j11, j12) = (v.fy * rz, -v.fy * ty * rz * rz);

    let sxx = var * (j00 * j00 + j02 * j02);
    let sxy = var * (j02 * j12);
    let syy = var * (j11 * j11 + j12 * j12);
    let det = sxx * syy - sxy * sxy;
    let (fxx, fyy) = (sxx + v.filter2d, syy + v.filter2d);
    let det_f = fxx * fyy - sxy * sxy;
    if !(det_f > 0.0) {
        return s;
    }
    if v.compensation {
        o *= (det / det_f).max(0.0).sqrt();
    }
    if !(o * 255.0 > 1.0) {
        return s;
    }

    let k = (2.0 * (255.0 * o).ln()).sqrt();
    let (ex, ey) = (k * fxx.sqrt(), k * fyy.sqrt());
    let uv = [v.fx * p[0] * rz + v.cx, v.fy * p[1] * rz + v.cy];
    let slack = 0.01;
    let x0 = (uv[0] - ex - 0.5 - slack).ceil().max(0.0);
    let x1 = (uv[0] + ex - 0.5 + slack).floor().min(w - 1.0);
    let y0 = (uv[1] - ey - 0.5 - slack).ceil().max(0.0);
    let y1 = (uv[1] + ey - 0.5 + slack).floor().min(h - 1.0);
    if !(x0 <= x1) || !(y0 <= y1) {
        return s;
    }
    s.visible = true;
    s.uv = uv;
    s.conic = [fyy / det_f, -sxy / det_f, fxx / det_f];
    s.opacity = o;
    s.z = p[2];
    s.rect = [x0 as u32 / TILE, y0 as u32 / TILE, x1 as u32 / TILE + 1, y1 as u32 / TILE + 1];
    s
}
