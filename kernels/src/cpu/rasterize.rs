//! CPU twin of `rasterize_fwd`: front-to-back blending of one pixel over its tile's list.
use super::project::Splat;

/// What `rasterize_fwd` writes for one pixel.
#[derive(Clone, Debug, Default)]
pub struct PixelOut {
    pub features: Vec<f64>,
    pub alpha: f64,
    pub depth: f64,
    pub transmittance: f64,
    /// Entries of the tile list consumed (index of the last blended one, plus one).
    pub last: u32,
}

/// Blends the splats of `list` (depth-sorted Gaussian indices) at pixel `(px, py)`.
pub fn rasterize_pixel<T: Copy + Into<f64>>(
    px: u32,
    py: u32,
    list: &[u32],
    splats: &[Splat],
    features: &[T],
    channels: usize,
    background: &[f32],
) -> PixelOut {
    let centre = [px as f64 + 0.5, py as f64 + 0.5];
    let mut t = 1.0f64;
    let mut acc = vec![0.0f64; channels];
    let mut depth = 0.0;
    let mut last = 0u32;
    for (j, &g) in list.iter().enumerate() {
        let s = &splats[g as usize];
        let d = [s.uv[0] - centre[0], s.uv[1] - centre[1]];
        let power = -0.5 * (s.conic[0] * d[0] * d[0] + s.conic[2] * d[1] * d[1]) - s.conic[1] * d[0] * d[1];
        if power > 0.0 {
            continue;
        }
        let alpha = (s.opacity * power.exp()).min(0.99);
        if alpha < 1.0 / 255.0 {
            continue;
        }
        let next_t = t * (1.0 - alpha);
        if next_t <= 1e-4 {
            break;
        }
        let w = alpha * t;
        for c in 0..channels {
            acc[c] += w * features[g as usize * channels + c].into();
        }
        depth += w * s.z;
        t = next_t;
        last = j as u32 + 1;
    }
    for c in 0..channels {
        acc[c] += t * background[c] as f64;
    }
    PixelOut { features: acc, alpha: 1.0 - t, depth, transmittance: t, last }
}

/// Gradients of one splat from one pixel (what `rasterize_bwd` accumulates per Gaussian).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SplatGrad {
    pub uv: [f64; 2],
    /// d/d conic (xx, xy, yy), xy as it appears once in the power.
    pub conic: [f64; 3],
    /// d/d effective opacity.
    pub opacity: f64,
    pub z: f64,
    pub features: Vec<f64>,
}

impl SplatGrad {
    pub fn zero(channels: usize) -> Self {
        SplatGrad { features: vec![0.0; channels], ..Default::default() }
    }
    pub fn add(&mut self, o: &SplatGrad) {
        for k in 0..2 {
            self.uv[k] += o.uv[k];
        }
        for k in 0..3 {
            self.conic[k] += o.conic[k];
        }
        self.opacity += o.opacity;
        self.z += o.z;
        for (a, b) in self.features.iter_mut().zip(&o.features) {
            *a += b;
        }
    }
}

/// Backward of `rasterize_pixel`: walks the pixel's list from its last blended entry back to
/// the front, rebuilding each transmittance from the final one, and adds each splat's
/// gradient to `grads[g]`. `g_features` [C], `g_alpha`, `g_depth` are the pixel's cotangents.
#[allow(clippy::too_many_arguments)]
pub fn rasterize_pixel_bwd<T: Copy + Into<f64>>(
    px: u32,
    py: u32,
    list: &[u32],
    splats: &[Splat],
    features: &[T],
    channels: usize,
    background: &[f32],
    out: &PixelOut,
    g_features: &[f64],
    g_alpha: f64,
    g_depth: f64,
    grads: &mut [SplatGrad],
) {
    rasterize_pixel_bwd_detached(px, py, list, splats, features, channels, channels, background, out, g_features, g_alpha, g_depth, grads)
}

/// `rasterize_pixel_bwd` where only the first `geometry_channels` channels' cotangents reach
/// the geometry (the later ones' features rendered with the geometry detached).
#[allow(clippy::too_many_arguments)]
pub fn rasterize_pixel_bwd_detached<T: Copy + Into<f64>>(
    px: u32,
    py: u32,
    list: &[u32],
    splats: &[Splat],
    features: &[T],
    channels: usize,
    geometry_channels: usize,
    background: &[f32],
    out: &PixelOut,
    g_features: &[f64],
    g_alpha: f64,
    g_depth: f64,
    grads: &mut [SplatGrad],
) {
    let centre = [px as f64 + 0.5, py as f64 + 0.5];
    let t_final = out.transmittance;
    let mut t = t_final;
    // Sums over the splats behind the current one: sum_j w_j f_j and sum_j w_j z_j.
    let mut behind = vec![0.0f64; channels];
    let mut behind_z = 0.0;
    for j in (0..out.last as usize).rev() {
        let g = list[j] as usize;
        let s = &splats[g];
        let d = [s.uv[0] - centre[0], s.uv[1] - centre[1]];
        let power = -0.5 * (s.conic[0] * d[0] * d[0] + s.conic[2] * d[1] * d[1]) - s.conic[1] * d[0] * d[1];
        if power > 0.0 {
            continue;
        }
        let gauss = power.exp();
        let raw = s.opacity * gauss;
        let alpha = raw.min(0.99);
        if alpha < 1.0 / 255.0 {
            continue;
        }
        t /= 1.0 - alpha; // transmittance before this splat
        let w = alpha * t;
        let ra = 1.0 / (1.0 - alpha);
        let gr = &mut grads[g];
        let mut v_alpha = 0.0;
        for c in 0..channels {
            let f: f64 = features[g * channels + c].into();
            gr.features[c] += w * g_features[c];
            if c < geometry_channels {
                v_alpha += g_features[c] * (t * f - (behind[c] + t_final * background[c] as f64) * ra);
                behind[c] += w * f;
            }
        }
        v_alpha += g_alpha * t_final * ra;
        v_alpha += g_depth * (t * s.z - behind_z * ra);
        gr.z += w * g_depth;
        behind_z += w * s.z;
        if raw < 0.99 {
            gr.opacity += v_alpha * gauss;
            let v_power = v_alpha * s.opacity * gauss;
            gr.conic[0] += v_power * -0.5 * d[0] * d[0];
            gr.conic[1] += v_power * -d[0] * d[1];
            gr.conic[2] += v_power * -0.5 * d[1] * d[1];
            gr.uv[0] += v_power * -(s.conic[0] * d[0] + s.conic[1] * d[1]);
            gr.uv[1] += v_power * -(s.conic[2] * d[1] + s.conic[1] * d[0]);
        }
    }
}
