//! The face's own terms on the photo (the release's `face_geo` and its four face-patch terms):
//! the whole avatar rendered over black with face-only colours, then composited over the image
//! behind by the face's own coverage m (`face_composite`, the release's `render_face_img`), so
//! other Gaussians in front of the face hide it and its gradient reaches every Gaussian's
//! geometry.
//! - `face_geo` (at the frame's camera, over a crop around the face: the term is 0 elsewhere):
//!   the face in its initial colours, L1 against the photo; only the geometry learns from it
//!   (the colours are constants).
//! - The face patch (at the patch's camera, a close-up of the face, 256x256 in the release):
//!   ImgLoss of the face's colour against the patch with the face's seams at image weight 0.1
//!   (`patch_face`), the seam term (the colour, geometry detached, against the auxiliary colour
//!   on the face's seam boundary, `patch_face_boundary`), the face's coverage L1 against the
//!   face mesh (`patch_mask_face`) and the initial colours' L1 (`patch_face_geo`), all x0.1.
//!
//! Each adds its gradient to the training render's means, sigmas and colour channels.
use super::loss::{image_terms, Channels, Images, Loss, LossKind, LossTerm};
use super::lpips::{Lpips, LpipsWeights};
use super::part_mask::{record_mesh_mask, MeshMaskScratch};
use super::render::{Forward, GpuGaussians, Renderer};
use super::render_bwd::{Cotangents, GpuGradients};
use super::seam::{SeamSettings, Seams};
use crate::device::{Buffer, Device, Recorder, StageTimes};
use crate::scene::{Camera, RenderSettings};
use crate::Result;
use persona_kernels::cpu::features::{FACE_CHANNELS, FACE_GEOMETRY_CHANNELS};
use persona_kernels::{FaceCompositePush, FaceCompositeSpec, FaceFeaturesPush, FaceFeaturesSpec, ImageView};
use std::collections::HashMap;

/// The terms' weights and the patch's seam settings.
#[derive(Clone, Copy, Debug)]
pub struct FaceWeights {
    /// `face_geo` (the release: 1).
    pub geo: f32,
    /// The four face-patch terms (the release: 0.1).
    pub patch: f32,
    /// LPIPS's weight inside the patch's ImgLoss terms (0: none).
    pub lpips: f32,
    /// The face's seams in the patch (the release's `patch_kernel_ratio` 0.06); None: no seam
    /// map, image weight 1 and no seam term.
    pub seams: Option<SeamSettings>,
}

/// Patch terms, in the loss's order.
const PATCH_FACE: usize = 0;
const PATCH_GEO: usize = 2;
const PATCH_BOUNDARY: usize = 3;
const PATCH_MASK: usize = 5;

struct GeoSize {
    /// [H,W,3] the photo's pixels in the crop.
    target: Buffer,
    x: Buffer,
    m: Buffer,
    loss: Loss,
    cot_x: Cotangents,
    cot: Cotangents,
}

struct PatchSize {
    /// [H,W,3] the patch's pixels (the caller writes them).
    target: Buffer,
    /// [H,W,9], [H,W,3], [H,W]: `face_composite`'s outputs.
    x: Buffer,
    y: Buffer,
    m: Buffer,
    /// [H,W] the face mesh's coverage and a zero boundary, without seams.
    mesh: Buffer,
    zeros: Buffer,
    seams: Option<Seams>,
    loss: Loss,
    lpips: Option<Lpips>,
    cot_x: Cotangents,
    cot: Cotangents,
}

pub struct FaceTerms {
    dev: Device,
    weights: FaceWeights,
    /// [N] f32 1 on the face; [N,3] the initial colours.
    face: Buffer,
    init: Buffer,
    /// The training render's Gaussians with `face_geo`'s four constant channels (the initial
    /// colour * f, f) and with the patch's sixteen (`face_features`, packed each step).
    geo: GpuGaussians,
    patch: GpuGaussians,
    /// The training render's features (colour at 0, `aux`, `canonical`).
    base_features: Buffer,
    base_channels: u32,
    aux: u32,
    canonical: u32,
    geo_renderer: Renderer,
    patch_renderer: Renderer,
    geo_grads: GpuGradients,
    patch_grads: GpuGradients,
    geo_sizes: HashMap<(u32, u32), GeoSize>,
    /// The crop the last `write_geo` chose.
    last_geo: Option<(u32, u32)>,
    patch_sizes: HashMap<(u32, u32), PatchSize>,
    lpips_weights: Option<LpipsWeights>,
    mask_scratch: MeshMaskScratch,
}

