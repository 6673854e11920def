//! Training settings (the release's defaults; a TOML or JSON file overrides any of them) and the
//! frame schedule (balanced sampling: the photo as often as all generated frames, shuffled
//! per epoch).
use crate::data::subject::Subject;
use crate::math::Rng;
use crate::{Error, Result};

#[derive(Clone, Debug)]
pub struct TrainConfig {
    pub epochs: u32,
    /// Total steps (None: `epochs` passes over the balanced frame list).
    pub steps: Option<u32>,
    pub seed: u64,
    pub deterministic: bool,
    /// Balanced sampling (the photo as often as all generated frames); off: each frame once.
    pub balance: bool,
    pub lr_mean_offsets: f64,
    pub lr_log_scales: f64,
    pub lr_colors: f64,
    pub image_weight: f32,
    pub mask_weight: f32,
    /// LPIPS-VGG's weight in the image loss (the release: 1); used when the trainer is given
    /// LPIPS weights.
    pub lpips_weight: f32,
    /// The refined render through the pose-driven deformation network (the paper's second
    /// render, image weight `refined_image_weight`, the base's other weights): on by default,
    /// as in the paper. On lavapipe the network's forward and backward (`record_backward`: the
    /// forward again and back in batches, at 17-31% of the machine's ceiling) make a step
    /// several times slower than the base render alone.
    pub deform: bool,
    pub refined_image_weight: f32,
    pub lr_network: f64,
    /// Refine each training frame's SMPL-X pose (6D rotations and translation) with the avatar
    /// (the release does): the joint transforms' gradient (`lbs_bwd_transforms`) goes through
    /// the forward-kinematics backward to the frame's pose, Adam on the CPU after the fence.
    pub refine_poses: bool,
    pub lr_pose: f64,
    pub lr_hands: f64,
    /// With `refine_poses`, refine each training frame's expression coefficients too (the
    /// release optimises every SMPL-X parameter; rate `lr_pose`): `expr_bwd` gives their
    /// gradient from the canonical offsets' inside the step, Adam on the CPU after the fence.
    pub refine_expressions: bool,
    /// The geometry losses on the base render (the release's GeoLoss: depth x 0.01, normal,
    /// segmentation), weighted 1 on generated frames and `geometry_photo_weight` on the photo,
    /// from the frame's maps where it has them. The render then carries ten channels (colour,
    /// normal, segmentation, depth) and the segmentation colours are learnt.
    pub geometry: bool,
    pub depth_weight: f32,
    pub geometry_photo_weight: f32,
    pub lr_seg: f64,
    /// The release's Laplacian regularisers (0 turns one off): mean offsets (x50 on the face
    /// and expressive Gaussians, x10 on hands and the expression boundary; hands, face and
    /// expressive Gaussians against the template's Laplacian, the body's absolute), scales
    /// (subdivided and original mesh), colours. `lap_mean_weight` is the release's for its
    /// twice-subdivided mesh: a surface's Laplacian scales with its edge length squared, so an
    /// avatar with fewer subdivisions uses it / 16 per missing level (each level halves the
    /// edges), which keeps the penalty on the same curvature.
    pub lap_mean_weight: f32,
    pub lap_scale_weight: f32,
    pub lap_rgb_weight: f32,
    /// The release's `hand_rgb_reg`: the hands' colours towards their `rgb_aux` colours (the
    /// subject's UV images where it has them), weight 1.
    pub hand_rgb_weight: f32,
    /// The release's `lap_mean_refined`: the Laplacian of the refined render's posed means
    /// (with `deform`), on the Gaussians that do not keep their template's shape, x10 on the
    /// expression boundary; scaled per subdivision level as `lap_mean_weight`.
    pub lap_mean_refined_weight: f32,
    /// The release's hand and eye masks: each hand's Gaussians rendered alone, their alpha L1
    /// against the body mesh's hand triangles rasterised (`hand_mask_weight`, 50, generated
    /// frames only), their colours' total variation inside their own alpha > 0.9
    /// (`hand_tv_weight`, 100, geometry detached); the eyes' Gaussians likewise against the eye
    /// triangles (`eye_mask_weight`, 1, every frame).
    pub hand_mask_weight: f32,
    pub hand_tv_weight: f32,
    pub eye_mask_weight: f32,
    /// The release's seams and `rgb_aux` (with `geometry`): the auxiliary colours learn from
    /// generated frames only (`aux_weight`, 1, ImgLoss with the geometry detached); on the
    /// photo, where the canonical positions rendered as colours have a normalised Sobel norm
    /// above `seam_threshold` (0.02; off the face), dilated by `seam_dilation` (0.015) of the
    /// silhouette's box, the image terms weigh `seam_image_weight` (0.1) and the colour is
    /// pulled towards the auxiliary colour (`seam_weight`, 1, geometry detached).
    pub seams: bool,
    pub aux_weight: f32,
    pub seam_threshold: f32,
    pub seam_dilation: f32,
    pub seam_image_weight: f32,
    pub seam_weight: f32,
    /// The release's `img_albedo`: on the photo (where the subject has its albedo), the base
    /// render's colour over the albedo against the albedo, ImgLoss with the seams' weight (1).
    pub albedo_weight: f32,
    /// The release's face terms on the photo (with `geometry`; `passes::face`): `face_geo`
    /// (`face_geo_weight`, 1: the face in its initial colours over the photo, L1, so only the
    /// geometry learns), and where the photo has a face patch the four patch terms
    /// (`face_patch_weight`, 0.1 each: the face's colour by ImgLoss with the face's seams at
    /// `seam_image_weight`, the face's seam term, the face's coverage against the face mesh,
    /// the initial colours' L1), the face's seams dilated by `face_patch_dilation` (0.06) of
    /// the face's box.
    pub face_geo_weight: f32,
    /// Every this many steps the body Gaussians' skinning weights are recomputed at their
    /// moved means (`Avatar::reskin`: the average of the 16 nearest template vertices', the
    /// paper's rule; the release re-samples a field every step), 100 by default: on the CPU,
    /// about 1.4 s for the 152k-Gaussian avatar on two cores; 0 keeps the initial weights. An
    /// avatar file's weights are recomputed the same way when it is loaded.
    pub reskin_every: u32,
    /// The release's skinning rule instead of the paper's (`avatar::skin_field`): a weight
    /// field on a `skin_field_res`^3 grid (128, the release's) over the template in the star
    /// pose, diffused from the surface, sampled by each body Gaussian at its mean and one and two
    /// scales along each axis; re-sampled every `reskin_every` steps (the release: every step).
    /// Building the 128^3 field takes a few seconds on two cores. The avatar file then carries
    /// the weights, since the body alone does not give them again.
    pub skin_field: bool,
    pub skin_field_res: u32,
    /// The release's `mouth_in_rgb_reg` (1): the inner mouth's colours (`parts::mouth_sets`)
    /// towards the mean colour of the ring around it; off where the body has no inner mouth.
    pub mouth_rgb_weight: f32,
    pub face_patch_weight: f32,
    pub face_patch_dilation: f32,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig { epochs: 5, steps: None, seed: 1, deterministic: false, balance: true, lr_mean_offsets: 1e-3, lr_log_scales: 1e-2, lr_colors: 1e-2, image_weight: 1.0, mask_weight: 1.0, lpips_weight: 1.0, deform: true, refined_image_weight: 0.1, lr_network: 1e-3, refine_poses: true, lr_pose: 1e-3, lr_hands: 1e-4, refine_expressions: true, geometry: true, depth_weight: 0.01, geometry_photo_weight: 0.1, lr_seg: 1e-2, lap_mean_weight: 1e6, lap_scale_weight: 1e6, lap_rgb_weight: 0.1, hand_rgb_weight: 1.0, lap_mean_refined_weight: 1e5, hand_mask_weight: 50.0, hand_tv_weight: 100.0, eye_mask_weight: 1.0, seams: true, aux_weight: 1.0, seam_threshold: 0.02, seam_dilation: 0.015, seam_image_weight: 0.1, seam_weight: 1.0, albedo_weight: 1.0, face_geo_weight: 1.0, reskin_every: 100, skin_field: false, skin_field_res: crate::avatar::skin_field::FIELD_RES, mouth_rgb_weight: 1.0, face_patch_weight: 0.1, face_patch_dilation: 0.06 }
    }
}

