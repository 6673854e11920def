//! SMPL-X model files (`.npz`: `v_template`, `f`, `weights`, `J_regressor`, `kintree_table`,
//! `shapedirs`, `posedirs`, `hands_mean{l,r}`, ...), every key's shape checked, and the body
//! forward of the official `smplx` package's `lbs()`, in f64.
use super::kinematics::{blend, forward_kinematics, joint_rotations, skinning_transforms, Rigid};
use crate::math::DVec3;
use super::NUM_JOINTS;
use crate::io::npz::{Dim, Npz};
use crate::{Error, Result};
use std::path::Path;

/// A body model in the SMPL-X layout.
#[derive(Clone, Debug)]
pub struct BodyModel {
    /// Where it came from (for errors and the avatar's identity).
    pub name: String,
    /// [V,3]
    pub v_template: Vec<f64>,
    /// [F,3]
    pub faces: Vec<u32>,
    /// [V,55]
    pub weights: Vec<f64>,
    /// [55,V] dense
    pub j_regressor: Vec<f64>,
    /// [55]; -1 for the root
    pub parents: Vec<i32>,
    /// [V,3,S]: shape components first, then expression components.
    pub shapedirs: Vec<f64>,
    pub num_shape: usize,
    pub num_expression: usize,
    /// [V,3,486] pose correctives (may be empty)
    pub posedirs: Vec<f64>,
    pub hands_mean_left: Vec<f64>,
    pub hands_mean_right: Vec<f64>,
    /// [T,2] texture coordinates (v up: texel row (1 - v) H) and [F,3] the triangles' corners
    /// in them (`vt`, `ft` of SMPL-X files); both empty when the file has none.
    pub vt: Vec<f64>,
    pub ft: Vec<u32>,
}

/// Pose and shape of one body.
#[derive(Clone, Debug, Default)]
pub struct BodyParams {
    /// [55,3] axis-angle per joint (SMPL-X order, hand poses already absolute).
    pub full_pose: Vec<f64>,
    pub betas: Vec<f64>,
    pub expression: Vec<f64>,
    pub transl: [f64; 3],
}

/// What the body forward gives.
#[derive(Clone, Debug)]
pub struct BodyOutput {
    /// [V,3]
    pub vertices: Vec<f64>,
    /// [55,3] posed joints
    pub joints: Vec<f64>,
    /// [V,3] rest vertices after blend shapes (before posing)
    pub shaped: Vec<f64>,
    /// [55,3] rest joints
    pub rest_joints: Vec<[f64; 3]>,
    /// Per-joint skinning transforms (translation excluded).
    pub transforms: Vec<Rigid>,
}

impl BodyModel {
    pub fn read(path: &Path) -> Result<BodyModel> {
        let npz = Npz::read(path)?;
        Self::from_npz(&npz)
    }

