//! The photo's seam boundaries (the release's `get_boundary`, `img_boundary`): where the
//! canonical positions, rendered as colours in the training render, change fast (parts of the
//! body far apart on the template meet in the image: an arm in front of the torso), one photo
//! cannot tell which side a pixel's colour belongs to. `seam_edges` marks the Sobel edges of that map off the face mesh, `seam_dilate`
//! widens them by a square sized from the silhouette's box and turns them into the photo's
//! image weight (`low` on a seam, 1 elsewhere), and the seam term pulls the colour under the
//! seams towards the auxiliary colour (`rgb_aux`, learnt from generated frames only) with the
//! geometry detached: ImgLoss(colour * b, aux * b), its gradient handed to the render's
//! auxiliary channels (`seam_images`), which reach no geometry and go to the colour.
use super::loss::{image_terms, record_sum, Channels, Images, Loss};
use super::lpips::Lpips;
use super::part_mask::{record_mesh_mask, MeshMaskScratch};
use super::render::Forward;
use super::render_bwd::Cotangents;
use crate::device::{Buffer, Device, Recorder, Texels};
use crate::scene::Camera;
use crate::Result;
use persona_kernels::{ImageView, SeamDilatePush, SeamEdgesPush, SeamImagesPush, SeamImagesSpec};

/// The seam map's constants (the release's `boundary_thr`, `img_kernel_ratio`, the image
/// weight on a seam) and where the training render keeps the maps.
#[derive(Clone, Copy, Debug)]
pub struct SeamSettings {
    pub threshold: f32,
    pub ratio: f32,
    pub low: f32,
    /// The first channel of the auxiliary colour and of the canonical positions.
    pub aux: u32,
    pub canonical: u32,
    /// The feature channel whose value above 0.9 sizes the dilation (None: the render's alpha;
    /// the face patch's seams use the face's own coverage).
    pub coverage: Option<u32>,
}

/// One image size's seam map and term.
pub struct Seams {
    width: u32,
    height: u32,
    /// [H,W] f32 the face mesh's coverage, the edges, the first dilation pass.
    face: Buffer,
    edges: Buffer,
    tmp: Buffer,
    /// [H,W] f32 the boundary (0 / 1) and the image weight.
    boundary: Buffer,
    weight: Buffer,
    /// [4] u32 the alpha > 0.9 box.
    bbox: Buffer,
    /// [1] f32 the image weight's mean (what the release's weighted ImgLoss scales LPIPS by),
    /// and its reduction's scratch.
    mean: Buffer,
    partial: Buffer,
    /// [H,W,3] f32 colour * b and aux * b.
    x: Buffer,
    y: Buffer,
    loss: Loss,
    cot: Cotangents,
    mask_scratch: MeshMaskScratch,
}

impl Seams {
    /// The term at `weight` (the release's 1, inside ImgLoss's 0.8 L1 + 0.2 (1 - SSIM)).
    pub fn new(dev: &Device, width: u32, height: u32, weight: f32) -> Result<Seams> {
        let px = width as u64 * height as u64;
        let b = |name: &str, k: u64| Buffer::new(dev, &format!("seam.{name}"), px * k * 4);
        let y = b("aux", 3)?;
        Ok(Seams {
            width,
            height,
            face: b("face", 1)?,
            edges: b("edges", 1)?,
            tmp: b("tmp", 1)?,
            boundary: b("boundary", 1)?,
            weight: b("weight", 1)?,
            bbox: Buffer::new(dev, "seam.box", 16)?,
            mean: Buffer::new(dev, "seam.mean_weight", 16)?,
            partial: Buffer::new(dev, "seam.partial", 2 * (px.div_ceil(4096) * 4).next_multiple_of(16))?,
            x: b("colour", 3)?,
            loss: Loss::new(dev, width, height, image_terms(Channels::Features { first: 0, count: 3 }, &y, weight, None))?,
            y,
            cot: Cotangents::new(dev, width, height, 3)?,
            mask_scratch: MeshMaskScratch::default(),
        })
    }

    /// [H,W] the face mesh's coverage (after `record_map`).
    pub fn face_mask(&self) -> &Buffer {
        &self.face
    }

    /// [H,W] the boundary, 0 / 1 (after `record_map` or `record_ones`).
    pub fn boundary_map(&self) -> &Buffer {
        &self.boundary
    }

    /// [H,W] the image weight the base and refined image terms read (`record_map` or
    /// `record_ones` writes it).
    pub fn weight(&self) -> &Buffer {
        &self.weight
    }

    /// [1] f32 the image weight's mean (after `record_map` or `record_ones`).
    pub fn mean_weight(&self) -> &Buffer {
        &self.mean
    }

    /// The last step's mean image weight.
    pub fn mean_weight_value(&self, dev: &Device) -> Result<f32> {
        Ok(self.mean.read_vec::<f32>(dev, 1)?[0])
    }

    /// A frame without seams (a generated one): weight 1 everywhere, no boundary.
    pub fn record_ones(&self, rec: &mut Recorder) {
        rec.fill(&self.weight, 1f32.to_bits());
        rec.fill(&self.mean, 1f32.to_bits());
        rec.fill(&self.boundary, 0);
    }

