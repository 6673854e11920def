//! The avatar file: one safetensors file with every learnable tensor (mean offsets, log-scales,
//! colour logits, auxiliary colours, segmentation colours, triplane, network), the construction
//! config, the body model's identity (procedural shape, or the SMPL-X file's name and hash) and
//! a format version, and the skinning weights where the body alone does not give them (the
//! release's field rule). The rest of the avatar is rebuilt from the body model on load, so a
//! file stays small and cannot disagree with its body.
use super::network::{init_network, DeformConfig};
use super::Avatar;
use crate::body::procedural::procedural_body;
use crate::body::smplx::BodyModel;
use crate::io::safetensors::SafeTensors;
use crate::{Error, Result};
use persona_kernels::net::{DeformNet, POSE_JOINTS};
use std::path::Path;

pub const FORMAT: &str = "persona-avatar";
pub const VERSION: &str = "1";

/// Which body an avatar was built from.
#[derive(Clone, Debug, PartialEq)]
pub enum BodyIdentity {
    /// The built-in body with these shape coefficients (height, build).
    Procedural { betas: Vec<f64> },
    /// A user's SMPL-X file: its name and FNV-1a 64 hash.
    Smplx { name: String, hash: String },
}

/// Every learnable tensor of an avatar.
#[derive(Clone, Debug, PartialEq)]
pub struct Learnables {
    /// [N,3] static canonical mean offsets
    pub mean_offsets: Vec<f32>,
    /// [N]
    pub log_scales: Vec<f32>,
    /// [N,3] colours as logits (sigmoid)
    pub color_logits: Vec<f32>,
    /// [N,3] the second colour set, learnt from generated frames only
    pub rgb_aux_logits: Vec<f32>,
    /// [N,3] part-segmentation colours
    pub seg_colors: Vec<f32>,
    pub net: DeformNetF32,
    /// The skinning weights as trained, where the body alone does not give them again (the
    /// release's field rule, `TrainConfig::skin_field`); None: the paper's rule recomputes
    /// them from the mean offsets on load.
    pub skinning: Option<Skinning>,
}

/// Every Gaussian's skinning: [N,INFLUENCES] joints and weights, [N] dominant body joints.
#[derive(Clone, Debug, PartialEq)]
pub struct Skinning {
    pub joints: Vec<u32>,
    pub weights: Vec<f32>,
    pub dominant: Vec<u8>,
}

impl Skinning {
    /// An avatar's skinning as it stands.
    pub fn of(a: &Avatar) -> Skinning {
        Skinning { joints: a.skin_joints.clone(), weights: a.skin_weights.clone(), dominant: a.dominant_joint.clone() }
    }

    /// Puts it on `a` (of the same size).
    pub fn apply(&self, a: &mut Avatar) {
        a.skin_joints.clone_from(&self.joints);
        a.skin_weights.clone_from(&self.weights);
        a.dominant_joint.clone_from(&self.dominant);
    }

    /// Writes it as the tensors `skin_joints` and `skin_weights` (`shape`: [N*INFLUENCES] or
    /// [N,INFLUENCES]) and `skin_dominant` [N], all f32.
    pub fn insert(&self, st: &mut SafeTensors, shape: &[usize]) {
        st.insert("skin_joints", shape, self.joints.iter().map(|&j| j as f32).collect());
        st.insert("skin_weights", shape, self.weights.clone());
        st.insert("skin_dominant", &[self.dominant.len()], self.dominant.iter().map(|&d| d as f32).collect());
    }

    /// Reads `insert`'s tensors for `n` Gaussians, None where the file has none; joints must be
    /// whole numbers below the joint count, weights finite and non-negative.
    pub fn read(st: &SafeTensors, file: &str, n: usize, shape: &[usize]) -> Result<Option<Skinning>> {
        if !st.tensors.contains_key("skin_weights") {
            return Ok(None);
        }
        let index = |name: &str, shape: &[usize], below: usize| -> Result<Vec<u32>> {
            let v = st.get(file, name, shape)?;
            if let Some(bad) = v.iter().find(|&&j| !(j >= 0.0 && j < below as f32 && j.fract() == 0.0)) {
                return Err(Error::input(file, name, format!("expected joint indices below {below}, found {bad}")));
            }
            Ok(v.iter().map(|&j| j as u32).collect())
        };
        let joints = index("skin_joints", shape, crate::body::NUM_JOINTS)?;
        let dominant = index("skin_dominant", &[n], crate::body::NUM_BODY_JOINTS + 1)?.into_iter().map(|d| d as u8).collect();
        let weights = st.get(file, "skin_weights", shape)?.to_vec();
        if let Some(bad) = weights.iter().find(|w| !(w.is_finite() && **w >= 0.0)) {
            return Err(Error::input(file, "skin_weights", format!("expected finite non-negative weights, found {bad}")));
        }
        Ok(Some(Skinning { joints, weights, dominant }))
    }
}

