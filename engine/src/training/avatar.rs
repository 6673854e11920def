//! Training an avatar on a subject, one frame per step, in one recording and one fence: the
//! static learnables activated, the frame's expression added, the base avatar skinned to the
//! frame's (refined) camera-space pose and rendered over the frame with sixteen channels
//! (colour, normal, segmentation, depth; the auxiliary colour and the seam map), the image loss (0.8 L1 + 0.2 (1 - SSIM), + LPIPS-VGG when its weights
//! are given), the mask loss and the geometry losses (depth, normal, segmentation; 1 on
//! generated frames, 0.1 on the photo), the render's backward, the packed features' backward
//! (normals included), the Laplacian regularisers and the hands' colours towards `rgb_aux`
//! (`hand_rgb_reg`), the skinning's backward to the mean offsets
//! and the joint transforms, and Adam with the release's groups, eps 1e-15 and learning rates
//! / 10 at 75%; after the fence the frame's pose takes its Adam step on the CPU. With `deform`
//! a second, refined render (`refined`) adds the pose-driven network's offsets, with its own
//! geometry channels, image weight 0.1 and the base's other weights; its gradients reach the
//! shared learnables and the network and its triplane through `deform_bwd`, and its posed
//! means get the refined Laplacian. Every `reskin_every` steps the body's skinning weights
//! are recomputed at the moved means (`Avatar::reskin`). Each hand and
//! the eyes are rendered alone against their meshes (`training::parts`: hand and eye masks,
//! hand TV). With seams (`passes::seam`), the render also carries the auxiliary colour
//! (`rgb_aux`, its geometry detached: learnt from generated frames) and the canonical
//! positions; on the photo their seam map lowers the image weight and pulls the colour under
//! the seams towards the auxiliary colour, and its albedo (where the subject has it) is a
//! colour target (`passes::albedo`). On the photo the face is rendered again with face-only
//! channels (`passes::face`): `face_geo` at the photo's camera and, where the photo has a face
//! patch, the four patch terms at the patch's camera. The inner mouth's colours are pulled
//! towards the ring around it (`MouthReg`) where the body has an inner mouth.
use super::adam::{Adam, GroupConfig, Schedule};
use super::fit::psnr;
use crate::avatar::file::Learnables;
use crate::avatar::Avatar;
use crate::data::maps::render_camera;
use crate::data::subject::{FrameData, FrameInfo};
use crate::device::{Buffer, Device, StageTimes, Texels};
use crate::passes::loss::{image_and_mask_terms, image_terms, Channels, Loss, LossKind, LossTerm};
use crate::passes::seam::{SeamSettings, Seams};
use crate::passes::albedo::AlbedoTerm;
use crate::passes::face::{FaceTerms, FaceWeights};
use crate::passes::render::Renderer;
use crate::passes::{record_activate, record_activate_bwd, record_add_vectors};
use crate::passes::render_bwd::{Cotangents, GpuGradients};
use crate::passes::skin::GpuAvatar;
use crate::scene::RenderSettings;
use crate::{Error, Result};
use crate::passes::lpips::{Lpips, LpipsWeights};
use crate::avatar::network::triplane_points;
use crate::body::procedural::PART_BODY;
use crate::math::pose_6d;
use crate::passes::deform::{pack_params, GpuDeformGrads, GpuDeformNet};
use crate::passes::laplacian::{LapTerm, Strided};
use super::regularizers::Regularizers;
use super::parts::{PartKind, Parts};
use crate::passes::part_mask::PartWeights;
use persona_kernels::GuardOrPush;
pub use super::config::{schedule, LossParts, TrainConfig, TrainStep};

mod refined;
mod report;
mod state;
mod targets;
use refined::{Refined, RefinedStep};
use crate::passes::render::GpuGaussians;
use persona_kernels::{ImageView, PackFeaturesPush, PackFeaturesSpec, UnpackFeaturesBwdPush};
use crate::body::pose::{PoseOptimizer, PoseParams};
use std::collections::{BTreeMap, HashMap};

const EXP: u32 = 0;
const SIGMOID: u32 = 1;
/// A mesh Laplacian weight given for the release's twice-subdivided mesh, at `subdivisions`
/// levels: / 16 per missing level (see `TrainConfig::lap_mean_weight`).
fn level_scale(subdivisions: u32) -> f32 {
    16f32.powi(subdivisions as i32 - 2)
}

/// Adam over one frame's expression coefficients (eps 1e-15, as the pose's).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct ExprOptimizer {
    pub values: Vec<f64>,
    pub m: Vec<f64>,
    pub v: Vec<f64>,
    pub steps: u32,
}

impl ExprOptimizer {
    fn new(values: Vec<f64>) -> ExprOptimizer {
        let n = values.len();
        ExprOptimizer { values, m: vec![0.0; n], v: vec![0.0; n], steps: 0 }
    }