impl TrainConfig {
    /// Overrides fields from a config file, TOML where its name ends in `.toml` and JSON
    /// otherwise: one table (object) whose keys are `SETTINGS`' names; an unknown key or a value
    /// of the wrong type is an error naming the file and the key.
    pub fn apply_file(&mut self, path: &std::path::Path) -> Result<()> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| Error::file(&file, e))?;
        let toml = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml"));
        // TOML's values (integers, floats, booleans, tables) map one to one onto JSON's; a
        // date-time becomes a string and fails its setting's type check like any other string.
        let v: serde_json::Value = if toml {
            toml::from_str(&text).map_err(|e| Error::file(&file, format!("not TOML: {}", e.to_string().trim_end())))?
        } else {
            serde_json::from_str(&text).map_err(|e| Error::file(&file, format!("not JSON: {e}")))?
        };
        let obj = v.as_object().ok_or_else(|| Error::file(&file, "expected a JSON object"))?;
        for (k, x) in obj {
            if !self.apply_setting(&file, k, x)? {
                return Err(Error::input(&file, k, format!("unknown setting ({})", SETTINGS.join(", "))));
            }
        }
        // The one setting with a range beyond its type's (the field's grid, `SkinField::build`).
        let max = crate::avatar::skin_field::MAX_FIELD_RES;
        if obj.contains_key("skin_field_res") && !(2..=max).contains(&self.skin_field_res) {
            return Err(Error::input(&file, "skin_field_res", format!("expected 2 to {max} grid points per axis, found {}", self.skin_field_res)));
        }
        Ok(())
    }
}

