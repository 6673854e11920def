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
    /// 2 ln(255 o): a pixel blends the splat where the conic's quadratic form is within it
    /// (what the CPU rasterizers cull blocks of pixels by).
    pub cull_q: f64,
    /// Tile box (x0, y0, x1, y1), end exclusive.
    pub rect: [u32; 4],
}

impl Splat {
    pub fn tile_count(&self) -> u32 {
        (self.rect[2] - self.rect[0]) * (self.rect[3] - self.rect[1])
    }
}

/// The 1.3-field-of-view clamp of x/z and y/z (negative and positive sides), written for an
/// off-centre principal point.
pub fn fov_limits(v: &View) -> (f64, f64, f64, f64) {
    let (w, h) = (v.width as f64, v.height as f64);
    (
        v.cx / v.fx + 0.3 * w / (2.0 * v.fx),
        (w - v.cx) / v.fx + 0.3 * w / (2.0 * v.fx),
        v.cy / v.fy + 0.3 * h / (2.0 * v.fy),
        (h - v.cy) / v.fy + 0.3 * h / (2.0 * v.fy),
    )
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

    let (lim_xn, lim_xp, lim_yn, lim_yp) = fov_limits(v);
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
    let (w, h) = (v.width as f64, v.height as f64);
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
    s.cull_q = k * k;
    s.rect = [x0 as u32 / TILE, y0 as u32 / TILE, x1 as u32 / TILE + 1, y1 as u32 / TILE + 1];
    s
}

/// Gradients of one Gaussian's inputs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ProjectGrad {
    pub mean: [f64; 3],
    pub sigma: f64,
    pub opacity: f64,
}

/// Backward of `project_splat`: from gradients on the splat (uv, conic, effective opacity, z)
/// to the mean, sigma and opacity, through the compensation, the filters and the clamped
/// Jacobian. Zero for a culled Gaussian.
#[allow(clippy::too_many_arguments)]
pub fn project_bwd(v: &View, mean: [f64; 3], sigma: f64, opacity: f64, v_uv: [f64; 2], v_conic: [f64; 3], v_opacity: f64, v_z: f64) -> ProjectGrad {
    let mut out = ProjectGrad::default();
    let s = project_splat(v, mean, sigma, opacity);
    if !s.visible {
        return out;
    }
    let r = &v.rot;
    let p = [0, 1, 2].map(|k| r[k][0] * mean[0] + r[k][1] * mean[1] + r[k][2] * mean[2] + v.trans[k]);
    let mut var = sigma * sigma;
    let mut f3 = 1.0;
    if v.filter3d > 0.0 {
        f3 = (var / (var + v.filter3d)).powf(1.5);
        var += v.filter3d;
    }
    let (lim_xn, lim_xp, lim_yn, lim_yp) = fov_limits(v);
    let rz = 1.0 / p[2];
    let (rx_raw, ry_raw) = (p[0] * rz, p[1] * rz);
    let rx = rx_raw.clamp(-lim_xn, lim_xp);
    let ry = ry_raw.clamp(-lim_yn, lim_yp);
    let (j00, j02) = (v.fx * rz, -v.fx * rx * rz);
    let (j11, j12) = (v.fy * rz, -v.fy * ry * rz);
    let sxx = var * (j00 * j00 + j02 * j02);
    let sxy = var * (j02 * j12);
    let syy = var * (j11 * j11 + j12 * j12);
    let (a, b, c) = (sxx + v.filter2d, sxy, syy + v.filter2d);
    let det_f = a * c - b * b;
    let det = sxx * syy - sxy * sxy;
    let comp = if v.compensation { (det / det_f).max(0.0).sqrt() } else { 1.0 };

    // Opacity: o_eff = o * f3 * comp.
    out.opacity = v_opacity * f3 * comp;
    let v_comp = v_opacity * opacity * f3;
    let v_f3 = v_opacity * opacity * comp;

    // Conic = inverse of [[a, b], [b, c]].
    let d2 = det_f * det_f;
    let (va, vb, vc) = (v_conic[0], v_conic[1], v_conic[2]);
    let mut v_a = va * (-c * c / d2) + vb * (b * c / d2) + vc * (1.0 / det_f - a * c / d2);
    let mut v_b = va * (2.0 * b * c / d2) + vb * (-1.0 / det_f - 2.0 * b * b / d2) + vc * (2.0 * a * b / d2);
    let mut v_c = va * (1.0 / det_f - a * c / d2) + vb * (b * a / d2) + vc * (-a * a / d2);
    if v.compensation && det > 0.0 {
        v_a += v_comp * 0.5 * comp * (syy / det - c / det_f);
        v_c += v_comp * 0.5 * comp * (sxx / det - a / det_f);
        v_b += v_comp * 0.5 * comp * (-2.0 * sxy / det + 2.0 * b / det_f);
    }
    // S = var J J^T.
    let (v_sxx, v_sxy, v_syy) = (v_a, v_b, v_c);
    let v_var = v_sxx * (j00 * j00 + j02 * j02) + v_sxy * j02 * j12 + v_syy * (j11 * j11 + j12 * j12);
    let v_j00 = v_sxx * 2.0 * var * j00;
    let v_j02 = v_sxx * 2.0 * var * j02 + v_sxy * var * j12;
    let v_j11 = v_syy * 2.0 * var * j11;
    let v_j12 = v_syy * 2.0 * var * j12 + v_sxy * var * j02;

    // Camera-space point: projection, depth and the Jacobian's dependence on it.
    let mut v_p = [0.0f64; 3];
    v_p[0] += v_uv[0] * v.fx * rz;
    v_p[1] += v_uv[1] * v.fy * rz;
    v_p[2] += -v_uv[0] * v.fx * p[0] * rz * rz - v_uv[1] * v.fy * p[1] * rz * rz + v_z;
    v_p[2] += v_j00 * -v.fx * rz * rz + v_j11 * -v.fy * rz * rz;
    // j02 = -fx rx / z with rx = clamp(x / z): through rx (when unclamped) and through 1/z.
    let v_rx = v_j02 * -v.fx * rz;
    let v_ry = v_j12 * -v.fy * rz;
    v_p[2] += v_j02 * v.fx * rx * rz * rz + v_j12 * v.fy * ry * rz * rz;
    if rx_raw > -lim_xn && rx_raw < lim_xp {
        v_p[0] += v_rx * rz;
        v_p[2] += v_rx * -p[0] * rz * rz;
    }
    if ry_raw > -lim_yn && ry_raw < lim_yp {
        v_p[1] += v_ry * rz;
        v_p[2] += v_ry * -p[1] * rz * rz;
    }
    out.mean = [0, 1, 2].map(|k| r[0][k] * v_p[0] + r[1][k] * v_p[1] + r[2][k] * v_p[2]);

    // sigma: var = sigma^2 (+ filter3d), f3 = (sigma^2 / var)^1.5.
    out.sigma = v_var * 2.0 * sigma;
    if v.filter3d > 0.0 {
        let s2 = sigma * sigma;
        let q = s2 / (s2 + v.filter3d);
        let dq = 2.0 * sigma * v.filter3d / ((s2 + v.filter3d) * (s2 + v.filter3d));
        out.sigma += v_f3 * 1.5 * q.sqrt() * dq;
    }
    out
}