    pub fn from_npz(z: &Npz) -> Result<BodyModel> {
        let file = &z.file;
        let v = z.get("v_template", &[Dim::Any, Dim::Exactly(3)])?.shape[0];
        if v == 0 || z.get("f", &[Dim::Any, Dim::Exactly(3)])?.shape[0] == 0 {
            return Err(Error::input(file, if v == 0 { "v_template" } else { "f" }, "expected at least one vertex and one triangle"));
        }
        let v_template = z.f64s("v_template", &[Dim::Exactly(v), Dim::Exactly(3)])?;
        let fa = z.get("f", &[Dim::Any, Dim::Exactly(3)])?;
        let faces_f: Vec<f64> = fa.to_f64();
        if let Some(bad) = faces_f.iter().find(|&&i| i < 0.0 || i >= v as f64 || i.fract() != 0.0) {
            return Err(Error::input(file, "f", format!("expected vertex indices in 0..{v}, found {bad}")));
        }
        let faces = faces_f.iter().map(|&i| i as u32).collect();
        let weights = z.f64s("weights", &[Dim::Exactly(v), Dim::Exactly(NUM_JOINTS)])?;
        let j_regressor = z.f64s("J_regressor", &[Dim::Exactly(NUM_JOINTS), Dim::Exactly(v)])?;
        let kt = z.get("kintree_table", &[Dim::Exactly(2), Dim::Exactly(NUM_JOINTS)])?.to_f64();
        let mut parents = vec![-1i32; NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            let p = kt[j];
            parents[j] = if j == 0 { -1 } else if p >= 0.0 && (p as usize) < j { p as i32 } else {
                return Err(Error::input(file, "kintree_table", format!("joint {j} has parent {p}; expected an earlier joint")));
            };
        }
        let sd = z.get("shapedirs", &[Dim::Exactly(v), Dim::Exactly(3), Dim::Any])?;
        let s = sd.shape[2];
        if s < 10 {
            return Err(Error::input(file, "shapedirs", format!("expected at least 10 components, found {s}")));
        }
        let shapedirs = z.f64s("shapedirs", &[Dim::Exactly(v), Dim::Exactly(3), Dim::Exactly(s)])?;
        // SMPL-X files hold 300 shape and 100 expression components (older ones 10 + 10).
        let (num_shape, num_expression) = if s >= 400 { (300, s - 300) } else if s == 20 { (10, 10) } else { (s, 0) };
        let posedirs = if z.has("posedirs") { z.f64s("posedirs", &[Dim::Exactly(v), Dim::Exactly(3), Dim::Exactly((NUM_JOINTS - 1) * 9)])? } else { Vec::new() };
        let hands = |key: &str| -> Result<Vec<f64>> { if z.has(key) { z.f64s(key, &[Dim::Exactly(45)]) } else { Ok(vec![0.0; 45]) } };
        let (vt, ft) = if z.has("vt") && z.has("ft") {
            let t = z.get("vt", &[Dim::Any, Dim::Exactly(2)])?.shape[0];
            let vt = z.f64s("vt", &[Dim::Exactly(t), Dim::Exactly(2)])?;
            let ft = z.get("ft", &[Dim::Exactly(fa.shape[0]), Dim::Exactly(3)])?.to_f64();
            if let Some(bad) = ft.iter().find(|&&i| i < 0.0 || i >= t as f64 || i.fract() != 0.0) {
                return Err(Error::input(file, "ft", format!("expected texture coordinate indices in 0..{t}, found {bad}")));
            }
            if let Some(bad) = vt.iter().find(|x| !x.is_finite()) {
                return Err(Error::input(file, "vt", format!("expected finite texture coordinates, found {bad}")));
            }
            (vt, ft.iter().map(|&i| i as u32).collect())
        } else {
            (Vec::new(), Vec::new())
        };
        let m = BodyModel {
            name: file.clone(),
            vt,
            ft,
            v_template,
            faces,
            weights,
            j_regressor,
            parents,
            shapedirs,
            num_shape,
            num_expression,
            posedirs,
            hands_mean_left: hands("hands_meanl")?,
            hands_mean_right: hands("hands_meanr")?,
        };
        Ok(m)
    }

    pub fn num_vertices(&self) -> usize {
        self.v_template.len() / 3
    }

    fn num_dirs(&self) -> usize {
        self.num_shape + self.num_expression
    }

    /// Rest vertices with shape and expression blend shapes.
    pub fn shaped(&self, betas: &[f64], expression: &[f64]) -> Result<Vec<f64>> {
        if betas.len() > self.num_shape {
            return Err(Error::Invalid(format!("{}: {} betas, the model has {} shape components", self.name, betas.len(), self.num_shape)));
        }
        if expression.len() > self.num_expression {
            return Err(Error::Invalid(format!("{}: {} expression values, the model has {}", self.name, expression.len(), self.num_expression)));
        }
        let s = self.num_dirs();
        let mut out = self.v_template.clone();
        for (i, o) in out.iter_mut().enumerate() {
            let dirs = &self.shapedirs[i * s..(i + 1) * s];
            *o += betas.iter().zip(dirs).map(|(b, d)| b * d).sum::<f64>();
            *o += expression.iter().zip(&dirs[self.num_shape..]).map(|(e, d)| e * d).sum::<f64>();
        }
        Ok(out)
    }