/// The network's tensors in f32, as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct DeformNetF32 {
    pub config: DeformConfig,
    pub triplane: Vec<f32>,
    pub layers: Vec<(Vec<f32>, Vec<f32>)>,
    pub norms: Vec<(Vec<f32>, Vec<f32>)>,
}

impl DeformNetF32 {
    pub fn from_net(cfg: DeformConfig, n: &DeformNet) -> Self {
        let f = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        DeformNetF32 { config: cfg, triplane: f(&n.triplane), layers: n.layers.iter().map(|(w, b)| (f(w), f(b))).collect(), norms: n.norms.iter().map(|(g, b)| (f(g), f(b))).collect() }
    }
    pub fn to_net(&self) -> DeformNet {
        let f = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
        DeformNet {
            triplane: f(&self.triplane),
            channels: self.config.channels,
            res: self.config.res,
            layers: self.layers.iter().map(|(w, b)| (f(w), f(b))).collect(),
            norms: self.norms.iter().map(|(g, b)| (f(g), f(b))).collect(),
        }
    }
}


/// Part-segmentation colours (body, hands, face).
pub const SEG_COLORS: [[f32; 3]; 3] = [[0.2, 0.4, 0.9], [0.9, 0.3, 0.2], [0.2, 0.8, 0.3]];

impl Avatar {
    /// The learnables a new avatar starts from: no offsets, its initial scales, its texture,
    /// a fresh network whose offsets are zero.
    pub fn initial_learnables(&self, cfg: DeformConfig, seed: u64) -> Learnables {
        let logits: Vec<f32> = self.colors.iter().map(|&c| crate::math::logit(c, 1e-4)).collect();
        Learnables {
            mean_offsets: vec![0.0; 3 * self.n],
            log_scales: self.log_scales.clone(),
            color_logits: logits.clone(),
            rgb_aux_logits: logits,
            seg_colors: self.parts.iter().flat_map(|&p| SEG_COLORS[p as usize]).collect(),
            net: DeformNetF32::from_net(cfg, &init_network(cfg, seed)),
            skinning: None,
        }
    }
}

/// FNV-1a 64 of a file's bytes, as hex.
pub fn file_hash(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| Error::file(path.display().to_string(), e))?;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    Ok(format!("{h:016x}"))
}

fn identity_json(id: &BodyIdentity) -> String {
    match id {
        BodyIdentity::Procedural { betas } => serde_json::json!({ "kind": "procedural", "betas": betas }).to_string(),
        BodyIdentity::Smplx { name, hash } => serde_json::json!({ "kind": "smplx", "file": name, "fnv1a64": hash }).to_string(),
    }
}

/// Writes an avatar file atomically.
pub fn save(path: &Path, id: &BodyIdentity, l: &Learnables) -> Result<()> {
    save_with(path, id, l, 2)
}

/// `save` for an avatar built with `subdivisions` (recorded in the config, rebuilt on load).
pub fn save_with(path: &Path, id: &BodyIdentity, l: &Learnables, subdivisions: u32) -> Result<()> {
    save_shaped(path, id, l, subdivisions, &super::BodyShape::default())
}

/// `save` for `avatar` as built: its subdivisions and identity (shape coefficients, vertex and
/// joint offsets, stored as `identity_*` tensors) are applied again on load.
pub fn save_avatar(path: &Path, id: &BodyIdentity, l: &Learnables, avatar: &Avatar) -> Result<()> {
    save_shaped(path, id, l, avatar.subdivisions, &avatar.shape)
}