    /// The photo's boundary and image weight from the training render `fwd` (its alpha and
    /// its canonical-position channels) and the face's triangles `face_tris` [t,3] of `mesh`,
    /// before the image terms that read the weight.
    #[allow(clippy::too_many_arguments)]
    pub fn record_map(&self, rec: &mut Recorder, fwd: &Forward, mesh: &Buffer, face_tris: &Buffer, t: u32, cam: &Camera, s: &SeamSettings) -> Result<()> {
        let (w, h) = (self.width, self.height);
        record_mesh_mask(rec, &self.mask_scratch, mesh, face_tris, t, &self.face, cam)?;
        rec.stage("seam_edges");
        rec.fill(&self.bbox, 0);
        let px = w as u64 * h as u64;
        let (alpha, alpha_stride, alpha_offset) = match s.coverage {
            Some(c) => (&fwd.features, fwd.channels, c),
            None => (&fwd.alpha, 1, 0),
        };
        let push = SeamEdgesPush { image: fwd.features.gpu(), alpha: alpha.gpu(), face: self.face.gpu(), edges: self.edges.gpu(), bbox: self.bbox.gpu(), width: w, height: h, stride: fwd.channels, offset: s.canonical, threshold: s.threshold, alpha_stride, alpha_offset, _pad: 0 };
        rec.dispatch(&push, seam_edges_items(w, h))?;
        for (axis, src, dst) in [(0, &self.edges, &self.tmp), (1, &self.tmp, &self.boundary)] {
            let push = SeamDilatePush { src: src.gpu(), bbox: self.bbox.gpu(), dst: dst.gpu(), weight: self.weight.gpu(), width: w, height: h, axis, ratio: s.ratio, low: s.low, _pad: 0 };
            rec.dispatch(&push, seam_dilate_items(w, h, axis))?;
        }
        record_sum(rec, &self.weight, px as u32, 1.0 / px as f32, &self.partial, &self.mean, 0)
    }

    /// The seam term on the photo, after the render's own loss (which zeroes `cot`): its
    /// gradient added to `cot`'s auxiliary channels. With `lpips` (and its weight), LPIPS joins
    /// it, as in the release's ImgLoss.
    pub fn record_term(&self, rec: &mut Recorder, fwd: &Forward, cot: &Cotangents, s: &SeamSettings, lpips: Option<(&Lpips, f32)>) -> Result<()> {
        rec.stage("seam_images");
        let px = self.width * self.height;
        let images = SeamImagesPush { image: fwd.features.gpu(), boundary: self.boundary.gpu(), v_x: self.cot.features.gpu(), x: self.x.gpu(), y: self.y.gpu(), v_image: cot.features.gpu(), pixels: px, stride: fwd.channels, aux: s.aux, _pad: 0 };
        // Texels where storage loads are lane loops (Mesa 22.3); mode 0 never reads v_x.
        let texels = [Texels::floats(&fwd.features), Texels::floats(&self.boundary), Texels::floats(&self.cot.features)];
        rec.dispatch_lane_texels_spec(&persona_kernels::SEAM_IMAGES_TEXELS, &images, &SeamImagesSpec { mode: 0 }, &texels, px as u64)?;
        let img = Images { width: self.width, height: self.height, channels: 3, features: &self.x, alpha: &self.boundary, depth: &self.boundary };
        self.loss.record_images(rec, &img, &self.cot)?;
        if let Some((lp, wt)) = lpips {
            lp.record(rec, &self.x, ImageView { stride: 3, offset: 0, channels: 3, pixels: px }, &self.y, Some((&self.cot.features, wt)))?;
        }
        rec.stage("seam_images");
        rec.dispatch_lane_texels_spec(&persona_kernels::SEAM_IMAGES_TEXELS, &images, &SeamImagesSpec { mode: 1 }, &texels, px as u64)
    }

    /// The last step's seam term (0.8 L1 + 0.2 (1 - SSIM), weighted; LPIPS not included).
    pub fn total(&self) -> Result<f64> {
        self.loss.total()
    }

    /// The last step's boundary [H,W] (0 / 1), for tests and figures.
    pub fn boundary(&self, dev: &Device) -> Result<Vec<f32>> {
        self.boundary.read_vec(dev, (self.width * self.height) as usize)
    }

    /// The last step's image weight [H,W].
    pub fn weights(&self, dev: &Device) -> Result<Vec<f32>> {
        self.weight.read_vec(dev, (self.width * self.height) as usize)
    }
}

/// Invocations of `seam_edges` for a w x h map: one a run of its pixels along x.
pub fn seam_edges_items(w: u32, h: u32) -> u64 {
    w.div_ceil(persona_kernels::consts::seam_edges::RUN) as u64 * h as u64
}

/// Invocations of `seam_dilate` along `axis` (0: x, 1: y) of a w x h map: one a run of pixels
/// along the axis.
pub fn seam_dilate_items(w: u32, h: u32, axis: u32) -> u64 {
    let run = persona_kernels::consts::seam_dilate::RUN;
    if axis == 0 { w.div_ceil(run) as u64 * h as u64 } else { h.div_ceil(run) as u64 * w as u64 }
}