impl FaceTerms {
    /// For the training render `base` (its features: colour at 0, the auxiliary colour at
    /// `aux`, the canonical positions at `canonical`), the face flags `face` [N] (0 / 1) and the
    /// initial colours `init` [N,3]. None when no Gaussian is on the face.
    pub fn new(dev: &Device, base: &GpuGaussians, (aux, canonical): (u32, u32), face: &[f32], init: &[f32], weights: FaceWeights, lpips: Option<&LpipsWeights>) -> Result<Option<FaceTerms>> {
        let n = base.n;
        if !face.iter().any(|&f| f != 0.0) {
            return Ok(None);
        }
        let geo_features: Vec<f32> = (0..n as usize).flat_map(|i| [init[3 * i] * face[i], init[3 * i + 1] * face[i], init[3 * i + 2] * face[i], face[i]]).collect();
        let with = |features: Buffer, channels: u32| GpuGaussians { n, channels, means: base.means.clone(), sigmas: base.sigmas.clone(), opacities: base.opacities.clone(), features };
        Ok(Some(FaceTerms {
            dev: dev.clone(),
            weights,
            face: Buffer::from_slice(dev, "face.flags", face)?,
            init: Buffer::from_slice(dev, "face.init", init)?,
            geo: with(Buffer::from_slice(dev, "face.geo_features", &geo_features)?, 4),
            patch: with(Buffer::new(dev, "face.patch_features", n as u64 * FACE_CHANNELS as u64 * 4)?, FACE_CHANNELS as u32),
            base_features: base.features.clone(),
            base_channels: base.channels,
            aux,
            canonical,
            geo_renderer: Renderer::new(dev)?,
            patch_renderer: Renderer::new(dev)?,
            geo_grads: GpuGradients::new(dev, n, 4)?,
            patch_grads: GpuGradients::new(dev, n, FACE_CHANNELS as u32)?,
            geo_sizes: HashMap::new(),
            last_geo: None,
            patch_sizes: HashMap::new(),
            lpips_weights: lpips.cloned(),
            mask_scratch: MeshMaskScratch::default(),
        }))
    }

    /// Writes `face_geo`'s target for the photo `rgb` [H,W,3] seen by `cam` and returns the
    /// camera `record_geo` renders through: the box `face` [x, y, w, h] (the face patch's, in
    /// the photo's pixels) widened by a fifth on each side, or the whole photo. Outside the face's
    /// coverage the composite is the photo itself, so its L1 there is 0 and a crop that holds
    /// the face gives the whole photo's term (the mean keeps the whole photo's pixel count).
    pub fn write_geo(&mut self, cam: &Camera, rgb: &[f32], face: Option<[f64; 4]>) -> Result<Camera> {
        let (fw, fh) = (cam.width as f64, cam.height as f64);
        let [x0, y0, x1, y1] = match face {
            Some([x, y, w, h]) => [x - 0.2 * w, y - 0.2 * h, x + 1.2 * w, y + 1.2 * h],
            None => [0.0, 0.0, fw, fh],
        };
        let (x0, y0) = (x0.floor().clamp(0.0, fw - 1.0) as u32, y0.floor().clamp(0.0, fh - 1.0) as u32);
        let (x1, y1) = (x1.ceil().clamp(x0 as f64 + 1.0, fw) as u32, y1.ceil().clamp(y0 as f64 + 1.0, fh) as u32);
        let (w, h) = (x1 - x0, y1 - y0);
        let crop = crate::data::subject::face_camera(cam, [x0 as f64, y0 as f64, w as f64, h as f64], w, h);
        if !self.geo_sizes.contains_key(&(w, h)) {
            let dev = &self.dev;
            let px = w as u64 * h as u64;
            let target = Buffer::new(dev, "face.geo_target", px * 12)?;
            let term = LossTerm { kind: LossKind::L1 { weight: None, mask: None }, channels: Channels::Features { first: 0, count: 3 }, target: target.clone(), weight: 0.0 };
            let size = GeoSize { target, x: Buffer::new(dev, "face.geo_x", px * 12)?, m: Buffer::new(dev, "face.geo_m", px * 4)?, loss: Loss::new(dev, w, h, vec![term])?, cot_x: Cotangents::new(dev, w, h, 3)?, cot: Cotangents::new(dev, w, h, 4)? };
            self.geo_sizes.insert((w, h), size);
        }
        let s = self.geo_sizes.get_mut(&(w, h)).expect("made above");
        let pixels: Vec<f32> = (y0..y1).flat_map(|y| (x0..x1).flat_map(move |x| (0..3).map(move |c| (y, x, c)))).map(|(y, x, c)| rgb[3 * (y * cam.width + x) as usize + c]).collect();
        s.target.write(&self.dev, 0, bytemuck::cast_slice(&pixels))?;
        s.loss.set_weight(0, self.weights.geo * (w * h) as f32 / (cam.width * cam.height) as f32);
        self.last_geo = Some((w, h));
        Ok(crop)
    }