fn save_shaped(path: &Path, id: &BodyIdentity, l: &Learnables, subdivisions: u32, shape: &super::BodyShape) -> Result<()> {
    let n = l.log_scales.len();
    let c = l.net.config;
    let mut st = SafeTensors::default();
    st.insert("mean_offsets", &[n, 3], l.mean_offsets.clone());
    st.insert("log_scales", &[n], l.log_scales.clone());
    st.insert("color_logits", &[n, 3], l.color_logits.clone());
    st.insert("rgb_aux_logits", &[n, 3], l.rgb_aux_logits.clone());
    st.insert("seg_colors", &[n, 3], l.seg_colors.clone());
    let f = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    if !shape.betas.is_empty() {
        st.insert("identity_betas", &[shape.betas.len()], f(&shape.betas));
    }
    if !shape.vertex_offsets.is_empty() {
        st.insert("identity_vertex_offsets", &[shape.vertex_offsets.len() / 3, 3], f(&shape.vertex_offsets));
    }
    if !shape.joint_offsets.is_empty() {
        st.insert("identity_joint_offsets", &[shape.joint_offsets.len(), 3], shape.joint_offsets.iter().flatten().map(|&x| x as f32).collect());
    }
    st.insert("triplane", &[3, c.channels, c.res, c.res], l.net.triplane.clone());
    for (i, (w, b)) in l.net.layers.iter().enumerate() {
        st.insert(&format!("W{i}"), &[b.len(), w.len() / b.len()], w.clone());
        st.insert(&format!("b{i}"), &[b.len()], b.clone());
    }
    for (i, (g, b)) in l.net.norms.iter().enumerate() {
        st.insert(&format!("gn_gamma{i}"), &[g.len()], g.clone());
        st.insert(&format!("gn_beta{i}"), &[b.len()], b.clone());
    }
    if let Some(sk) = &l.skinning {
        sk.insert(&mut st, &[n, super::INFLUENCES]);
    }
    st.metadata.insert("format".into(), FORMAT.into());
    st.metadata.insert("version".into(), VERSION.into());
    st.metadata.insert("gaussians".into(), n.to_string());
    st.metadata.insert("body".into(), identity_json(id));
    st.metadata.insert(
        "config".into(),
        serde_json::json!({ "subdivisions": subdivisions, "influences": super::INFLUENCES, "triplane_channels": c.channels, "triplane_res": c.res, "hidden": c.hidden, "hidden_layers": c.hidden_layers }).to_string(),
    );
    st.write(path)
}