/// A setting's value from JSON, or an error naming the file and the key.
trait FromSetting: Sized {
    fn from_setting(file: &str, key: &str, x: &serde_json::Value) -> Result<Self>;
}

impl FromSetting for u32 {
    fn from_setting(file: &str, key: &str, x: &serde_json::Value) -> Result<u32> {
        x.as_u64().and_then(|u| u32::try_from(u).ok()).ok_or_else(|| Error::input(file, key, "expected a non-negative integer"))
    }
}

impl FromSetting for Option<u32> {
    fn from_setting(file: &str, key: &str, x: &serde_json::Value) -> Result<Option<u32>> {
        u32::from_setting(file, key, x).map(Some)
    }
}

impl FromSetting for u64 {
    fn from_setting(file: &str, key: &str, x: &serde_json::Value) -> Result<u64> {
        x.as_u64().ok_or_else(|| Error::input(file, key, "expected a non-negative integer"))
    }
}

impl FromSetting for bool {
    fn from_setting(file: &str, key: &str, x: &serde_json::Value) -> Result<bool> {
        x.as_bool().ok_or_else(|| Error::input(file, key, "expected true or false"))
    }
}

impl FromSetting for f64 {
    fn from_setting(file: &str, key: &str, x: &serde_json::Value) -> Result<f64> {
        x.as_f64().filter(|f| f.is_finite()).ok_or_else(|| Error::input(file, key, "expected a finite number"))
    }
}

impl FromSetting for f32 {
    fn from_setting(file: &str, key: &str, x: &serde_json::Value) -> Result<f32> {
        f64::from_setting(file, key, x).map(|v| v as f32)
    }
}

/// The one list of settings a config file may set: `SETTINGS` (their names, for messages and
/// `persona train --help`) and the setter, both from the field names.
macro_rules! settings {
    ($($key:ident),* $(,)?) => {
        pub const SETTINGS: &[&str] = &[$(stringify!($key)),*];
        impl TrainConfig {
            /// Sets `key` from `x`; false when there is no such setting.
            fn apply_setting(&mut self, file: &str, key: &str, x: &serde_json::Value) -> Result<bool> {
                match key {
                    $(stringify!($key) => self.$key = FromSetting::from_setting(file, key, x)?,)*
                    _ => return Ok(false),
                }
                Ok(true)
            }
        }
    };
}

