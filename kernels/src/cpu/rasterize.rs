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
pub fn rasterize_pixel(
    px: u32,
    py: u32,
    list: &[u32],
    splats: &[Splat],
    features: &[f32],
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
            acc[c] += w * features[g as usize * channels + c] as f64;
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