    /// Joints regressed from vertices [V,3].
    pub fn regress_joints(&self, verts: &[f64]) -> Vec<[f64; 3]> {
        let v = self.num_vertices();
        (0..NUM_JOINTS)
            .map(|j| {
                let row = &self.j_regressor[j * v..(j + 1) * v];
                let mut p = [0.0; 3];
                for (i, w) in row.iter().enumerate() {
                    if *w != 0.0 {
                        for k in 0..3 {
                            p[k] += w * verts[3 * i + k];
                        }
                    }
                }
                p
            })
            .collect()
    }

    /// The body forward (`smplx.lbs`): blend shapes, joints, pose correctives (optional),
    /// forward kinematics and linear blend skinning, plus translation.
    pub fn forward(&self, p: &BodyParams, posedirs: bool) -> Result<BodyOutput> {
        if p.full_pose.len() != NUM_JOINTS * 3 {
            return Err(Error::Invalid(format!("full_pose has {} values; expected 55 x 3", p.full_pose.len())));
        }
        if let Some(x) = p.full_pose.iter().chain(&p.betas).chain(&p.expression).chain(&p.transl).find(|x| !x.is_finite()) {
            return Err(Error::Invalid(format!("body parameters contain a non-finite value {x}")));
        }
        let shaped = self.shaped(&p.betas, &p.expression)?;
        let rest = self.regress_joints(&shaped);
        let rots = joint_rotations(&p.full_pose, NUM_JOINTS);
        let mut posed = shaped.clone();
        if posedirs && !self.posedirs.is_empty() {
            let mut feat = Vec::with_capacity((NUM_JOINTS - 1) * 9);
            for r in &rots[1..] {
                for i in 0..3 {
                    for (j, v) in r.row(i).to_array().iter().enumerate() {
                        feat.push(v - if i == j { 1.0 } else { 0.0 });
                    }
                }
            }
            let np = feat.len();
            for (i, o) in posed.iter_mut().enumerate() {
                let dirs = &self.posedirs[i * np..(i + 1) * np];
                *o += feat.iter().zip(dirs).map(|(f, d)| f * d).sum::<f64>();
            }
        }
        let world = forward_kinematics(&rots, &rest, &self.parents);
        let transforms = skinning_transforms(&world, &rest);
        let v = self.num_vertices();
        let mut vertices = vec![0.0; 3 * v];
        for i in 0..v {
            let w = &self.weights[i * NUM_JOINTS..(i + 1) * NUM_JOINTS];
            let out = blend(&transforms, w, DVec3::new(posed[3 * i], posed[3 * i + 1], posed[3 * i + 2]));
            for k in 0..3 {
                vertices[3 * i + k] = out[k] + p.transl[k];
            }
        }
        let joints = world.iter().flat_map(|g| [0, 1, 2].map(|k| g.t[k] + p.transl[k])).collect();
        Ok(BodyOutput { vertices, joints, shaped, rest_joints: rest, transforms })
    }
}

impl BodyParams {
    /// `full_pose` [55,3], `betas`, `expression`, `transl` [3] from an npz (the fixture schema).
    pub fn from_npz(z: &Npz) -> Result<BodyParams> {
        let full_pose = z.f64s("full_pose", &[Dim::Exactly(NUM_JOINTS), Dim::Exactly(3)])?;
        let betas = if z.has("betas") { z.f64s("betas", &[Dim::Any])? } else { Vec::new() };
        let expression = if z.has("expression") { z.f64s("expression", &[Dim::Any])? } else { Vec::new() };
        let t = if z.has("transl") { z.f64s("transl", &[Dim::Exactly(3)])? } else { vec![0.0; 3] };
        Ok(BodyParams { full_pose, betas, expression, transl: [t[0], t[1], t[2]] })
    }
}