    /// Records `face_geo` seen by `cam` (`write_geo`'s camera), its gradient added to `grads`
    /// (the training render's). The forward goes to `finish` after the fence.
    pub fn record_geo(&mut self, rec: &mut Recorder, cam: &Camera, grads: &GpuGradients, deterministic: bool) -> Result<Forward> {
        let (w, h) = (cam.width, cam.height);
        let s = self.geo_sizes.get(&(w, h)).ok_or_else(|| crate::Error::Invalid(format!("face_geo at {w}x{h} before its target was written")))?;
        let fwd = self.geo_renderer.record_frame(rec, &self.geo, cam, &RenderSettings::persona(4))?;
        let px = w * h;
        let image = &s.target;
        let push = FaceCompositePush { render: fwd.features.gpu(), bg: image.gpu(), boundary: image.gpu(), v_x: s.cot_x.features.gpu(), v_m: s.cot_x.alpha.gpu(), x: s.x.gpu(), y: s.x.gpu(), m: s.m.gpu(), v_render: s.cot.features.gpu(), pixels: px, stride: 4, full: 0, _pad: 0 };
        rec.stage("face_composite");
        rec.dispatch_spec(&push, &FaceCompositeSpec { mode: 0 }, px as u64)?;
        s.loss.record_images(rec, &Images { width: w, height: h, channels: 3, features: &s.x, alpha: &s.m, depth: &s.m }, &s.cot_x)?;
        rec.stage("face_composite");
        rec.dispatch_spec(&push, &FaceCompositeSpec { mode: 1 }, px as u64)?;
        rec.fill(&s.cot.alpha, 0);
        rec.fill(&s.cot.depth, 0);
        self.geo_renderer.record_backward(rec, &fwd, &self.geo, &s.cot, &mut self.geo_grads, deterministic)?;
        add_geometry(rec, &self.geo_grads, grads)?;
        Ok(fwd)
    }

    /// Writes the face patch's pixels [H,W,3] (before `record_patch` at that size).
    pub fn write_patch(&mut self, width: u32, height: u32, rgb: &[f32]) -> Result<()> {
        self.patch_size(width, height)?;
        self.patch_sizes[&(width, height)].target.write(&self.dev, 0, bytemuck::cast_slice(rgb))
    }

