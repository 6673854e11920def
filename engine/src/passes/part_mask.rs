//! A part of an avatar rendered alone (the release's hand and eye masks): its Gaussians gathered
//! into a compact set (`gather_rows`), rendered on black, its alpha scored by L1 against the
//! part's mesh rasterised as a coverage mask (`mesh_mask`) and, for hands, its colours by the
//! total variation inside its own alpha > 0.9 (`tv_loss`). The release detaches the geometry
//! from the TV term, and the mask term's cotangent is on alpha alone, so one backward takes
//! both with no feature channel reaching the geometry (`Cotangents::geometry_channels` 0):
//! the geometry's gradient is the mask term's, the colours' the TV term's (two backwards, one
//! a term, cost twice the time). Gradients are scattered back into the whole avatar's
//! (`gather_rows` scatter-adding), in the caller's recording.
use super::loss::{Channels, Loss, LossKind, LossTerm};
use super::render::{Forward, GpuGaussians, Renderer};
use super::render_bwd::{Cotangents, GpuGradients};
use crate::device::{Buffer, Device, Recorder, StageTimes, Texels};
use crate::scene::{Camera, RenderSettings, NEAR};
use crate::Result;
use persona_kernels::{GatherRowsPush, MeshMaskPush, MeshMaskSetupPush};
use std::collections::HashMap;

/// A rendered part's alpha and colour terms at one image size.
struct PartSize {
    /// [H,W] the mesh's coverage.
    target: Buffer,
    /// The mask's L1 (term 0) and, for a hand, the colours' TV (term 1).
    loss: Loss,
    /// Both terms' cotangents, no feature channel reaching the geometry.
    cot: Cotangents,
}

/// One part (a hand, the eyes): which Gaussians, its mesh, and its own render.
pub struct PartRender {
    pub name: String,
    m: u32,
    idx: Buffer,
    tris: Buffer,
    t: u32,
    compact: GpuGaussians,
    renderer: Renderer,
    /// The part's gradients: the geometry's from the mask term, the colours' from the TV.
    grads: GpuGradients,
    tv: bool,
    settings: RenderSettings,
    sizes: HashMap<(u32, u32), PartSize>,
    mask_scratch: MeshMaskScratch,
}

/// Pixel rows one `mesh_mask` invocation takes at most: a block's loops run rows x (width + 1)
/// iterations, which lavapipe stops after 65,535.
const MESH_MASK_ROWS: u32 = 32;

/// `record_mesh_mask`'s scratch: each triangle's projected corners and columns ([T,2] vec4,
/// `mesh_mask_setup`'s), grown to the largest mesh met (a recording keeps a replaced one
/// alive until its fence).
#[derive(Default)]
pub struct MeshMaskScratch(std::sync::Mutex<Option<Buffer>>);

impl MeshMaskScratch {
    fn at_least(&self, rec: &Recorder, bytes: u64) -> Result<Buffer> {
        let mut held = self.0.lock().unwrap_or_else(|e| e.into_inner());
        if held.as_ref().is_none_or(|b| b.size() < bytes) {
            *held = Some(Buffer::new(&rec.device(), "mesh_mask.screen", bytes)?);
        }
        Ok(held.as_ref().expect("allocated above").clone())
    }
}

