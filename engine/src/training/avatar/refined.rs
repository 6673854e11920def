//! The refined render (the release's `asset_refined`): the network's offsets on top of the mean
//! offsets, skinned and rendered with the same sixteen channels as the base render but its
//! own geometry (its posed mesh's normals, its depth, its canonical positions for the seams),
//! scored by the base's terms at image weight `refined_image_weight` (the release's
//! `img_refined`, `geo_refined`), the auxiliary colour on generated frames (`img_aux_refined`)
//! and on the photo the seam term on its own seam map (`img_boundary_refined`). Its gradients
//! reach the shared learnables (scales, colour, segmentation and auxiliary logits), the mean
//! offsets and the pose through its skinning, and the network and triplane through
//! `deform_bwd`. Without geometry (three channels) it renders the base's colours.
use super::*;
use crate::device::Recorder;
use crate::passes::render::Forward;
use crate::passes::skin::GpuAvatar;
use crate::passes::record_add_vectors;
use crate::training::adam::Adam;
use persona_kernels::net::DeformNet;

/// The network's parameters are Adam's ("network": packed in `deform_bwd`'s order,
/// "triplane"), copied into the forward's layouts each step.
pub(super) struct Refined {
    pub net: GpuDeformNet,
    grads: GpuDeformGrads,
    points: Buffer,
    pub dominant: Buffer,
    h_tri: Buffer,
    /// [N,3] network offsets, then mean offsets + network offsets.
    net_offsets: Buffer,
    offsets: Buffer,
    /// The refined posed Gaussians (sigmas shared with the base render; its own features
    /// with geometry).
    pub posed: GpuGaussians,
    pub renderer: Renderer,
    render_grads: GpuGradients,
    /// [N,3] d loss / d (refined canonical offsets).
    pub d_offsets: Buffer,
    geo: Option<RefinedGeometry>,
}

/// With geometry: the refined mesh's normals (unit and raw, [N,3]), their gradient, and the
/// logits' gradients from the refined render ([N,3] each), added to the base's after its own.
struct RefinedGeometry {
    normals: Buffer,
    raw: Buffer,
    v_normals: Buffer,
    v_color: Buffer,
    v_seg: Buffer,
    v_aux: Buffer,
}

/// What one step's refined render reads from the trainer.
pub(super) struct RefinedStep<'a> {
    pub gpu: &'a GpuAvatar,
    pub adam: &'a Adam,
    pub ps: &'a PerSize,
    pub cam: &'a crate::scene::Camera,
    pub settings: &'a RenderSettings,
    pub cfg: &'a TrainConfig,
    pub regs: &'a Regularizers,
    pub pose6d: &'a [f64],
    pub photo: bool,
    /// The photo's seam map inputs: the mesh posed without offsets, the face's triangles.
    pub seams: Option<(&'a Buffer, &'a Buffer, u32, &'a SeamSettings)>,
    pub centre: [f32; 3],
    pub subdivisions: u32,
    pub deterministic: bool,
    pub float_atomics: bool,
    pub v_transforms: &'a Buffer,
}