    fn step(&mut self, grad: &[f64], lr: f64) {
        self.steps += 1;
        persona_kernels::cpu::adam::adam_step(&mut self.values, grad, &mut self.m, &mut self.v, self.steps, lr, 0.9, 0.999, 1e-15);
    }
}

/// A part's weights on a frame: each hand's mask at half the release's (its term is the mean
/// over both hands' channels), on generated frames only, and TV likewise halved; the eyes'
/// mask on every frame.
fn part_weights(cfg: &TrainConfig, kind: PartKind, generated: bool) -> PartWeights {
    match kind {
        PartKind::Hand => PartWeights { mask: if generated { cfg.hand_mask_weight / 2.0 } else { 0.0 }, tv: cfg.hand_tv_weight / 2.0 },
        PartKind::Eyes => PartWeights { mask: cfg.eye_mask_weight, tv: 0.0 },
    }
}

/// Loss terms: image L1, 1 - SSIM, mask L1, a zero-weight MSE for PSNR, then (with geometry)
/// depth, normal and segmentation, then (with seams) the auxiliary colour's L1 and 1 - SSIM.
const MASK_TERM: usize = 2;
const MSE_TERM: usize = 3;
const DEPTH_TERM: usize = 4;
const NORMAL_TERM: usize = 5;
const SEG_TERM: usize = 6;
const AUX_TERM: usize = 7;
/// Channels of the training render with geometry (`pack_features`): colour, normal,
/// segmentation, depth (the first ten, which reach the geometry), the auxiliary colour and
/// the canonical positions (the seam map).
const GEO_CHANNELS: u32 = 16;
const GEOMETRY_CHANNELS: u32 = 10;
const AUX: u32 = 10;
const CANONICAL: u32 = 13;

struct PerSize {
    loss: Loss,
    /// The refined render's terms (image weights scaled by `refined_image_weight`).
    loss_ref: Loss,
    cot_ref: Cotangents,
    lpips: Option<Lpips>,
    rgb: Buffer,
    mask: Buffer,
    cot: Cotangents,
    /// Geometry targets: normals [H,W,3] in [0,1], segmentation [H,W,3] and its foreground
    /// [H,W], depth [H,W] (0: invalid).
    normal: Buffer,
    seg: Buffer,
    seg_fg: Buffer,
    depth: Buffer,
    /// The photo's seam map and term (with seams), and the refined render's own (with the
    /// refined render).
    seams: Option<Seams>,
    seams_ref: Option<Seams>,
    /// [H,W,C] what the renders are composited over: the frame behind the colours (and the
    /// auxiliary colours), the settings' constants behind the other channels (the release's
    /// `img_w_bg`: background pixels score nothing but the mask).
    background: Buffer,
    /// The photo's albedo target, and whether this step's frame has it.
    albedo: Option<AlbedoTerm>,
    albedo_on: bool,
}

pub struct AvatarTrainer {
    dev: Device,
    pub avatar: Avatar,
    gpu: GpuAvatar,
    adam: Adam,
    renderer: Renderer,
    grads: GpuGradients,
    settings: RenderSettings,
    sizes: HashMap<(u32, u32), PerSize>,
    deterministic: bool,
    learn: Learnables,
    cfg: TrainConfig,
    /// The release's skinning field, when `cfg.skin_field` (else the paper's rule).
    skin_field: Option<std::sync::Arc<crate::avatar::skin_field::SkinField>>,
    lpips: Option<LpipsWeights>,
    refined: Option<Refined>,
    /// Each training frame's refined pose and its optimiser, by `split/id`.
    poses: BTreeMap<String, PoseOptimizer>,
    /// Each training frame's refined expression coefficients and their Adam state.
    exprs: BTreeMap<String, ExprOptimizer>,
    /// [E] f32 the expression coefficients' gradient (`expr_bwd`).
    v_expr: Buffer,
    /// [55,12] the joint transforms' gradient from the base and the refined render.
    v_transforms: Buffer,
    v_transforms_ref: Buffer,
    /// Feature channels of the render (3, or GEO_CHANNELS with geometry).
    channels: u32,
    /// [N,3] d loss / d normals (geometry).
    v_normals: Buffer,
    regs: Regularizers,
    /// Each hand and the eyes rendered alone (their masks and the hands' TV), when on.
    parts: Option<Parts>,
    /// [8] u32 the step's guard: set when any render's intersections overflowed.
    guard: Buffer,
    /// [N,3] the body mesh posed without offsets (camera space): the part and face meshes'
    /// vertices.
    mesh: Buffer,
    /// [T,3] the face's triangles (the seam map leaves the face out).
    face_tris: Buffer,
    face_t: u32,
    /// The seam map's origin (the template's mean).
    seam_centre: [f32; 3],
    /// The face's terms on the photo (`face_geo`, the face patch's), and this step's patch
    /// camera when the frame has a patch.
    face: Option<FaceTerms>,
    patch_cam: Option<crate::scene::Camera>,
    /// This step's `face_geo` camera (a crop of the photo around its face).
    geo_cam: Option<crate::scene::Camera>,
}

