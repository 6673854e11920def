//! The renderer's backward: from cotangents on the features, alpha and depth images to
//! gradients on every Gaussian's mean, sigma, opacity and features. `rasterize_bwd` walks each
//! tile back to front from what the forward saved; `project_bwd` goes through the projection.
//! Default: float atomics after a subgroup reduction. Deterministic: per-intersection partial
//! sums, then each Gaussian's in a fixed order (`accumulate_isects`): bitwise reproducible.
use super::render::{Forward, GpuGaussians, Renderer};
use crate::device::{Buffer, Device, Recorder, Texels};
use crate::{Error, Result};
use persona_kernels::{self as k, splat_grad_stride, AccumulateIsectsPush, ProjectBwdPush, ProjectBwdSpec, RasterizeBwdBlocksPush, RasterizeBwdBlocksSpec, RasterizeBwdPush, RasterizeBwdSpec};

/// Cotangents of one frame's images (what a loss writes).
pub struct Cotangents {
    pub width: u32,
    pub height: u32,
    pub channels: u32,
    /// The leading feature channels whose cotangents reach the geometry (all, unless set
    /// lower): later channels are treated as rendered with the geometry detached and give only
    /// their features' gradient.
    pub geometry_channels: u32,
    /// The leading feature channels that carry cotangents (all, unless set lower): the
    /// backward takes later channels' cotangents as zero without reading them, and their
    /// features' gradient is zero (the training render's seam map, which no loss reaches).
    pub cotangent_channels: u32,
    /// [H,W,C]
    pub features: Buffer,
    /// [H,W]
    pub alpha: Buffer,
    /// [H,W]
    pub depth: Buffer,
    /// Whether `depth` may hold a cotangent: a `Loss` that records into these cotangents sets
    /// it to whether a term reads the depth image (it zeroes `depth` otherwise); true unless
    /// so told. Without one the backward leaves the depth terms out (two fewer floats a pixel
    /// of state; the avatar's depth is a feature channel).
    pub depth_cotangent: std::sync::atomic::AtomicBool,
}

impl Cotangents {
    pub fn new(dev: &Device, width: u32, height: u32, channels: u32) -> Result<Cotangents> {
        let px = width as u64 * height as u64;
        Ok(Cotangents {
            width,
            height,
            channels,
            geometry_channels: channels,
            cotangent_channels: channels,
            features: Buffer::new(dev, "v_out_features", px * channels as u64 * 4)?,
            alpha: Buffer::new(dev, "v_out_alpha", px * 4)?,
            depth: Buffer::new(dev, "v_out_depth", px * 4)?,
            depth_cotangent: true.into(),
        })
    }

    /// Uploads host cotangents: features [H,W,C], alpha [H,W], depth [H,W].
    pub fn upload(dev: &Device, width: u32, height: u32, channels: u32, features: &[f32], alpha: &[f32], depth: &[f32]) -> Result<Cotangents> {
        let c = Cotangents::new(dev, width, height, channels)?;
        c.features.write(dev, 0, bytemuck::cast_slice(features))?;
        c.alpha.write(dev, 0, bytemuck::cast_slice(alpha))?;
        c.depth.write(dev, 0, bytemuck::cast_slice(depth))?;
        Ok(c)
    }
}

/// Per-Gaussian gradients on the GPU.
pub struct GpuGradients {
    pub n: u32,
    pub channels: u32,
    /// [N,3]
    pub means: Buffer,
    /// [N]
    pub sigmas: Buffer,
    /// [N] raw opacities
    pub opacities: Buffer,
    /// [N,C]
    pub features: Buffer,
    /// [N, splat_grad_stride(C)] splat-space gradients (uv, conic, opacity, z, -, features, zeros)
    pub splat: Buffer,
    /// [capacity, splat_grad_stride(C)] per intersection, deterministic mode only
    isect: Option<(Buffer, u32)>,
}

impl GpuGradients {
    pub fn new(dev: &Device, n: u32, channels: u32) -> Result<GpuGradients> {
        let n64 = n as u64;
        Ok(GpuGradients {
            n,
            channels,
            means: Buffer::new(dev, "v_means", n64 * 12)?,
            sigmas: Buffer::new(dev, "v_sigmas", n64 * 4)?,
            opacities: Buffer::new(dev, "v_opacities", n64 * 4)?,
            features: Buffer::new(dev, "v_features", n64 * channels as u64 * 4)?,
            splat: Buffer::new(dev, "v_splat", n64 * splat_grad_stride(channels) as u64 * 4)?,
            isect: None,
        })
    }