    /// Records the four patch terms seen by `cam` (the patch's camera, after `write_patch`):
    /// `mesh` [V,3] the body mesh posed without offsets and `face_tris` [t,3] its face's
    /// triangles. The gradient is added to `grads`; the forward goes to `finish` after the fence.
    #[allow(clippy::too_many_arguments)]
    pub fn record_patch(&mut self, rec: &mut Recorder, cam: &Camera, mesh: &Buffer, face_tris: &Buffer, t: u32, grads: &GpuGradients, deterministic: bool) -> Result<Forward> {
        let (w, h) = (cam.width, cam.height);
        self.patch_size(w, h)?;
        let n = self.patch.n;
        rec.stage("face_features");
        let pack = FaceFeaturesPush {
            features: self.base_features.gpu(),
            face: self.face.gpu(),
            init: self.init.gpu(),
            v_face: self.patch_grads.features.gpu(),
            out_: self.patch.features.gpu(),
            v_features: grads.features.gpu(),
            n,
            stride: self.base_channels,
            aux: self.aux,
            canonical: self.canonical,
            _pad0: 0,
            _pad1: 0,
        };
        rec.dispatch_spec(&pack, &FaceFeaturesSpec { mode: 0 }, n as u64)?;
        let fwd = self.patch_renderer.record_frame(rec, &self.patch, cam, &RenderSettings::persona(FACE_CHANNELS))?;
        let s = &self.patch_sizes[&(w, h)];
        let boundary = match (&s.seams, &self.weights.seams) {
            (Some(seams), Some(set)) => {
                seams.record_map(rec, &fwd, mesh, face_tris, t, cam, set)?;
                seams.boundary_map()
            }
            _ => {
                record_mesh_mask(rec, &self.mask_scratch, mesh, face_tris, t, &s.mesh, cam)?;
                rec.fill(&s.zeros, 0);
                &s.zeros
            }
        };
        let px = w * h;
        let push = FaceCompositePush { render: fwd.features.gpu(), bg: s.target.gpu(), boundary: boundary.gpu(), v_x: s.cot_x.features.gpu(), v_m: s.cot_x.alpha.gpu(), x: s.x.gpu(), y: s.y.gpu(), m: s.m.gpu(), v_render: s.cot.features.gpu(), pixels: px, stride: FACE_CHANNELS as u32, full: 1, _pad: 0 };
        rec.stage("face_composite");
        rec.dispatch_spec(&push, &FaceCompositeSpec { mode: 0 }, px as u64)?;
        s.loss.record_images(rec, &Images { width: w, height: h, channels: 9, features: &s.x, alpha: &s.m, depth: &s.m }, &s.cot_x)?;
        if let Some(lp) = &s.lpips {
            // ImgLoss's LPIPS, scaled by the seam weights' mean as the release's broadcast does.
            let wt = self.weights.lpips * self.weights.patch;
            let view = |offset: u32| ImageView { stride: 9, offset, channels: 3, pixels: px };
            if let Some(seams) = &s.seams {
                lp.record(rec, &s.x, view(6), &s.y, Some((&s.cot_x.features, wt)))?;
                lp.record_scaled(rec, &s.x, view(3), &s.target, Some((&s.cot_x.features, wt)), Some(seams.mean_weight()))?;
            } else {
                lp.record(rec, &s.x, view(3), &s.target, Some((&s.cot_x.features, wt)))?;
            }
        }
        rec.stage("face_composite");
        rec.dispatch_spec(&push, &FaceCompositeSpec { mode: 1 }, px as u64)?;
        rec.fill(&s.cot.alpha, 0);
        rec.fill(&s.cot.depth, 0);
        self.patch_renderer.record_backward(rec, &fwd, &self.patch, &s.cot, &mut self.patch_grads, deterministic)?;
        add_geometry(rec, &self.patch_grads, grads)?;
        rec.stage("face_features");
        rec.dispatch_spec(&pack, &FaceFeaturesSpec { mode: 1 }, n as u64)?;
        Ok(fwd)
    }

    /// After the fence: whether `face_geo`'s render is complete (`Renderer::finish`).
    pub fn finish_geo(&mut self, fwd: &mut Forward, stages: StageTimes) -> Result<bool> {
        self.geo_renderer.finish(fwd, stages)
    }

    /// After the fence: whether the patch's render is complete.
    pub fn finish_patch(&mut self, fwd: &mut Forward, stages: StageTimes) -> Result<bool> {
        self.patch_renderer.finish(fwd, stages)
    }

    /// The last `face_geo` (weighted, as a mean over the whole photo), 0 before any.
    pub fn geo_total(&self) -> Result<f64> {
        self.last_geo.and_then(|k| self.geo_sizes.get(&k)).map_or(Ok(0.0), |s| s.loss.total())
    }