settings!(
    epochs, steps, seed, deterministic, balance, lr_mean_offsets, lr_log_scales, lr_colors, image_weight, mask_weight, lpips_weight, deform, refined_image_weight, lr_network,
    refine_poses, lr_pose, lr_hands, refine_expressions, geometry, depth_weight, geometry_photo_weight, lr_seg, lap_mean_weight, lap_scale_weight, lap_rgb_weight, hand_rgb_weight, lap_mean_refined_weight,
    hand_mask_weight, hand_tv_weight, eye_mask_weight, seams, aux_weight, seam_threshold, seam_dilation, seam_image_weight, seam_weight, albedo_weight,
    face_geo_weight, face_patch_weight, face_patch_dilation, mouth_rgb_weight, reskin_every, skin_field, skin_field_res,
);

/// `persona train --config`'s help: every setting by name.
pub fn settings_help() -> String {
    format!("A config file overriding training settings, TOML (a name ending in .toml: `key = value` lines) or JSON (an object), with any of {}", SETTINGS.join(", "))
}

#[derive(Clone, Copy, Debug)]
pub struct TrainStep {
    pub step: u32,
    /// The step's loss: the sum of `parts`.
    pub loss: f64,
    pub parts: LossParts,
    pub psnr: f64,
}

/// A step's loss by kind, each weighted as it enters the total.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LossParts {
    /// The base render's colour terms (L1 and 1 - SSIM; the auxiliary colour's too).
    pub image: f64,
    pub mask: f64,
    /// The base render's depth, normal and segmentation terms.
    pub geometry: f64,
    pub lpips: f64,
    /// Every term of the refined render.
    pub refined: f64,
    /// The photo's seam, albedo and face terms.
    pub seams: f64,
    /// The Laplacians and the colour regularisers, the hand and eye masks and the hands' TV.
    pub regularizers: f64,
}

impl LossParts {
    pub fn total(&self) -> f64 {
        self.image + self.mask + self.geometry + self.lpips + self.refined + self.seams + self.regularizers
    }

    /// The non-zero parts, short, for a progress line: `img 0.1234 mask 0.0100 ...`.
    pub fn brief(&self) -> String {
        let named = [("img", self.image), ("mask", self.mask), ("geo", self.geometry), ("lpips", self.lpips), ("ref", self.refined), ("seam", self.seams), ("reg", self.regularizers)];
        named.iter().filter(|p| p.1 != 0.0).map(|(n, v)| format!("{n} {v:.4}")).collect::<Vec<_>>().join(" ")
    }
}

/// (split index, frame index) in training order.
pub fn schedule(subject: &Subject, cfg: &TrainConfig) -> Vec<(usize, usize)> {
    let mut rng = Rng::new(cfg.seed);
    let generated: Vec<(usize, usize)> = subject.splits.iter().enumerate().filter(|(_, s)| s.name.starts_with("generated")).flat_map(|(si, s)| (0..s.frames.len()).map(move |f| (si, f))).collect();
    let captured = subject.splits.iter().position(|s| s.name == "captured").expect("a subject has a captured split");
    let photos = subject.splits[captured].frames.len();
    let mut epoch: Vec<(usize, usize)> = generated.clone();
    let repeats = if cfg.balance { generated.len().max(1) } else { photos };
    epoch.extend((0..repeats).map(|i| (captured, i % photos)));
    let mut order = Vec::new();
    let total = cfg.steps.map_or(cfg.epochs as usize * epoch.len(), |s| s as usize);
    while order.len() < total {
        let mut e = epoch.clone();
        for i in (1..e.len()).rev() {
            e.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
        }
        order.extend(e);
    }
    order.truncate(total);
    order
}