impl AvatarTrainer {
    /// Starts from `learn` (an avatar's current or initial learnables) for `total_steps`.
    /// With `lpips` (VGG weights), LPIPS-VGG joins the image loss at `cfg.lpips_weight`.
    pub fn new(dev: &Device, mut avatar: Avatar, learn: Learnables, cfg: &TrainConfig, total_steps: u32, lpips: Option<LpipsWeights>) -> Result<AvatarTrainer> {
        let n = avatar.n;
        // The release's rule weighs from the start: the field at the starting means.
        let skin_field = if cfg.skin_field {
            let f = avatar.skin_field(cfg.skin_field_res)?.ok_or_else(|| Error::Invalid("skin_field needs an avatar built from a body model".into()))?;
            avatar.reskin_field(&f, &learn.mean_offsets, &learn.log_scales);
            Some(std::sync::Arc::new(f))
        } else {
            None
        };
        let net = learn.net.to_net();
        let mut groups = vec![
            (GroupConfig::new("mean_offsets", cfg.lr_mean_offsets), learn.mean_offsets.clone()),
            (GroupConfig::new("log_scales", cfg.lr_log_scales), learn.log_scales.clone()),
            (GroupConfig::new("color_logits", cfg.lr_colors), learn.color_logits.clone()),
        ];
        if cfg.geometry {
            groups.push((GroupConfig::new("seg_logits", cfg.lr_seg), learn.seg_colors.iter().map(|&c| crate::math::logit(c, 1e-3)).collect()));
            groups.push((GroupConfig::new("rgb_aux_logits", cfg.lr_colors), learn.rgb_aux_logits.clone()));
        }
        if cfg.deform {
            groups.push((GroupConfig::new("network", cfg.lr_network), pack_params(&net)));
            let (c, r) = (learn.net.config.channels, learn.net.config.res);
            groups.push((GroupConfig::new("triplane", cfg.lr_network), crate::passes::deform::texel_major(&learn.net.triplane, c, r)));
        }
        let mut adam = Adam::new(dev, groups)?;
        adam.schedule = Some(Schedule { total_steps: total_steps.max(1), at_fraction: 0.75, factor: 0.1 });
        let mut gpu = GpuAvatar::upload(dev, &avatar)?;
        let channels = if cfg.geometry { GEO_CHANNELS } else { 3 };
        if cfg.geometry {
            gpu.posed.features = Buffer::new(dev, "train.features", n as u64 * channels as u64 * 4)?;
            gpu.posed.channels = channels;
        }
        let refined = if cfg.deform { Some(Refined::new(dev, &avatar, &gpu, &adam, &net, cfg.geometry, cfg.deterministic)?) } else { None };
        let gpu_expr_count = gpu.expression_count();
        let mut settings = RenderSettings::persona(channels as usize);
        // White behind the colours, -1 behind the normals (the release's), 0 behind the
        // segmentation and the depth.
        // White behind the auxiliary colour, black behind the seam map (the release's).
        settings.background = if cfg.geometry { vec![1.0, 1.0, 1.0, -1.0, -1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0] } else { vec![1.0; 3] };
        let face = super::parts::face_triangles(&avatar);
        let face_terms = if cfg.geometry && (cfg.face_geo_weight != 0.0 || cfg.face_patch_weight != 0.0) {
            let mut flags = vec![0f32; n];
            for i in super::parts::face_set(&avatar) {
                flags[i as usize] = 1.0;
            }
            // The release's `rgb_orig`: the colours the trainer starts from.
            let init: Vec<f32> = learn.color_logits.iter().map(|&l| crate::math::sigmoid(l)).collect();
            let seams = cfg.seams.then_some(SeamSettings { threshold: cfg.seam_threshold, ratio: cfg.face_patch_dilation, low: cfg.seam_image_weight, aux: 10, canonical: 13, coverage: Some(3) });
            let weights = FaceWeights { geo: cfg.face_geo_weight, patch: cfg.face_patch_weight, lpips: cfg.lpips_weight * cfg.image_weight, seams };
            FaceTerms::new(dev, &gpu.posed, (AUX, CANONICAL), &flags, &init, weights, lpips.as_ref())?
        } else {
            None
        };
        let tp = &avatar.template_positions;
        let count = (tp.len() / 3).max(1) as f64;
        let seam_centre = [0, 1, 2].map(|c| (tp.iter().skip(c).step_by(3).map(|&x| x as f64).sum::<f64>() / count) as f32);
        Ok(AvatarTrainer {
            dev: dev.clone(),
            channels,
            v_normals: Buffer::new(dev, "train.v_normals", n as u64 * 12)?,
            regs: Regularizers::new(dev, &avatar, &learn.rgb_aux_logits)?,
            parts: Parts::new(dev, &avatar, cfg.hand_mask_weight != 0.0 || cfg.hand_tv_weight != 0.0, cfg.eye_mask_weight != 0.0)?,
            guard: Buffer::new(dev, "train.guard", 32)?,
            mesh: Buffer::new(dev, "train.mesh", n as u64 * 12)?,
            face_tris: Buffer::from_slice(dev, "train.face_tris", if face.is_empty() { &[0u32; 3][..] } else { &face })?,
            face_t: (face.len() / 3) as u32,
            seam_centre,
            face: face_terms,
            patch_cam: None,
            geo_cam: None,
            grads: GpuGradients::new(dev, n as u32, channels)?,
            renderer: Renderer::new(dev)?,
            avatar,
            gpu,
            adam,
            settings,
            sizes: HashMap::new(),
            deterministic: cfg.deterministic,
            learn,
            cfg: cfg.clone(),
            skin_field,
            lpips,
            refined,
            poses: BTreeMap::new(),
            exprs: BTreeMap::new(),
            v_expr: Buffer::new(dev, "train.v_expr", (gpu_expr_count.max(1) * 4) as u64)?,
            v_transforms: Buffer::new(dev, "train.v_transforms", 55 * 12 * 4)?,
            v_transforms_ref: Buffer::new(dev, "train.v_transforms_refined", 55 * 12 * 4)?,
        })
    }