/// Records `mesh_mask`: triangles `tris` [t,3] of `verts` [V,3] seen through `cam`, as a
/// coverage mask into `target` [H,W] (zeroed first): each triangle projected once
/// (`mesh_mask_setup`), then rasterised by blocks of rows.
pub fn record_mesh_mask(rec: &mut Recorder, scratch: &MeshMaskScratch, verts: &Buffer, tris: &Buffer, t: u32, target: &Buffer, cam: &Camera) -> Result<()> {
    rec.stage("mesh_mask");
    rec.fill(target, 0);
    if t == 0 {
        return Ok(());
    }
    let screen = &scratch.at_least(rec, 32 * t as u64)?;
    let setup = MeshMaskSetupPush {
        verts: verts.gpu(),
        tris: tris.gpu(),
        screen: screen.gpu(),
        rot: cam.rotation_row_major().map(|v| v as f32),
        trans: cam.trans.map(|x| x as f32),
        fx: cam.fx as f32,
        fy: cam.fy as f32,
        cx: cam.cx as f32,
        cy: cam.cy as f32,
        near: NEAR as f32,
        t,
        width: cam.width,
        _pad: 0,
    };
    rec.dispatch_lane_texels(&persona_kernels::MESH_MASK_SETUP_TEXELS, &setup, &[Texels::floats(verts), Texels::u32s(tris)], t as u64)?;
    let push = MeshMaskPush { screen: screen.gpu(), mask: target.gpu(), t, width: cam.width, height: cam.height, rows: (65_535 / (cam.width + 1)).clamp(1, MESH_MASK_ROWS) };
    let items = t as u64 * cam.height.div_ceil(push.rows) as u64;
    rec.dispatch_lane_texels(&persona_kernels::MESH_MASK_TEXELS, &push, &[Texels::vec4s(screen)], items)
}

/// What one part adds to a step: its terms' weights (0 leaves a term out).
#[derive(Clone, Copy, Debug)]
pub struct PartWeights {
    pub mask: f32,
    pub tv: f32,
}

impl PartRender {
    /// Gaussians `idx` (distinct) and triangles `tris` [T,3] (indices into the whole avatar's
    /// vertices); `tv`: also the colours' total variation. None when either is empty.
    pub fn new(dev: &Device, name: &str, idx: &[u32], tris: &[u32], tv: bool) -> Result<Option<PartRender>> {
        if idx.is_empty() || tris.is_empty() {
            return Ok(None);
        }
        let m = idx.len() as u32;
        let buf = |what: &str, len: u64| Buffer::new(dev, &format!("{name}.{what}"), len * 4);
        let compact = GpuGaussians { n: m, channels: 3, means: buf("means", 3 * m as u64)?, sigmas: buf("sigmas", m as u64)?, opacities: buf("opacities", m as u64)?, features: buf("features", 3 * m as u64)? };
        Ok(Some(PartRender {
            name: name.into(),
            m,
            idx: Buffer::from_slice(dev, &format!("{name}.idx"), idx)?,
            tris: Buffer::from_slice(dev, &format!("{name}.tris"), tris)?,
            t: (tris.len() / 3) as u32,
            compact,
            renderer: Renderer::new(dev)?,
            grads: GpuGradients::new(dev, m, 3)?,
            tv,
            settings: RenderSettings::persona(3),
            sizes: HashMap::new(),
            mask_scratch: MeshMaskScratch::default(),
        }))
    }

    /// Gaussians in the part.
    pub fn len(&self) -> usize {
        self.m as usize
    }

    pub fn is_empty(&self) -> bool {
        self.m == 0
    }