impl Refined {
    /// With `deterministic`, the network's backward sums the triplane's gradient in a fixed
    /// order (`GpuDeformNet::deterministic_gradients`), so a run repeats bit for bit.
    pub fn new(dev: &Device, avatar: &Avatar, gpu: &GpuAvatar, adam: &Adam, net: &DeformNet, geometry: bool, deterministic: bool) -> Result<Refined> {
        let n = avatar.n as u64;
        let mut gnet = GpuDeformNet::upload(dev, net, &avatar.ring_mask)?;
        gnet.params = adam.group("network").param.clone();
        gnet.triplane = adam.group("triplane").param.clone();
        let mut grads = if deterministic { gnet.deterministic_gradients(dev, n as u32)? } else { gnet.gradients(dev, n as u32)? };
        grads.params = adam.group("network").grad.clone();
        grads.triplane = adam.group("triplane").grad.clone();
        let b = |name: &str, k: u64| Buffer::new(dev, &format!("refined.{name}"), n * k * 4);
        let c = gpu.posed.channels;
        let features = if geometry { b("features", c as u64)? } else { gpu.posed.features.clone() };
        let geo = if geometry { Some(RefinedGeometry { normals: b("normals", 3)?, raw: b("normals_raw", 3)?, v_normals: b("v_normals", 3)?, v_color: b("v_color", 3)?, v_seg: b("v_seg", 3)?, v_aux: b("v_aux", 3)? }) } else { None };
        Ok(Refined {
            points: Buffer::from_slice(dev, "refined.points", &triplane_points(&avatar.template_positions))?,
            dominant: Buffer::from_slice(dev, "refined.dominant", &network_dominant(avatar))?,
            h_tri: b("h_tri", gnet.hidden as u64)?,
            net_offsets: b("net_offsets", 3)?,
            offsets: b("offsets", 3)?,
            posed: GpuGaussians { n: n as u32, channels: c, means: b("posed_means", 3)?, sigmas: gpu.posed.sigmas.clone(), opacities: gpu.posed.opacities.clone(), features },
            renderer: Renderer::new(dev)?,
            render_grads: GpuGradients::new(dev, n as u32, c)?,
            d_offsets: b("d_offsets", 3)?,
            net: gnet,
            grads,
            geo,
        })
    }

