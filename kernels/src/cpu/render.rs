//! The f64 reference renderer: the CPU twins composed in the GPU's order (project, depth
//! order, tile lists, rasterize). Same rules, no shared code path with the GPU beyond them.
use super::project::{project_splat, Splat};
use super::rasterize::rasterize_pixel;
use super::View;
use crate::TILE;

/// Images of one render, row-major.
#[derive(Clone, Debug)]
pub struct Rendered {
    pub width: u32,
    pub height: u32,
    pub channels: usize,
    /// [H,W,C]
    pub features: Vec<f64>,
    /// [H,W]
    pub alpha: Vec<f64>,
    /// [H,W]
    pub depth: Vec<f64>,
    /// [H,W] final transmittance
    pub transmittance: Vec<f64>,
    /// [H,W] entries of the tile list consumed
    pub last: Vec<u32>,
    /// (tile, Gaussian) pairs
    pub n_isects: u64,
}

/// Renders `means` [N,3], `sigmas` [N], `opacities` [N], `features` [N,C].
pub fn render_reference(
    view: &View,
    means: &[f32],
    sigmas: &[f32],
    opacities: &[f32],
    features: &[f32],
    channels: usize,
    background: &[f32],
) -> Rendered {
    let n = sigmas.len();
    let splats: Vec<Splat> = (0..n)
        .map(|i| {
            let m = [means[3 * i] as f64, means[3 * i + 1] as f64, means[3 * i + 2] as f64];
            project_splat(view, m, sigmas[i] as f64, opacities[i] as f64)
        })
        .collect();
    // Front to back by camera z; equal z: lower index first.
    let mut order: Vec<u32> = (0..n as u32).filter(|&i| splats[i as usize].visible).collect();
    order.sort_by(|&a, &b| splats[a as usize].z.total_cmp(&splats[b as usize].z).then(a.cmp(&b)));

    let (tx, ty) = view.tiles();
    let mut lists = vec![Vec::<u32>::new(); (tx * ty) as usize];
    let mut n_isects = 0u64;
    for &g in &order {
        let r = splats[g as usize].rect;
        for y in r[1]..r[3] {
            for x in r[0]..r[2] {
                lists[(y * tx + x) as usize].push(g);
                n_isects += 1;
            }
        }
    }

    let (w, h) = (view.width, view.height);
    let px_count = (w * h) as usize;
    let mut out = Rendered {
        width: w,
        height: h,
        channels,
        features: vec![0.0; px_count * channels],
        alpha: vec![0.0; px_count],
        depth: vec![0.0; px_count],
        transmittance: vec![0.0; px_count],
        last: vec![0; px_count],
        n_isects,
    };
    for py in 0..h {
        for px in 0..w {
            let list = &lists[((py / TILE) * tx + px / TILE) as usize];
            let p = rasterize_pixel(px, py, list, &splats, features, channels, background);
            let i = (py * w + px) as usize;
            out.features[i * channels..(i + 1) * channels].copy_from_slice(&p.features);
            out.alpha[i] = p.alpha;
            out.depth[i] = p.depth;
            out.transmittance[i] = p.transmittance;
            out.last[i] = p.last;
        }
    }
    out
}