/// Reads an avatar file and rebuilds its avatar from the body it names (`smplx`: the user's
/// SMPL-X file, which must be the one it was built from).
pub fn load(path: &Path, smplx: Option<&Path>) -> Result<(Avatar, Learnables, BodyIdentity)> {
    let file = path.display().to_string();
    let st = SafeTensors::read(path)?;
    let meta = |k: &str| st.metadata.get(k).cloned().ok_or_else(|| Error::input(&file, format!("__metadata__.{k}"), "missing"));
    if meta("format")? != FORMAT {
        return Err(Error::input(&file, "__metadata__.format", format!("expected {FORMAT:?}")));
    }
    let version = meta("version")?;
    if version != VERSION {
        return Err(Error::input(&file, "__metadata__.version", format!("unknown version {version:?}; this engine reads version {VERSION}")));
    }
    let body: serde_json::Value = serde_json::from_str(&meta("body")?).map_err(|e| Error::input(&file, "__metadata__.body", e.to_string()))?;
    let cfgv: serde_json::Value = serde_json::from_str(&meta("config")?).map_err(|e| Error::input(&file, "__metadata__.config", e.to_string()))?;
    let num = |v: &serde_json::Value, k: &str| v.get(k).and_then(|x| x.as_u64()).map(|x| x as usize).ok_or_else(|| Error::input(&file, format!("__metadata__.config.{k}"), "missing or not a number"));
    // Files from before the field existed were all built with two subdivisions.
    let subdivisions = match cfgv.get("subdivisions") {
        None => 2,
        Some(v) => v.as_u64().filter(|&s| s <= 3).ok_or_else(|| Error::input(&file, "__metadata__.config.subdivisions", "expected 0 to 3"))? as u32,
    };
    let cfg = DeformConfig { channels: num(&cfgv, "triplane_channels")?, res: num(&cfgv, "triplane_res")?, hidden: num(&cfgv, "hidden")?, hidden_layers: num(&cfgv, "hidden_layers")? };
    // The identity's tensors, when the avatar was built with one.
    let ident = |name: &str| -> Result<Vec<f64>> {
        match st.tensors.get(name) {
            None => Ok(Vec::new()),
            Some((_, d)) if d.iter().all(|v| v.is_finite()) => Ok(d.iter().map(|&x| x as f64).collect()),
            Some(_) => Err(Error::input(&file, name, "expected finite values")),
        }
    };
    let mut shape = super::BodyShape { betas: ident("identity_betas")?, vertex_offsets: ident("identity_vertex_offsets")?, joint_offsets: ident("identity_joint_offsets")?.chunks(3).map(|c| [c[0], c[1], c[2]]).collect() };
    let (avatar, id) = match body.get("kind").and_then(|k| k.as_str()) {
        Some("procedural") => {
            let betas: Vec<f64> = body.get("betas").and_then(|b| b.as_array()).map(|a| a.iter().filter_map(|x| x.as_f64()).collect()).unwrap_or_default();
            let b = procedural_body();
            if shape.betas.is_empty() {
                shape.betas = betas.clone();
            }
            (Avatar::build_shaped(&b.model, &b.parts, &shape, subdivisions)?, BodyIdentity::Procedural { betas })
        }
        Some("smplx") => {
            let name = body.get("file").and_then(|x| x.as_str()).unwrap_or_default().to_string();
            let hash = body.get("fnv1a64").and_then(|x| x.as_str()).unwrap_or_default().to_string();
            let p = smplx.ok_or_else(|| Error::input(&file, "__metadata__.body", format!("built from the SMPL-X file {name:?}; pass it with --smplx")))?;
            let got = file_hash(p)?;
            if got != hash {
                return Err(Error::input(&file, "__metadata__.body", format!("built from {name:?} with hash {hash}, but {} hashes to {got}", p.display())));
            }
            let model = BodyModel::read(p)?;
            let parts = super::parts_from_weights(&model);
            (Avatar::build_shaped(&model, &parts, &shape, subdivisions)?, BodyIdentity::Smplx { name, hash })
        }
        _ => return Err(Error::input(&file, "__metadata__.body", "expected kind procedural or smplx")),
    };
    let n = avatar.n;
    // Every tensor is checked, so NaN or infinities fail the load instead of rendering blank.
    let t = |name: &str, shape: &[usize]| {
        let d = st.get(&file, name, shape)?;
        let bad = d.iter().filter(|v| !v.is_finite()).count();
        if bad > 0 {
            return Err(Error::input(&file, name, format!("expected finite values, found {bad} NaN or infinite")));
        }
        Ok(d.to_vec())
    };
    let input = 3 * cfg.channels + 6 * POSE_JOINTS;
    let mut layers = Vec::new();
    let mut fan_in = input;
    for i in 0..cfg.hidden_layers {
        layers.push((t(&format!("W{i}"), &[cfg.hidden, fan_in])?, t(&format!("b{i}"), &[cfg.hidden])?));
        fan_in = cfg.hidden;
    }
    let l = cfg.hidden_layers;
    layers.push((t(&format!("W{l}"), &[3, cfg.hidden])?, t(&format!("b{l}"), &[3])?));
    let norms = (0..cfg.hidden_layers).map(|i| Ok((t(&format!("gn_gamma{i}"), &[cfg.hidden])?, t(&format!("gn_beta{i}"), &[cfg.hidden])?))).collect::<Result<Vec<_>>>()?;
    let learn = Learnables {
        mean_offsets: t("mean_offsets", &[n, 3])?,
        log_scales: t("log_scales", &[n])?,
        color_logits: t("color_logits", &[n, 3])?,
        rgb_aux_logits: t("rgb_aux_logits", &[n, 3])?,
        seg_colors: t("seg_colors", &[n, 3])?,
        net: DeformNetF32 { config: cfg, triplane: t("triplane", &[3, cfg.channels, cfg.res, cfg.res])?, layers, norms },
        skinning: Skinning::read(&st, &file, n, &[n, super::INFLUENCES])?,
    };
    Ok((avatar, learn, id))
}