    /// The last patch terms at this size (weighted; LPIPS not included), 0 before any.
    pub fn patch_total(&self, w: u32, h: u32) -> Result<f64> {
        self.patch_sizes.get(&(w, h)).map_or(Ok(0.0), |s| s.loss.total())
    }

    /// The last patch terms' unweighted values: face colour L1, its SSIM, initial colour L1,
    /// seam L1, seam SSIM, coverage L1.
    pub fn patch_values(&self, w: u32, h: u32) -> Result<Vec<f32>> {
        self.patch_sizes.get(&(w, h)).map_or(Ok(Vec::new()), |s| s.loss.values())
    }

    /// The last patch step's composite x [H,W,9] (the initial colour, the face colour, the
    /// seam pair's colour), the face's coverage m [H,W] and the face mesh's [H,W], for tests
    /// and figures.
    pub fn patch_images(&self, w: u32, h: u32) -> Result<Option<[Vec<f32>; 3]>> {
        let px = (w * h) as usize;
        let get = |s: &PatchSize| -> Result<[Vec<f32>; 3]> {
            let mesh = s.seams.as_ref().map_or(&s.mesh, |x| x.face_mask());
            Ok([s.x.read_vec(&self.dev, 9 * px)?, s.m.read_vec(&self.dev, px)?, mesh.read_vec(&self.dev, px)?])
        };
        self.patch_sizes.get(&(w, h)).map(get).transpose()
    }

    fn patch_size(&mut self, w: u32, h: u32) -> Result<()> {
        if self.patch_sizes.contains_key(&(w, h)) {
            return Ok(());
        }
        let dev = &self.dev;
        let px = w as u64 * h as u64;
        let b = |name: &str, k: u64| Buffer::new(dev, &format!("face.patch_{name}"), px * k * 4);
        let (target, mesh, y) = (b("target", 3)?, b("mesh", 1)?, b("y", 3)?);
        let seams = match self.weights.seams {
            Some(_) => Some(Seams::new(dev, w, h, 0.0)?),
            None => None,
        };
        let wt = self.weights.patch;
        let mut terms = image_terms(Channels::Features { first: 3, count: 3 }, &target, wt, seams.as_ref().map(|s| s.weight()));
        terms.push(LossTerm { kind: LossKind::L1 { weight: None, mask: None }, channels: Channels::Features { first: 0, count: 3 }, target: target.clone(), weight: wt });
        terms.extend(image_terms(Channels::Features { first: 6, count: 3 }, &y, if seams.is_some() { wt } else { 0.0 }, None));
        let coverage = seams.as_ref().map_or(&mesh, |s| s.face_mask()).clone();
        terms.push(LossTerm { kind: LossKind::L1 { weight: None, mask: None }, channels: Channels::Alpha, target: coverage, weight: wt });
        debug_assert_eq!((terms.len(), PATCH_FACE, PATCH_GEO, PATCH_BOUNDARY, PATCH_MASK), (6, 0, 2, 3, 5));
        let lpips = match &self.lpips_weights {
            Some(lw) if self.weights.lpips != 0.0 && lw.net.sizes(h, w).is_some() => Some(Lpips::new(dev, lw, w, h)?),
            _ => None,
        };
        let mut cot = Cotangents::new(dev, w, h, FACE_CHANNELS as u32)?;
        cot.geometry_channels = FACE_GEOMETRY_CHANNELS as u32;
        let size = PatchSize { x: b("x", 9)?, m: b("m", 1)?, zeros: b("zeros", 1)?, loss: Loss::new(dev, w, h, terms)?, cot_x: Cotangents::new(dev, w, h, 9)?, cot, target, y, mesh, seams, lpips };
        self.patch_sizes.insert((w, h), size);
        Ok(())
    }
}

/// Adds a face render's mean and sigma gradients into the training render's.
fn add_geometry(rec: &mut Recorder, from: &GpuGradients, to: &GpuGradients) -> Result<()> {
    rec.stage("add_vectors");
    let n = from.n as u64;
    for (a, b, len) in [(&to.means, &from.means, 3 * n), (&to.sigmas, &from.sigmas, n)] {
        super::record_add_vectors(rec, a, b, a, len)?;
    }
    Ok(())
}