    /// Records the part's render, terms and backward: `full` is the whole avatar as rendered
    /// (colours in feature channels 0..3), `mesh` [V,3] the body mesh's vertices (seen through `cam` as the Gaussians),
    /// `grads` the whole avatar's gradients (added to). None when both weights are 0. The
    /// returned forward goes to `finish` after the fence.
    #[allow(clippy::too_many_arguments)]
    pub fn record(&mut self, rec: &mut Recorder, full: &GpuGaussians, mesh: &Buffer, cam: &Camera, grads: &GpuGradients, wt: PartWeights, deterministic: bool) -> Result<Option<Forward>> {
        if wt.mask == 0.0 && (wt.tv == 0.0 || !self.tv) {
            return Ok(None);
        }
        let (w, h) = (cam.width, cam.height);
        self.per_size(w, h)?;
        rec.stage("gather_rows");
        let c = full.channels;
        for (src, stride, dst, ch) in [(&full.means, 3, &self.compact.means, 3), (&full.sigmas, 1, &self.compact.sigmas, 1), (&full.opacities, 1, &self.compact.opacities, 1), (&full.features, c, &self.compact.features, 3)] {
            self.rows(rec, src, stride, dst, ch, ch, false)?;
        }
        let ps = self.sizes.get_mut(&(w, h)).expect("made above");
        record_mesh_mask(rec, &self.mask_scratch, mesh, &self.tris, self.t, &ps.target, cam)?;
        let fwd = self.renderer.record_frame(rec, &self.compact, cam, &self.settings)?;
        let geo = wt.mask != 0.0;
        let tv = self.tv && wt.tv != 0.0;
        ps.loss.set_weight(0, wt.mask);
        if self.tv {
            ps.loss.set_weight(1, wt.tv);
        }
        ps.loss.record(rec, &fwd, &ps.cot)?;
        self.renderer.record_backward(rec, &fwd, &self.compact, &ps.cot, &mut self.grads, deterministic)?;
        rec.stage("gather_rows");
        if geo {
            self.rows(rec, &self.grads.means, 3, &grads.means, 3, 3, true)?;
            self.rows(rec, &self.grads.sigmas, 1, &grads.sigmas, 1, 1, true)?;
        }
        if tv {
            self.rows(rec, &self.grads.features, 3, &grads.features, grads.channels, 3, true)?;
        }
        Ok(Some(fwd))
    }

    /// After the fence: whether the part's render is complete (`Renderer::finish`).
    pub fn finish(&mut self, fwd: &mut Forward, stages: StageTimes) -> Result<bool> {
        self.renderer.finish(fwd, stages)
    }

    /// The last step's unweighted (mask L1, total variation) at this size (0 for a term not run).
    pub fn values(&self, w: u32, h: u32) -> Result<(f32, f32)> {
        match self.sizes.get(&(w, h)) {
            Some(ps) => {
                let v = ps.loss.values()?;
                Ok((v[0], if self.tv { v[1] } else { 0.0 }))
            }
            None => Ok((0.0, 0.0)),
        }
    }

    /// The mesh's coverage at this size, after a step (for tests and figures).
    pub fn target(&self, dev: &Device, w: u32, h: u32) -> Result<Option<Vec<f32>>> {
        self.sizes.get(&(w, h)).map(|ps| ps.target.read_vec(dev, (w * h) as usize)).transpose()
    }

    /// Gathers `channels` values per listed row from `src` [N,src_stride] into `dst` [M,ch], or
    /// scatter-adds `src` [M,src_stride] into `dst` [N,dst_stride].
    #[allow(clippy::too_many_arguments)]
    fn rows(&self, rec: &mut Recorder, src: &Buffer, src_stride: u32, dst: &Buffer, dst_stride: u32, channels: u32, scatter: bool) -> Result<()> {
        let push = GatherRowsPush { idx: self.idx.gpu(), src: src.gpu(), dst: dst.gpu(), m: self.m, channels, src_stride, src_offset: 0, dst_stride, dst_offset: 0, scatter: scatter as u32, _pad: 0 };
        rec.dispatch(&push, self.m as u64 * channels as u64)
    }

    fn per_size(&mut self, w: u32, h: u32) -> Result<()> {
        if self.sizes.contains_key(&(w, h)) {
            return Ok(());
        }
        let dev = self.renderer.dev.clone();
        let target = Buffer::new(&dev, &format!("{}.mesh_mask", self.name), w as u64 * h as u64 * 4)?;
        let mut terms = vec![LossTerm { kind: LossKind::L1 { weight: None, mask: None }, channels: Channels::Alpha, target: target.clone(), weight: 0.0 }];
        if self.tv {
            terms.push(LossTerm { kind: LossKind::Tv { threshold: 0.9 }, channels: Channels::Features { first: 0, count: 3 }, target: target.clone(), weight: 0.0 });
        }
        let loss = Loss::new(&dev, w, h, terms)?;
        let mut cot = Cotangents::new(&dev, w, h, 3)?;
        cot.geometry_channels = 0;
        let ps = PartSize { target, loss, cot };
        self.sizes.insert((w, h), ps);
        Ok(())
    }
}
