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

/// `project_splat` for every Gaussian.
pub fn project_all<T: Copy + Into<f64>>(view: &View, means: &[T], sigmas: &[T], opacities: &[T]) -> Vec<Splat> {
    (0..sigmas.len())
        .map(|i| project_splat(view, [means[3 * i].into(), means[3 * i + 1].into(), means[3 * i + 2].into()], sigmas[i].into(), opacities[i].into()))
        .collect()
}

/// Each tile's list: the visible splats whose box touches it, front to back by camera z,
/// equal z by lower index (what the GPU's depth sort, emission and stable tile sort give).
pub fn tile_lists(view: &View, splats: &[Splat]) -> Vec<Vec<u32>> {
    let mut order: Vec<u32> = (0..splats.len() as u32).filter(|&i| splats[i as usize].visible).collect();
    order.sort_by(|&a, &b| splats[a as usize].z.total_cmp(&splats[b as usize].z).then(a.cmp(&b)));
    let (tx, ty) = view.tiles();
    let mut lists = vec![Vec::<u32>::new(); (tx * ty) as usize];
    for &g in &order {
        let r = splats[g as usize].rect;
        for y in r[1]..r[3] {
            for x in r[0]..r[2] {
                lists[(y * tx + x) as usize].push(g);
            }
        }
    }
    lists
}

/// `tile_list`'s twin: the tiles whose range in `ranges` [tiles, 2] (start, end) is not
/// empty, in tile order (the kernel appends them in its subgroups' order of arrival).
pub fn tile_list(ranges: &[u32]) -> Vec<u32> {
    ranges.chunks(2).enumerate().filter(|(_, r)| r[1] > r[0]).map(|(t, _)| t as u32).collect()
}

/// Renders `means` [N,3], `sigmas` [N], `opacities` [N], `features` [N,C].
pub fn render_reference<T: Copy + Into<f64>>(
    view: &View,
    means: &[T],
    sigmas: &[T],
    opacities: &[T],
    features: &[T],
    channels: usize,
    background: &[f32],
) -> Rendered {
    render_over(view, means, sigmas, opacities, features, channels, background, None)
}

/// The background pixel `i` sees: its own from `image` [H,W,C] where given, else `background`.
fn pixel_background<'a>(background: &'a [f32], image: Option<&'a [f32]>, i: usize, channels: usize) -> &'a [f32] {
    image.map_or(background, |b| &b[i * channels..(i + 1) * channels])
}

/// `render_reference` composited over a per-pixel background [H,W,C] where given
/// (`Renderer::record_frame_over`).
#[allow(clippy::too_many_arguments)]
pub fn render_over<T: Copy + Into<f64>>(
    view: &View,
    means: &[T],
    sigmas: &[T],
    opacities: &[T],
    features: &[T],
    channels: usize,
    background: &[f32],
    background_image: Option<&[f32]>,
) -> Rendered {
    let splats = project_all(view, means, sigmas, opacities);
    let (tx, _) = view.tiles();
    let lists = tile_lists(view, &splats);
    let n_isects = lists.iter().map(|l| l.len() as u64).sum();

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
            let i = (py * w + px) as usize;
            let p = rasterize_pixel(px, py, list, &splats, features, channels, pixel_background(background, background_image, i, channels));
            out.features[i * channels..(i + 1) * channels].copy_from_slice(&p.features);
            out.alpha[i] = p.alpha;
            out.depth[i] = p.depth;
            out.transmittance[i] = p.transmittance;
            out.last[i] = p.last;
        }
    }
    out
}

/// Gradients of `sum(g_features * features) + sum(g_alpha * alpha) + sum(g_depth * depth)`.
#[derive(Clone, Debug)]
pub struct Gradients {
    /// [N,3]
    pub means: Vec<f64>,
    /// [N]
    pub sigmas: Vec<f64>,
    /// [N] raw opacities (before compensation)
    pub opacities: Vec<f64>,
    /// [N,C]
    pub features: Vec<f64>,
}

/// The f64 reference backward: the forward again, then `rasterize_pixel_bwd` for every pixel and
/// `project_bwd` for every Gaussian.
#[allow(clippy::too_many_arguments)]
pub fn render_backward_reference<T: Copy + Into<f64>>(
    view: &View,
    means: &[T],
    sigmas: &[T],
    opacities: &[T],
    features: &[T],
    channels: usize,
    background: &[f32],
    g_features: &[f32],
    g_alpha: &[f32],
    g_depth: &[f32],
) -> Gradients {
    render_backward_detached(view, means, sigmas, opacities, features, channels, channels, background, None, g_features, g_alpha, g_depth)
}

/// `render_backward_reference` where only the first `geometry_channels` channels' cotangents
/// reach the geometry (`rasterize_pixel_bwd_detached`), over a per-pixel background [H,W,C]
/// where given.
#[allow(clippy::too_many_arguments)]
pub fn render_backward_detached<T: Copy + Into<f64>>(
    view: &View,
    means: &[T],
    sigmas: &[T],
    opacities: &[T],
    features: &[T],
    channels: usize,
    geometry_channels: usize,
    background: &[f32],
    background_image: Option<&[f32]>,
    g_features: &[f32],
    g_alpha: &[f32],
    g_depth: &[f32],
) -> Gradients {
    use super::project::project_bwd;
    use super::rasterize::{rasterize_pixel_bwd_detached, SplatGrad};
    let n = sigmas.len();
    let mean = |i: usize| [means[3 * i].into(), means[3 * i + 1].into(), means[3 * i + 2].into()];
    let splats = project_all(view, means, sigmas, opacities);
    let (tx, _) = view.tiles();
    let lists = tile_lists(view, &splats);
    let mut grads = vec![SplatGrad::zero(channels); n];
    for py in 0..view.height {
        for px in 0..view.width {
            let list = &lists[((py / TILE) * tx + px / TILE) as usize];
            let i = (py * view.width + px) as usize;
            let background = pixel_background(background, background_image, i, channels);
            let out = rasterize_pixel(px, py, list, &splats, features, channels, background);
            let gf: Vec<f64> = g_features[i * channels..(i + 1) * channels].iter().map(|&x| x as f64).collect();
            rasterize_pixel_bwd_detached(px, py, list, &splats, features, channels, geometry_channels, background, &out, &gf, g_alpha[i] as f64, g_depth[i] as f64, &mut grads);
        }
    }
    let mut out = Gradients { means: vec![0.0; 3 * n], sigmas: vec![0.0; n], opacities: vec![0.0; n], features: vec![0.0; n * channels] };
    for i in 0..n {
        let g = &grads[i];
        let p = project_bwd(view, mean(i), sigmas[i].into(), opacities[i].into(), g.uv, g.conic, g.opacity, g.z);
        out.means[3 * i..3 * i + 3].copy_from_slice(&p.mean);
        out.sigmas[i] = p.sigma;
        out.opacities[i] = p.opacity;
        out.features[i * channels..(i + 1) * channels].copy_from_slice(&g.features);
    }
    out
}
