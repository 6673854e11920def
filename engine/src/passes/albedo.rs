//! The photo's albedo target (the release's `img_albedo`): the base render's colour moved from
//! the photo behind it to the photo's albedo (`composite_over`), scored by ImgLoss against the
//! albedo with the seams' image weight, so the colours learn the surface without its baked-in
//! shading. Its gradient returns to the render's colour and alpha cotangents.
use super::loss::{image_terms, Channels, Images, Loss};
use super::lpips::Lpips;
use super::render::Forward;
use super::render_bwd::Cotangents;
use crate::device::{Buffer, Device, Recorder, Texels};
use crate::Result;
use persona_kernels::{self as k, CompositeOverPush, CompositeOverSpec, ImageView};

/// One image size's albedo term.
pub struct AlbedoTerm {
    width: u32,
    height: u32,
    /// [H,W,3] f32 the photo's albedo (the caller writes it).
    pub target: Buffer,
    /// [H,W,3] f32 the colour over the albedo.
    x: Buffer,
    loss: Loss,
    cot: Cotangents,
}

impl AlbedoTerm {
    /// The term at `weight` (ImgLoss's 0.8 L1 + 0.2 (1 - SSIM)), per pixel times
    /// `pixel_weight` [H,W] where given (the seams').
    pub fn new(dev: &Device, width: u32, height: u32, weight: f32, pixel_weight: Option<&Buffer>) -> Result<AlbedoTerm> {
        let px = width as u64 * height as u64;
        let target = Buffer::new(dev, "albedo.target", px * 12)?;
        Ok(AlbedoTerm {
            width,
            height,
            x: Buffer::new(dev, "albedo.colour", px * 12)?,
            loss: Loss::new(dev, width, height, image_terms(Channels::Features { first: 0, count: 3 }, &target, weight, pixel_weight))?,
            target,
            cot: Cotangents::new(dev, width, height, 3)?,
        })
    }

    /// Records the term on the render `fwd` composited over `old_bg` [H,W,3], after the
    /// render's own loss (which zeroes `cot`): its gradient added to `cot`'s colour and alpha.
    /// With `lpips` (its weight, and a [1] factor on the GPU: the seam weights' mean), LPIPS
    /// joins it, as in the release's ImgLoss.
    pub fn record(&self, rec: &mut Recorder, fwd: &Forward, old_bg: &Buffer, cot: &Cotangents, lpips: Option<(&Lpips, f32, Option<&Buffer>)>) -> Result<()> {
        rec.stage("composite_over");
        let px = self.width * self.height;
        let push = CompositeOverPush {
            image: fwd.features.gpu(),
            alpha: fwd.alpha.gpu(),
            old_bg: old_bg.gpu(),
            new_bg: self.target.gpu(),
            v_x: self.cot.features.gpu(),
            x: self.x.gpu(),
            v_image: cot.features.gpu(),
            v_alpha: cot.alpha.gpu(),
            pixels: px,
            stride: fwd.channels,
            _pad0: 0,
            _pad1: 0,
        };
        // Texels where storage loads are lane loops (Mesa 22.3); mode 0 never reads v_x.
        let texels = [Texels::floats(&fwd.features), Texels::floats(&fwd.alpha), Texels::floats(old_bg), Texels::floats(&self.target), Texels::floats(&self.cot.features)];
        rec.dispatch_lane_texels_spec(&k::COMPOSITE_OVER_TEXELS, &push, &CompositeOverSpec { mode: 0 }, &texels, px as u64)?;
        let img = Images { width: self.width, height: self.height, channels: 3, features: &self.x, alpha: &fwd.alpha, depth: &fwd.depth };
        self.loss.record_images(rec, &img, &self.cot)?;
        if let Some((lp, wt, factor)) = lpips {
            lp.record_scaled(rec, &self.x, ImageView { stride: 3, offset: 0, channels: 3, pixels: px }, &self.target, Some((&self.cot.features, wt)), factor)?;
        }
        rec.stage("composite_over");
        rec.dispatch_lane_texels_spec(&k::COMPOSITE_OVER_TEXELS, &push, &CompositeOverSpec { mode: 1 }, &texels, px as u64)
    }

    /// The last step's term (weighted; LPIPS not included).
    pub fn total(&self) -> Result<f64> {
        self.loss.total()
    }
}