    pub fn steps(&self) -> u32 {
        self.adam.steps()
    }

    /// One step on one frame of split `split` (its pixels and maps, `data`).
    pub fn step(&mut self, split: &str, frame: &FrameInfo, data: &FrameData, timed: bool) -> Result<(TrainStep, StageTimes)> {
        let (w, h) = (frame.width, frame.height);
        let cam = render_camera(&frame.camera);
        let key = format!("{split}/{}", frame.id);
        let cfg = &self.cfg;
        let pose = self.poses.entry(key.clone()).or_insert_with(|| PoseOptimizer::new(PoseParams::from_frame(&frame.smplx.pose), cfg.lr_pose, cfg.lr_hands));
        let (transforms, full_pose) = if self.cfg.refine_poses {
            (pose.pose.transforms(&self.avatar), pose.pose.to_frame(&frame.smplx.pose).full_pose)
        } else {
            (self.avatar.frame_transforms(&frame.smplx.pose.full_pose, frame.smplx.pose.transl), frame.smplx.pose.full_pose.clone())
        };
        let pose6d = pose_6d(&full_pose[3..66]);
        let refine_expr = self.cfg.refine_poses && self.cfg.refine_expressions && self.gpu.expression_count() > 0;
        let expression = if refine_expr {
            let start = self.avatar.expression.coefficients(&frame.smplx.pose.expression)?;
            self.exprs.entry(key.clone()).or_insert_with(|| ExprOptimizer::new(start)).values.clone()
        } else {
            frame.smplx.pose.expression.clone()
        };
        self.write_targets(split, frame, data)?;
        let n = self.gpu.n as u64;
        let nn = n as u32;
        let c = self.channels;
        let geometry = self.cfg.geometry;
        let times = loop {
            let (gpu, a) = (&self.gpu, &self.adam);
            let ps = &self.sizes[&(w, h)];
            let mut rec = if timed { self.dev.recorder()?.with_timestamps()? } else { self.dev.recorder()? };
            rec.stage("activate");
            gpu.record_transforms(&mut rec, &transforms);
            rec.copy(&a.group("mean_offsets").param, 0, &gpu.offsets, 0, n * 12);
            gpu.record_expression(&mut rec, &self.avatar.expression, &gpu.offsets, &expression)?;
            record_activate(&mut rec, &a.group("log_scales").param, &gpu.posed.sigmas, n, EXP)?;
            if !geometry {
                record_activate(&mut rec, &a.group("color_logits").param, &gpu.posed.features, 3 * n, SIGMOID)?;
            }
            gpu.record_skin(&mut rec)?;
            if geometry {
                gpu.record_normals(&mut rec)?;
                record_pack_features(&mut rec, a, gpu, (&gpu.normals, &gpu.posed.means, &gpu.offsets), &gpu.posed.features, self.seam_centre)?;
            }
            // The body mesh posed without offsets: the part masks' and the face's meshes.
            let photo = !split.starts_with("generated");
            let seam_map = ps.seams.as_ref().map(|s| (s, photo));
            let patch = self.face.is_some() && photo && self.patch_cam.is_some();
            if self.parts.is_some() || matches!(seam_map, Some((_, true))) || patch {
                rec.stage("lbs_fwd");
                gpu.record_skin_of(&mut rec, None, &self.mesh, nn)?;
            }
            let mut fwd = self.renderer.record_frame_over(&mut rec, &gpu.posed, &cam, &self.settings, Some(&ps.background))?;
            let seam_settings = SeamSettings { threshold: self.cfg.seam_threshold, ratio: self.cfg.seam_dilation, low: self.cfg.seam_image_weight, aux: AUX, canonical: CANONICAL, coverage: None };
            match seam_map {
                Some((s, true)) => s.record_map(&mut rec, &fwd, &self.mesh, &self.face_tris, self.face_t, &cam, &seam_settings)?,
                Some((s, false)) => s.record_ones(&mut rec),
                None => {}
            }
            ps.loss.record(&mut rec, &fwd, &ps.cot)?;
            let view = ImageView { stride: c, offset: 0, channels: 3, pixels: w * h };
            let lpips_wt = self.cfg.lpips_weight * self.cfg.image_weight;
            match (seam_map, &ps.lpips) {
                // With the refined render the auxiliary colour learns from it (the release's
                // `img_aux_refined`).
                (Some((_, false)), Some(lp)) if self.cfg.aux_weight != 0.0 && self.refined.is_none() => {
                    let aux_view = ImageView { offset: AUX, ..view };
                    lp.record(&mut rec, &fwd.features, aux_view, &ps.rgb, Some((&ps.cot.features, self.cfg.lpips_weight * self.cfg.aux_weight)))?;
                }
                (Some((s, true)), lp) if self.cfg.seam_weight != 0.0 => {
                    let lp = lp.as_ref().map(|l| (l, self.cfg.lpips_weight * self.cfg.seam_weight));
                    s.record_term(&mut rec, &fwd, &ps.cot, &seam_settings, lp)?;
                }
                _ => {}
            }
            // The release's weighted ImgLoss scales LPIPS by the weight map's mean (the seams').
            let factor = ps.seams.as_ref().map(|s| s.mean_weight());
            if let (Some(term), true) = (&ps.albedo, ps.albedo_on) {
                let lp = ps.lpips.as_ref().map(|l| (l, self.cfg.lpips_weight * self.cfg.albedo_weight, factor));
                term.record(&mut rec, &fwd, &ps.rgb, &ps.cot, lp)?;
            }
            // The image's LPIPS last: its value is the one `value()` reports.
            if let Some(lp) = &ps.lpips {
                lp.record_scaled(&mut rec, &fwd.features, view, &ps.rgb, Some((&ps.cot.features, lpips_wt)), factor)?;
            }
            self.renderer.record_backward(&mut rec, &fwd, &gpu.posed, &ps.cot, &mut self.grads, self.deterministic)?;
            let mut fwd_ref = None;
            if let Some(r) = &mut self.refined {
                let seams = ps.seams_ref.as_ref().map(|_| (&self.mesh, &self.face_tris, self.face_t, &seam_settings));
                let st = RefinedStep {
                    gpu,
                    adam: a,
                    ps,
                    cam: &cam,
                    settings: &self.settings,
                    cfg: &self.cfg,
                    regs: &self.regs,
                    pose6d: &pose6d,
                    photo,
                    seams,
                    centre: self.seam_centre,
                    subdivisions: self.avatar.subdivisions,
                    deterministic: self.deterministic,
                    float_atomics: self.dev.info().float_atomics,
                    v_transforms: &self.v_transforms_ref,
                };
                fwd_ref = Some(r.record(&mut rec, &st, &self.grads)?);
            }
            // Each hand and the eyes alone, against their meshes (posed without offsets).
            let mut part_fwds = Vec::new();
            if let Some(parts) = &mut self.parts {
                for (kind, p) in &mut parts.list {
                    let wt = part_weights(&self.cfg, *kind, !photo);
                    part_fwds.push(p.record(&mut rec, &gpu.posed, &self.mesh, &cam, &self.grads, wt, self.deterministic)?);
                }
            }
            // The face's terms on the photo: `face_geo`, and the face patch's where it has one.
            let mut face_fwds = (None, None);
            if let (Some(face), true) = (&mut self.face, photo) {
                if let Some(gc) = &self.geo_cam {
                    face_fwds.0 = Some(face.record_geo(&mut rec, gc, &self.grads, self.deterministic)?);
                }
                if let (Some(pc), true) = (&self.patch_cam, patch) {
                    face_fwds.1 = Some(face.record_patch(&mut rec, pc, &self.mesh, &self.face_tris, self.face_t, &self.grads, self.deterministic)?);
                }
            }
            // The colour and scale Laplacians, on the activated values, into their gradients.
            let regs = &self.regs;
            if self.cfg.lap_rgb_weight != 0.0 {
                let term = LapTerm { a: Strided { buf: &gpu.posed.features, stride: c, offset: 0 }, b: None, base: None, vertex_weight: None, channels: 3, weight: self.cfg.lap_rgb_weight, grad: Strided { buf: &self.grads.features, stride: c, offset: 0 } };
                regs.fine.record(&mut rec, &term, &regs.values, 12)?;
            }
            if let (Some(h), true) = (&regs.hand_rgb, self.cfg.hand_rgb_weight != 0.0) {
                // Towards the live auxiliary colour where it is learnt (the packed channels).
                if geometry {
                    h.record_to(&mut rec, &gpu.posed.features, c, (&gpu.posed.features, AUX, c), &self.grads.features, self.cfg.hand_rgb_weight, &regs.values, 16)?;
                } else {
                    h.record(&mut rec, &gpu.posed.features, c, &self.grads.features, self.cfg.hand_rgb_weight, &regs.values, 16)?;
                }
            }
            if let (Some(m), true) = (&regs.mouth_rgb, self.cfg.mouth_rgb_weight != 0.0) {
                m.record(&mut rec, &gpu.posed.features, c, &self.grads.features, self.cfg.mouth_rgb_weight, &regs.values, 24)?;
            }
            if self.cfg.lap_scale_weight != 0.0 {
                for (mesh, slot) in [(&regs.fine, 4u64), (&regs.coarse, 8)] {
                    let term = LapTerm { a: Strided { buf: &gpu.posed.sigmas, stride: 1, offset: 0 }, b: None, base: None, vertex_weight: None, channels: 1, weight: self.cfg.lap_scale_weight, grad: Strided { buf: &self.grads.sigmas, stride: 1, offset: 0 } };
                    mesh.record(&mut rec, &term, &regs.values, slot)?;
                }
            }
            rec.stage("activate_bwd");
            if geometry {
                // The packed features back to colours, segmentation, normals and depth; the
                // normals' and depths' parts join the posed means' gradient.
                let push = UnpackFeaturesBwdPush {
                    features: gpu.posed.features.gpu(),
                    v_features: self.grads.features.gpu(),
                    v_color: a.group("color_logits").grad.gpu(),
                    v_seg: a.group("seg_logits").grad.gpu(),
                    v_aux: a.group("rgb_aux_logits").grad.gpu(),
                    v_normals: self.v_normals.gpu(),
                    v_means: self.grads.means.gpu(),
                    n: nn,
                    aux_to_color: photo as u32,
                };
                record_unpack_features_bwd(&mut rec, &push, &gpu.posed.features, &self.grads.features, nn)?;
                gpu.record_normals_bwd(&mut rec, &self.v_normals, &self.grads.means)?;
                if let Some(r) = &self.refined {
                    r.record_add_logits(&mut rec, a)?;
                }
            } else {
                record_activate_bwd(&mut rec, &gpu.posed.features, &self.grads.features, &a.group("color_logits").grad, 3 * n, SIGMOID)?;
            }
            record_activate_bwd(&mut rec, &gpu.posed.sigmas, &self.grads.sigmas, &a.group("log_scales").grad, n, EXP)?;
            // To the mean offsets; the joint transforms' gradient (`lbs_bwd_transforms`, a
            // reduction over every Gaussian) only when poses are refined.
            rec.stage("lbs_bwd");
            gpu.record_means_bwd(&mut rec, &self.grads.means, &a.group("mean_offsets").grad, nn)?;
            if self.cfg.refine_poses {
                gpu.record_transforms_bwd(&mut rec, &self.grads.means, &gpu.offsets, &self.v_transforms)?;
            }
            if let Some(r) = &self.refined {
                let mo = &a.group("mean_offsets").grad;
                record_add_vectors(&mut rec, mo, &r.d_offsets, mo, 3 * n)?;
            }
            // The expression's gradient: the canonical offsets' from the renders (before the
            // Laplacian, which does not see the expression).
            if refine_expr {
                gpu.record_expression_bwd(&mut rec, &a.group("mean_offsets").grad, &self.v_expr)?;
            }
            if self.cfg.lap_mean_weight != 0.0 {
                let mo = a.group("mean_offsets");
                // x = canonical means + offsets, against the template (the canonical means)
                // where a Gaussian keeps its shape: the offsets' term plus its constant part.
                let term = LapTerm {
                    a: Strided { buf: &mo.param, stride: 3, offset: 0 },
                    b: None,
                    base: Some(&regs.mean_base),
                    vertex_weight: Some(&regs.vertex_weight),
                    channels: 3,
                    weight: self.lap_mean_weight(),
                    grad: Strided { buf: &mo.grad, stride: 3, offset: 0 },
                };
                regs.fine.record(&mut rec, &term, &regs.values, 0)?;
            }
            // Nothing moves when any render's intersections overflowed.
            rec.stage("guard_or");
            rec.fill(&self.guard, 0);
            let states = [Some(&fwd), fwd_ref.as_ref(), face_fwds.0.as_ref(), face_fwds.1.as_ref()].into_iter().chain(part_fwds.iter().map(|f| f.as_ref())).flatten();
            for f in states {
                rec.dispatch(&GuardOrPush { state: f.isect_state.gpu(), guard: self.guard.gpu() }, 1u64)?;
            }
            self.adam.record_step(&mut rec, Some(&self.guard))?;
            let times = rec.submit()?;
            let mut done = self.renderer.finish(&mut fwd, times.clone())?;
            if let (Some(r), Some(mut f)) = (&mut self.refined, fwd_ref) {
                done &= r.renderer.finish(&mut f, times.clone())?;
            }
            if let Some(parts) = &mut self.parts {
                for ((_, p), f) in parts.list.iter_mut().zip(part_fwds) {
                    if let Some(mut f) = f {
                        done &= p.finish(&mut f, times.clone())?;
                    }
                }
            }
            if let Some(face) = &mut self.face {
                if let Some(mut f) = face_fwds.0 {
                    done &= face.finish_geo(&mut f, times.clone())?;
                }
                if let Some(mut f) = face_fwds.1 {
                    done &= face.finish_patch(&mut f, times.clone())?;
                }
            }
            if done {
                break times;
            }
        };
        self.adam.finish_step();
        self.adam.check()?;
        if self.cfg.reskin_every != 0 && self.adam.steps().is_multiple_of(self.cfg.reskin_every) {
            self.reskin()?;
        }
        if self.cfg.refine_poses {
            let mut v: Vec<f64> = self.v_transforms.read_vec::<f32>(&self.dev, 660)?.iter().map(|&x| x as f64).collect();
            if self.refined.is_some() {
                let r: Vec<f32> = self.v_transforms_ref.read_vec(&self.dev, 660)?;
                v.iter_mut().zip(&r).for_each(|(a, b)| *a += *b as f64);
            }
            let pose = self.poses.get_mut(&key).expect("inserted above");
            let g = pose.pose.backward(&self.avatar, &v);
            let bad = g.iter().filter(|x| !x.is_finite()).count();
            if bad > 0 {
                return Err(Error::NonFinite { tensor: format!("pose of {key}"), count: bad as u64, step: self.adam.steps() });
            }
            let scale = self.adam.schedule.as_ref().map_or(1.0, |s| s.scale(self.adam.steps().saturating_sub(1)));
            pose.step(&g, scale);
            if refine_expr {
                let g: Vec<f64> = self.v_expr.read_vec::<f32>(&self.dev, self.gpu.expression_count())?.iter().map(|&x| x as f64).collect();
                let bad = g.iter().filter(|x| !x.is_finite()).count();
                if bad > 0 {
                    return Err(Error::NonFinite { tensor: format!("expression of {key}"), count: bad as u64, step: self.adam.steps() });
                }
                self.exprs.get_mut(&key).expect("inserted above").step(&g, self.cfg.lr_pose * scale);
            }
        }
        let ps = &self.sizes[&(w, h)];
        let v = ps.loss.values()?;
        if let Some(bad) = v.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite { tensor: format!("loss term {bad}"), count: 1, step: self.adam.steps() });
        }
        let lpips = match &ps.lpips {
            Some(lp) => {
                let factor = ps.seams.as_ref().map_or(Ok(1.0), |s| s.mean_weight_value(&self.dev))?;
                (self.cfg.lpips_weight * self.cfg.image_weight * factor) as f64 * lp.value()? as f64
            }
            None => 0.0,
        };
        let r = self.regularizers()?;
        if let Some(bad) = r.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite { tensor: ["Laplacian of the mean offsets", "Laplacian of the scales", "Laplacian of the colours", "hand colour regulariser", "Laplacian of the refined means", "inner-mouth colour regulariser"][bad].into(), count: 1, step: self.adam.steps() });
        }
        let parts = self.part_losses(w, h)?;
        if let Some(bad) = parts.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite { tensor: ["hand mask", "hand total variation", "eye mask"][bad].into(), count: 1, step: self.adam.steps() });
        }
        let mut seam = match &ps.seams {
            Some(s) if !split.starts_with("generated") && self.cfg.seam_weight != 0.0 => s.total()?,
            _ => 0.0,
        };
        if let (Some(term), true) = (&ps.albedo, ps.albedo_on) {
            seam += term.total()?;
        }
        let generated = split.starts_with("generated");
        if let (Some(face), false) = (&self.face, generated) {
            let geo = if self.geo_cam.is_some() { face.geo_total()? } else { 0.0 };
            let patch = self.patch_cam.as_ref().map_or(Ok(0.0), |c| face.patch_total(c.width, c.height))?;
            if !(geo + patch).is_finite() {
                return Err(Error::NonFinite { tensor: if geo.is_finite() { "face patch terms" } else { "face_geo" }.into(), count: 1, step: self.adam.steps() });
            }
            seam += geo + patch;
        }
        let cfg = &self.cfg;
        let hw = part_weights(cfg, PartKind::Hand, generated);
        let parts = (hw.mask * parts[0] + hw.tv * parts[1] + part_weights(cfg, PartKind::Eyes, generated).mask * parts[2]) as f64;
        let reg = parts + self.lap_mean_weight() as f64 * r[0] + cfg.lap_scale_weight as f64 * r[1] + cfg.lap_rgb_weight as f64 * r[2] + cfg.hand_rgb_weight as f64 * r[3]
            + (cfg.lap_mean_refined_weight * level_scale(self.avatar.subdivisions)) as f64 * r[4] + cfg.mouth_rgb_weight as f64 * r[5];
        let refined = if self.refined.is_some() { ps.loss_ref.total()? + ps.seams_ref.as_ref().filter(|_| !generated && cfg.seam_weight != 0.0).map_or(Ok(0.0), |s| s.total())? } else { 0.0 };
        let base = ps.loss.weighted()?;
        let geometry: f64 = base.iter().take(SEG_TERM + 1).skip(DEPTH_TERM).sum();
        // L1 and 1 - SSIM of the colour, and of the auxiliary colour where present.
        let image = base[0] + base[1] + base.iter().skip(AUX_TERM).sum::<f64>();
        let parts = LossParts { image, mask: base[MASK_TERM], geometry, lpips, refined, seams: seam, regularizers: reg };
        Ok((TrainStep { step: self.adam.steps(), loss: parts.total(), parts, psnr: psnr(v[MSE_TERM] as f64) }, times))
    }

    /// The body's skinning weights recomputed at the current mean offsets (`Avatar::reskin`)
    /// and uploaded, with the network's dominant joints; between steps, after the fence.
    fn reskin(&mut self) -> Result<()> {
        let offsets: Vec<f32> = self.adam.group("mean_offsets").param.read_vec(&self.dev, 3 * self.avatar.n)?;
        let changed = match self.skin_field.clone() {
            Some(field) => {
                let scales: Vec<f32> = self.adam.group("log_scales").param.read_vec(&self.dev, self.avatar.n)?;
                self.avatar.reskin_field(&field, &offsets, &scales)
            }
            None => self.avatar.reskin(&offsets),
        };
        if changed > 0 {
            self.upload_skin()?;
        }
        Ok(())
    }

    /// The avatar's skinning weights and dominant joints onto the GPU.
    fn upload_skin(&mut self) -> Result<()> {
        let dev = &self.dev;
        self.gpu.joints.write(dev, 0, bytemuck::cast_slice(&self.avatar.skin_joints))?;
        self.gpu.weights.write(dev, 0, bytemuck::cast_slice(&self.avatar.skin_weights))?;
        if let Some(r) = &self.refined {
            r.dominant.write(dev, 0, bytemuck::cast_slice(&network_dominant(&self.avatar)))?;
        }
        Ok(())
    }
}