    /// (means [N,3], sigmas [N], opacities [N], features [N,C]) on the host.
    pub fn read(&self, dev: &Device) -> Result<(Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>)> {
        let n = self.n as usize;
        Ok((
            self.means.read_vec(dev, 3 * n)?,
            self.sigmas.read_vec(dev, n)?,
            self.opacities.read_vec(dev, n)?,
            self.features.read_vec(dev, n * self.channels as usize)?,
        ))
    }
}

impl Renderer {
    /// Records the backward of the forward render `fwd` of `g`.
    pub fn record_backward(&self, rec: &mut Recorder, fwd: &Forward, g: &GpuGaussians, cot: &Cotangents, grads: &mut GpuGradients, deterministic: bool) -> Result<()> {
        let (w, h, c) = (fwd.width, fwd.height, fwd.channels);
        if fwd.n != g.n || fwd.channels != g.channels {
            return Err(Error::Invalid(format!("backward of a render of {} Gaussians x {} applied to {} x {}", fwd.n, fwd.channels, g.n, g.channels)));
        }
        if (cot.width, cot.height, cot.channels) != (w, h, c) || (grads.n, grads.channels) != (g.n, g.channels) {
            return Err(Error::Invalid(format!(
                "backward sizes disagree: frame {w}x{h}x{c}, cotangents {}x{}x{}, gradients for {} Gaussians x {}",
                cot.width, cot.height, cot.channels, grads.n, grads.channels
            )));
        }
        let stride = splat_grad_stride(c);
        if deterministic && grads.isect.as_ref().is_none_or(|(_, cap)| *cap < fwd.capacity) {
            let b = Buffer::new(&self.dev, "v_isect", fwd.capacity as u64 * stride as u64 * 4)?;
            grads.isect = Some((b, fwd.capacity));
        }
        rec.stage("rasterize_bwd");
        rec.fill(&grads.splat, 0);
        if let Some((b, _)) = &grads.isect {
            if deterministic {
                rec.fill(b, 0);
            }
        }
        let v_isect = grads.isect.as_ref().map(|(b, _)| b);
        let push = RasterizeBwdPush {
            frame: fwd.frame.gpu(),
            tile_ranges: fwd.tile_ranges.gpu(),
            gaussian_from_isect: fwd.gaussian_from_isect.gpu(),
            emit_from_isect: fwd.emit_from_isect.gpu(),
            splat2d: fwd.splat2d.gpu(),
            features: g.features.gpu(),
            transmittance: fwd.transmittance.gpu(),
            last: fwd.last.gpu(),
            v_out_features: cot.features.gpu(),
            v_out_alpha: cot.alpha.gpu(),
            v_out_depth: cot.depth.gpu(),
            v_splat: grads.splat.gpu(),
            v_isect: v_isect.map_or(Default::default(), |b| b.gpu()),
            background: fwd.background.as_ref().map_or(Default::default(), |b| b.gpu()),
            tile_list: fwd.tile_list.as_ref().map_or(Default::default(), |(l, _)| l.gpu()),
        };
        let feat_texels = Texels::features(&g.features, c);
        let depth_cotangent = cot.depth_cotangent.load(std::sync::atomic::Ordering::Relaxed);
        let spec = RasterizeBwdSpec { channels: c, deterministic, geometry_channels: cot.geometry_channels.min(c), feat_texel: feat_texels.floats_per_texel(), cotangent_channels: cot.cotangent_channels.min(c), depth_cotangent };
        // The wide layout (a CPU device's) reads the list's entries as texels; past the texel
        // limit (a list or cloud too large) the narrow layout stages them instead.
        let (isects, emits, splats) = (&fwd.gaussian_from_isect, &fwd.emit_from_isect, &fwd.splat2d);
        let wide = rec.texel_layout(&[isects, emits, splats, &g.features]);
        let atomics = self.dev.info().float_atomics;
        if wide && !deterministic {
            // The forward's layout, culled as the forward culls (rasterize_bwd_blocks).
            let p = &push;
            let blocks = RasterizeBwdBlocksPush { frame: p.frame, tile_ranges: p.tile_ranges, transmittance: p.transmittance, last: p.last, v_out_features: p.v_out_features, v_out_alpha: p.v_out_alpha, v_out_depth: p.v_out_depth, v_splat: p.v_splat, background: p.background, tile_list: p.tile_list };
            // Broadcasts where they gather, as the forward's.
            let spec = RasterizeBwdBlocksSpec { channels: c, geometry_channels: spec.geometry_channels, feat_texel: spec.feat_texel, broadcast: rec.broadcasts_gather(), cotangent_channels: spec.cotangent_channels, depth_cotangent };
            let kernel = if atomics { &k::RASTERIZE_BWD_BLOCKS } else { &k::RASTERIZE_BWD_BLOCKS_CAS };
            let texels = [Texels::u32s(isects), Texels::vec4s(splats), feat_texels];
            dispatch_tiles(rec, fwd, kernel, &blocks, &spec, &texels)?;
        } else if wide {
            // The wide build serves the deterministic mode only (it has no atomics).
            let texels = [Texels::u32s(isects), Texels::u32s(emits), Texels::vec4s(splats), feat_texels];
            dispatch_tiles(rec, fwd, &k::RASTERIZE_BWD_WIDE, &push, &spec, &texels)?;
        } else {
            let kernel = if atomics { &k::RASTERIZE_BWD } else { &k::RASTERIZE_BWD_CAS };
            dispatch_tiles(rec, fwd, kernel, &push, &spec, &[])?;
        }
        if deterministic {
            rec.stage("accumulate_isects");
            let acc = AccumulateIsectsPush {
                gaussian_from_rank: fwd.gaussian_from_rank.gpu(),
                isect_offsets: fwd.isect_offsets.gpu(),
                counts: fwd.tile_counts.gpu(),
                v_isect: v_isect.map_or(Default::default(), |b| b.gpu()),
                v_splat: grads.splat.gpu(),
                n: g.n,
                stride,
            };
            rec.dispatch(&acc, g.n as u64)?;
        }
        rec.stage("project_bwd");
        let pb = ProjectBwdPush {
            frame: fwd.frame.gpu(),
            means: g.means.gpu(),
            sigmas: g.sigmas.gpu(),
            opacities: g.opacities.gpu(),
            v_splat: grads.splat.gpu(),
            v_means: grads.means.gpu(),
            v_sigmas: grads.sigmas.gpu(),
            v_opacities: grads.opacities.gpu(),
            v_features: grads.features.gpu(),
            stride,
            _pad: 0,
        };
        // The means as vec3s where the device has them, the splat gradients as vec4s: the
        // texel variant pays on both Mesa versions (`bench train-step --avatar --photo`:
        // `project_bwd` 0.65 of its time on 22.3.6, and 0.70 of the storage kernel's on 25.0.7).
        let means = Texels::features(&g.means, 3);
        let spec = ProjectBwdSpec { vec3: means.floats_per_texel() == 3 };
        let texels = [means, Texels::floats(&g.sigmas), Texels::floats(&g.opacities), Texels::vec4s(&grads.splat)];
        rec.dispatch_vec4_texels_spec(&persona_kernels::PROJECT_BWD_TEXELS, &pb, &spec, &texels, true, g.n as u64)?;
        Ok(())
    }

    /// Runs the backward of the forward render `fwd` of `g` and waits.
    pub fn backward(&self, fwd: &Forward, g: &GpuGaussians, cot: &Cotangents, grads: &mut GpuGradients, deterministic: bool) -> Result<()> {
        let mut rec = self.dev.recorder()?;
        self.record_backward(&mut rec, fwd, g, cot, grads, deterministic)?;
        rec.submit()?;
        Ok(())
    }
}

/// Dispatches a backward rasterizer over the tiles the forward rasterized: its tile list's
/// indirect dispatch where it took one (an empty tile adds no gradient), else every tile.
fn dispatch_tiles<P: persona_kernels::Push>(rec: &mut Recorder, fwd: &Forward, kernel: &k::Kernel, push: &P, spec: &P::Spec, texels: &[Texels]) -> Result<()> {
    match &fwd.tile_list {
        Some((_, args)) => rec.dispatch_indirect_texels(kernel, push, spec, texels, args, 0),
        None => rec.dispatch_texels(kernel, push, spec, texels, (fwd.width, fwd.height)),
    }
}