    /// Records the refined render, its terms and its backward down to the network, the mean
    /// offsets' gradient (`d_offsets`, added by the caller) and the joint transforms'; adds its
    /// scale gradient (and without geometry its features') into the base render's `grads`.
    /// The forward goes to `finish` after the fence.
    pub fn record(&mut self, rec: &mut Recorder, s: &RefinedStep, grads: &GpuGradients) -> Result<Forward> {
        let (gpu, a, ps, cfg) = (s.gpu, s.adam, s.ps, s.cfg);
        let (nn, n) = (gpu.n, gpu.n as u64);
        rec.stage("deform");
        self.net.record_sync_from_params(rec)?;
        self.net.record_triplane(rec, &self.points, &self.h_tri, nn)?;
        self.net.record_pose(rec, s.pose6d);
        self.net.record_frame(rec, &self.h_tri, &self.dominant, &self.net_offsets, nn)?;
        // The base render's offsets (mean offsets and the expression) plus the network's.
        record_add_vectors(rec, &gpu.offsets, &self.net_offsets, &self.offsets, 3 * n)?;
        rec.stage("lbs_fwd");
        gpu.record_skin_of(rec, Some(&self.offsets), &self.posed.means, nn)?;
        if let Some(g) = &self.geo {
            gpu.record_normals_of(rec, &self.posed.means, &g.normals, &g.raw)?;
            record_pack_features(rec, a, gpu, (&g.normals, &self.posed.means, &self.offsets), &self.posed.features, s.centre)?;
        }
        let f = self.renderer.record_frame_over(rec, &self.posed, s.cam, s.settings, Some(&ps.background))?;
        // The image terms weigh the base render's seams (the release's); the seam term below
        // uses the refined render's own map.
        if let (Some(sr), Some((mesh, tris, t, set))) = (&ps.seams_ref, s.seams) {
            if s.photo {
                sr.record_map(rec, &f, mesh, tris, t, s.cam, set)?;
            }
        }
        ps.loss_ref.record(rec, &f, &ps.cot_ref)?;
        let c = f.channels;
        let view = ImageView { stride: c, offset: 0, channels: 3, pixels: f.width * f.height };
        if let Some(lp) = &ps.lpips {
            let wt = cfg.lpips_weight * cfg.image_weight * cfg.refined_image_weight;
            lp.record_scaled(rec, &f.features, view, &ps.rgb, Some((&ps.cot_ref.features, wt)), ps.seams.as_ref().map(|s| s.mean_weight()))?;
            if self.geo.is_some() && !s.photo && cfg.aux_weight != 0.0 && ps.seams.is_some() {
                lp.record(rec, &f.features, ImageView { offset: AUX, ..view }, &ps.rgb, Some((&ps.cot_ref.features, cfg.lpips_weight * cfg.aux_weight)))?;
            }
        }
        if let (Some(sr), Some((_, _, _, set)), true) = (&ps.seams_ref, s.seams, s.photo && cfg.seam_weight != 0.0) {
            let lp = ps.lpips.as_ref().map(|l| (l, cfg.lpips_weight * cfg.seam_weight));
            sr.record_term(rec, &f, &ps.cot_ref, set, lp)?;
        }
        self.renderer.record_backward(rec, &f, &self.posed, &ps.cot_ref, &mut self.render_grads, s.deterministic)?;
        if let Some(g) = &self.geo {
            // The refined render's features back to the logits (added to the base's later),
            // its normals and depth to its own posed means.
            rec.stage("activate_bwd");
            let push = UnpackFeaturesBwdPush {
                features: self.posed.features.gpu(),
                v_features: self.render_grads.features.gpu(),
                v_color: g.v_color.gpu(),
                v_seg: g.v_seg.gpu(),
                v_aux: g.v_aux.gpu(),
                v_normals: g.v_normals.gpu(),
                v_means: self.render_grads.means.gpu(),
                n: nn,
                aux_to_color: s.photo as u32,
            };
            record_unpack_features_bwd(rec, &push, &self.posed.features, &self.render_grads.features, nn)?;
            gpu.record_normals_bwd_of(rec, &self.posed.means, &g.raw, &g.v_normals, &self.render_grads.means)?;
        }
        // The refined means' Laplacian (`lap_mean_refined`) on the posed means: a rigid motion
        // leaves its value alone, so camera space serves as well as world space.
        if cfg.lap_mean_refined_weight != 0.0 {
            let regs = s.regs;
            let weight = cfg.lap_mean_refined_weight * level_scale(s.subdivisions);
            let term = LapTerm { a: Strided { buf: &self.posed.means, stride: 3, offset: 0 }, b: None, base: None, vertex_weight: Some(&regs.refined_weight), channels: 3, weight, grad: Strided { buf: &self.render_grads.means, stride: 3, offset: 0 } };
            regs.fine.record(rec, &term, &regs.values, 20)?;
        }
        rec.stage("lbs_bwd");
        gpu.record_means_bwd(rec, &self.render_grads.means, &self.d_offsets, nn)?;
        if cfg.refine_poses {
            gpu.record_transforms_bwd(rec, &self.render_grads.means, &self.offsets, s.v_transforms)?;
        }
        self.net.record_backward(rec, &self.points, &self.dominant, &self.d_offsets, &self.grads, s.float_atomics)?;
        // The two renders' gradients meet in the shared parameters: the scales here, the
        // features (sharing the base's buffer without geometry) or the logits (`add_logits`).
        rec.stage("sum_grads");
        let mut sums = vec![(&grads.sigmas, &self.render_grads.sigmas, n)];
        if self.geo.is_none() {
            sums.push((&grads.features, &self.render_grads.features, c as u64 * n));
        }
        for (x, y, len) in sums {
            record_add_vectors(rec, x, y, x, len)?;
        }
        Ok(f)
    }

    /// With geometry, after the base render's `unpack_features_bwd` wrote the logits'
    /// gradients: adds the refined render's.
    pub fn record_add_logits(&self, rec: &mut Recorder, adam: &Adam) -> Result<()> {
        let Some(g) = &self.geo else { return Ok(()) };
        rec.stage("sum_grads");
        for (group, v) in [("color_logits", &g.v_color), ("seg_logits", &g.v_seg), ("rgb_aux_logits", &g.v_aux)] {
            let x = &adam.group(group).grad;
            let len = 3 * self.posed.n as u64;
            record_add_vectors(rec, x, v, x, len)?;
        }
        Ok(())
    }
}