/// Records `pack_features` for the avatar posed at `means` with `normals` and canonical
/// `offsets` (the seam map's positions), into `features` [N,16]; the logits are Adam's.
fn record_pack_features(rec: &mut crate::device::Recorder, a: &Adam, gpu: &GpuAvatar, (normals, means, offsets): (&Buffer, &Buffer, &Buffer), features: &Buffer, centre: [f32; 3]) -> Result<()> {
    rec.stage("pack_features");
    let push = PackFeaturesPush {
        color_logits: a.group("color_logits").param.gpu(),
        seg_logits: a.group("seg_logits").param.gpu(),
        aux_logits: a.group("rgb_aux_logits").param.gpu(),
        normals: normals.gpu(),
        means: means.gpu(),
        canonical: gpu.canonical.gpu(),
        offsets: offsets.gpu(),
        features: features.gpu(),
        centre,
        // The release's triplane extent: 2 m on each axis.
        inv_half_extent: 1.0,
        n: gpu.n,
        _pad: 0,
    };
    // The [N,3] inputs as texels where storage loads loop over the lanes, a vec3 texel each
    // where the device has them.
    let ins = [&a.group("color_logits").param, &a.group("seg_logits").param, &a.group("rgb_aux_logits").param, normals, means, &gpu.canonical, offsets];
    let texels = ins.map(|b| Texels::features(b, 3));
    let spec = PackFeaturesSpec { in_texel: texels[0].floats_per_texel() };
    rec.dispatch_lane_texels_spec(&persona_kernels::PACK_FEATURES_TEXELS, &push, &spec, &texels, gpu.n as u64)
}

/// Records `unpack_features_bwd` (`push`'s buffers), its two [N,16] inputs as vec4 texels on
/// a CPU device (`Recorder::vec4_texels`).
pub(crate) fn record_unpack_features_bwd(rec: &mut crate::device::Recorder, push: &UnpackFeaturesBwdPush, features: &Buffer, v_features: &Buffer, n: u32) -> Result<()> {
    let texels = [Texels::vec4s(features), Texels::vec4s(v_features)];
    rec.dispatch_lane_texels(&persona_kernels::UNPACK_FEATURES_BWD_TEXELS, push, &texels, n as u64)
}

/// The network's dominant joint per Gaussian: hands and face read as 0 (they get no offset).
fn network_dominant(avatar: &Avatar) -> Vec<u32> {
    avatar.dominant_joint.iter().zip(&avatar.parts).map(|(&d, &p)| if p == PART_BODY { d as u32 } else { 0 }).collect()
}
