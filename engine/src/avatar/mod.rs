//! The PERSONA avatar: one Gaussian per vertex of the body mesh subdivided twice, skinning
//! weights per Gaussian (the average of the 16 nearest template vertices' for the body, the
//! model's own interpolated weights for hands and face), the dominant joint and 4-ring joint
//! masks for the deformation network, log-scales from the 3 nearest neighbours, the canonical
//! star pose (hips +-1/3 rad about z), and template positions kept for the triplane.
pub mod file;
pub mod knn;
pub mod network;
pub mod skin;
pub mod skin_field;
pub mod subdivide;
pub mod texture;

use crate::body::kinematics::{forward_kinematics, joint_rotations, skinning_transforms, Rigid};
use crate::math::DVec3;
use crate::body::procedural::{PART_BODY, PART_FACE, PART_HANDS};
use crate::body::smplx::BodyModel;
use crate::body::{NUM_BODY_JOINTS, NUM_JOINTS};
use knn::Grid;
use subdivide::{Mesh, UvMesh};

/// Skinning influences kept per Gaussian (renormalised).
pub const INFLUENCES: usize = 8;

/// A body's identity beyond the model: shape coefficients, template vertex offsets [V*3] and
/// rest-joint offsets [55] (empty: none).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BodyShape {
    pub betas: Vec<f64>,
    pub vertex_offsets: Vec<f64>,
    pub joint_offsets: Vec<[f64; 3]>,
}

/// The body model's expression directions on the Gaussians that have any, in canonical space
/// (rest-space directions through each Gaussian's blended canonical rotation, so that an
/// offset added before skinning moves it as the expression moves the model's surface).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ExpressionBasis {
    /// Coefficients used (the model's, at most `EXPRESSIONS`).
    pub count: usize,
    /// [M] Gaussians with a non-zero direction.
    pub index: Vec<u32>,
    /// [M,3,count]
    pub dirs: Vec<f32>,
}

impl ExpressionBasis {
    /// The canonical offsets [N,3] of expression `expr` (coefficients beyond `count` are
    /// ignored: the model cannot show them; `ignores` says when that happens).
    pub fn offsets(&self, n: usize, expr: &[f64]) -> crate::Result<Vec<f64>> {
        let c = self.coefficients(expr)?;
        let dirs: Vec<f64> = self.dirs.iter().map(|&d| d as f64).collect();
        let mut out = vec![0.0; 3 * n];
        persona_kernels::cpu::lbs::expr_fwd(&c, &self.index, &dirs, &mut out);
        Ok(out)
    }

    /// Whether `expr` has non-zero coefficients beyond the model's `count` (a subject fitted
    /// with SMPL-X's 50 on a body with fewer): callers warn once.
    pub fn ignores(&self, expr: &[f64]) -> bool {
        expr.iter().skip(self.count).any(|&x| x != 0.0)
    }

    /// `expr` cut or padded to `count` values; a non-finite coefficient is an error.
    pub fn coefficients(&self, expr: &[f64]) -> crate::Result<Vec<f64>> {
        if let Some(x) = expr.iter().find(|x| !x.is_finite()) {
            return Err(crate::Error::Invalid(format!("an expression coefficient is {x}")));
        }
        let mut c = expr.iter().take(self.count).copied().collect::<Vec<_>>();
        c.resize(self.count, 0.0);
        Ok(c)
    }
}

#[derive(Clone, Debug)]
pub struct Avatar {
    pub n: usize,
    /// [N,3] canonical (star pose) means.
    pub canonical_means: Vec<f32>,
    /// [N,3] rest template positions (triplane coordinates).
    pub template_positions: Vec<f32>,
    /// [N]
    pub log_scales: Vec<f32>,
    /// [N,3] RGB in [0, 1] (procedural texture).
    pub colors: Vec<f32>,
    /// [N, INFLUENCES] joint indices and weights.
    pub skin_joints: Vec<u32>,
    pub skin_weights: Vec<f32>,
    /// [N] in 0..=21 (hands and face map to their body ancestor).
    pub dominant_joint: Vec<u8>,
    /// [N] PART_*
    pub parts: Vec<u8>,
    /// [F,3] subdivided triangles (for normals and Laplacians).
    pub faces: Vec<u32>,
    /// [F0,3] the body model's own triangles, on the first Gaussians (subdivision keeps the
    /// original vertices first): the coarse mesh of the scale Laplacian.
    pub base_faces: Vec<u32>,
    /// Rest joints of the shaped body.
    pub rest_joints: Vec<[f64; 3]>,
    pub parents: Vec<i32>,
    /// Per-joint canonical skinning transforms (rest to star pose).
    pub canonical: Vec<Rigid>,
    /// [22,21]: row j marks body joints 1..=21 within 4 hops of joint j; row 0 all zero.
    pub ring_mask: Vec<[u8; NUM_BODY_JOINTS]>,
    /// Times the body mesh was subdivided (PERSONA: 2; synthetic test subjects use fewer).
    pub subdivisions: u32,
    /// The identity it was built with (saved with the avatar, applied again on load).
    pub shape: BodyShape,
    /// Expression directions (empty for a model without any).
    pub expression: ExpressionBasis,
    /// The subdivided mesh's texture layout (faces parallel to `faces`), when the body model
    /// has one.
    pub uv: Option<UvMesh>,
    /// What `reskin` recomputes the weights from (None for an avatar assembled by hand).
    pub skin_source: Option<std::sync::Arc<skin::SkinSource>>,
}

/// The star pose: SMPL-X axis-angles with the hips turned +-1/3 rad about z.
pub fn star_pose() -> Vec<f64> {
    let mut p = vec![0.0; NUM_JOINTS * 3];
    p[3 + 2] = 1.0 / 3.0; // left hip
    p[6 + 2] = -1.0 / 3.0; // right hip
    p
}

fn hops(parents: &[i32], a: usize, b: usize) -> usize {
    let depth = |mut j: usize| {
        let mut d = 0;
        while parents[j] >= 0 {
            j = parents[j] as usize;
            d += 1;
        }
        d
    };
    let (mut x, mut y) = (a, b);
    let (mut dx, mut dy) = (depth(x), depth(y));
    let mut n = 0;
    while dx > dy {
        x = parents[x] as usize;
        dx -= 1;
        n += 1;
    }
    while dy > dx {
        y = parents[y] as usize;
        dy -= 1;
        n += 1;
    }
    while x != y {
        x = parents[x] as usize;
        y = parents[y] as usize;
        n += 2;
    }
    n
}

/// Row j: the body joints 1..=21 within 4 hops of joint j (row 0 zero, as PERSONA masks it).
pub fn ring_masks(parents: &[i32]) -> Vec<[u8; NUM_BODY_JOINTS]> {
    (0..=NUM_BODY_JOINTS)
        .map(|j| {
            let mut row = [0u8; NUM_BODY_JOINTS];
            if j > 0 {
                for k in 1..=NUM_BODY_JOINTS {
                    row[k - 1] = (hops(parents, j, k) <= 4) as u8;
                }
            }
            row
        })
        .collect()
}

/// Parts of a model without labels: by each vertex's dominant joint.
pub fn parts_from_weights(m: &BodyModel) -> Vec<u8> {
    (0..m.num_vertices())
        .map(|v| {
            let w = &m.weights[v * NUM_JOINTS..(v + 1) * NUM_JOINTS];
            let j = (0..NUM_JOINTS).max_by(|&a, &b| w[a].total_cmp(&w[b])).unwrap();
            if j >= 25 || j == 20 || j == 21 { PART_HANDS } else if (22..25).contains(&j) { PART_FACE } else { PART_BODY }
        })
        .collect()
}

fn body_ancestor(parents: &[i32], mut j: usize) -> usize {
    while j > NUM_BODY_JOINTS {
        j = parents[j] as usize;
    }
    j
}

/// The model's first `EXPRESSIONS` expression directions carried to the subdivided mesh and
/// turned into canonical space.
fn expression_basis(model: &BodyModel, fine: &Mesh, canonical: &[Rigid], joints: &[u32], weights: &[f32]) -> ExpressionBasis {
    let count = model.num_expression.min(crate::body::EXPRESSIONS);
    let s = model.num_shape + model.num_expression;
    let base = (0..model.num_vertices())
        .map(|v| {
            let d: Vec<f32> = (0..3).flat_map(|k| (0..count).map(move |e| (v, k, e))).map(|(v, k, e)| model.shapedirs[(3 * v + k) * s + model.num_shape + e] as f32).collect();
            d.iter().any(|&x| x != 0.0).then_some(d)
        })
        .collect();
    let mut out = ExpressionBasis { count, ..Default::default() };
    for (i, d) in fine.carry_sparse(base, 3 * count).into_iter().enumerate() {
        let Some(d) = d else { continue };
        let mut lin = crate::math::DMat3::ZERO;
        for k in 0..INFLUENCES {
            lin += canonical[joints[i * INFLUENCES + k] as usize].r * weights[i * INFLUENCES + k] as f64;
        }
        out.index.push(i as u32);
        let mut rotated = vec![0.0f32; 3 * count];
        for e in 0..count {
            let v = lin * DVec3::new(d[e] as f64, d[count + e] as f64, d[2 * count + e] as f64);
            (0..3).for_each(|k| rotated[k * count + e] = v[k] as f32);
        }
        out.dirs.extend(rotated);
    }
    out
}

impl Avatar {
    /// Builds the avatar of `model` with shape `betas` and vertex labels `parts`, on the mesh
    /// subdivided twice (PERSONA's).
    pub fn build(model: &BodyModel, parts: &[u8], betas: &[f64]) -> crate::Result<Avatar> {
        Self::build_with(model, parts, betas, 2)
    }

    /// `build` with the mesh subdivided `subdivisions` times (0 to 3).
    pub fn build_with(model: &BodyModel, parts: &[u8], betas: &[f64], subdivisions: u32) -> crate::Result<Avatar> {
        Self::build_shaped(model, parts, &BodyShape { betas: betas.to_vec(), ..Default::default() }, subdivisions)
    }

    /// `build_with` for a subject's identity: shape coefficients (trailing ones beyond the
    /// model's count must be zero), per-vertex offsets of the template (the release's face
    /// offsets) and per-joint offsets of the rest joints.
    pub fn build_shaped(model: &BodyModel, parts: &[u8], shape: &BodyShape, subdivisions: u32) -> crate::Result<Avatar> {
        if subdivisions > 3 {
            return Err(crate::Error::Invalid(format!("{subdivisions} subdivisions; at most 3")));
        }
        let keep = shape.betas.len().min(model.num_shape);
        if let Some(i) = shape.betas[keep..].iter().position(|&b| b != 0.0) {
            return Err(crate::Error::Invalid(format!("shape coefficient {} is {} but the body model has {} shape components", keep + i, shape.betas[keep + i], model.num_shape)));
        }
        let mut shaped = model.shaped(&shape.betas[..keep], &[])?;
        if !shape.vertex_offsets.is_empty() {
            if shape.vertex_offsets.len() != shaped.len() {
                return Err(crate::Error::Invalid(format!("{} vertex offsets for a model of {} vertices", shape.vertex_offsets.len() / 3, shaped.len() / 3)));
            }
            shaped.iter_mut().zip(&shape.vertex_offsets).for_each(|(v, o)| *v += o);
        }
        let mut rest = model.regress_joints(&shaped);
        if !shape.joint_offsets.is_empty() {
            if shape.joint_offsets.len() != rest.len() {
                return Err(crate::Error::Invalid(format!("{} joint offsets for {} joints", shape.joint_offsets.len(), rest.len())));
            }
            for (j, o) in rest.iter_mut().zip(&shape.joint_offsets) {
                (0..3).for_each(|k| j[k] += o[k]);
            }
        }
        let mut fine = Mesh { positions: shaped.clone(), faces: model.faces.clone(), weights: model.weights.clone(), joints: NUM_JOINTS, parts: parts.to_vec(), midpoints: Vec::new() };
        let mut uv = (!model.ft.is_empty()).then(|| UvMesh { coords: model.vt.clone(), faces: model.ft.clone() });
        for _ in 0..subdivisions {
            fine = fine.subdivide();
            uv = uv.map(|u| u.subdivide());
        }
        let n = fine.num_vertices();

        // Skinning weights: body Gaussians average their 16 nearest template vertices.
        let grid = Grid::new(&shaped, skin::GRID_CELL);
        let mut skin_joints = vec![0u32; n * INFLUENCES];
        let mut skin_weights = vec![0.0f32; n * INFLUENCES];
        let mut dominant_joint = vec![0u8; n];
        for i in 0..n {
            let (j, w, dom) = if fine.parts[i] == PART_BODY {
                let q = [fine.positions[3 * i], fine.positions[3 * i + 1], fine.positions[3 * i + 2]];
                skin::strongest(&skin::average_weights(&grid, &model.weights, q), &model.parents)
            } else {
                skin::strongest(&fine.weights[i * NUM_JOINTS..(i + 1) * NUM_JOINTS], &model.parents)
            };
            skin_joints[i * INFLUENCES..(i + 1) * INFLUENCES].copy_from_slice(&j);
            skin_weights[i * INFLUENCES..(i + 1) * INFLUENCES].copy_from_slice(&w);
            dominant_joint[i] = dom;
        }

        // Canonical star pose.
        let pose = star_pose();
        let rots = joint_rotations(&pose, NUM_JOINTS);
        let canonical = skinning_transforms(&forward_kinematics(&rots, &rest, &model.parents), &rest);
        let mut canonical_means = vec![0.0f32; 3 * n];
        for i in 0..n {
            let x = DVec3::new(fine.positions[3 * i], fine.positions[3 * i + 1], fine.positions[3 * i + 2]);
            let mut p = [0.0; 3];
            for k in 0..INFLUENCES {
                let (j, w) = (skin_joints[i * INFLUENCES + k] as usize, skin_weights[i * INFLUENCES + k] as f64);
                let y = canonical[j].apply(x);
                for d in 0..3 {
                    p[d] += w * y[d];
                }
            }
            canonical_means[3 * i..3 * i + 3].copy_from_slice(&p.map(|v| v as f32));
        }

        // Log-scales: log of the RMS distance to the 3 nearest Gaussians.
        let cm: Vec<f64> = canonical_means.iter().map(|&v| v as f64).collect();
        let spacing = 0.005;
        let g2 = Grid::new(&cm, spacing);
        let log_scales = (0..n)
            .map(|i| {
                let nn = g2.nearest([cm[3 * i], cm[3 * i + 1], cm[3 * i + 2]], 3, Some(i as u32));
                let ms = nn.iter().map(|d| d.0).sum::<f64>() / nn.len().max(1) as f64;
                (ms.sqrt().max(1e-5).ln()) as f32
            })
            .collect();
        let expression = expression_basis(model, &fine, &canonical, &skin_joints, &skin_weights);
        let template_positions: Vec<f32> = fine.positions.iter().map(|&v| v as f32).collect();
        let to_rest = (0..n)
            .map(|i| {
                let mut lin = crate::math::DMat3::ZERO;
                for k in 0..INFLUENCES {
                    lin += canonical[skin_joints[i * INFLUENCES + k] as usize].r * skin_weights[i * INFLUENCES + k] as f64;
                }
                lin.inverse()
            })
            .collect();
        let skin_source = Some(std::sync::Arc::new(skin::SkinSource { template: shaped.clone(), weights: model.weights.clone(), rest: fine.positions.clone(), to_rest }));
        let colors = texture::procedural_colors(&template_positions, &fine.parts);
        Ok(Avatar {
            n,
            canonical_means,
            template_positions,
            log_scales,
            colors,
            skin_joints,
            skin_weights,
            dominant_joint,
            parts: fine.parts,
            faces: fine.faces,
            base_faces: model.faces.clone(),
            rest_joints: rest,
            parents: model.parents.clone(),
            canonical,
            ring_mask: ring_masks(&model.parents),
            subdivisions,
            shape: shape.clone(),
            expression,
            uv,
            skin_source,
        })
    }

    /// [N,2] each Gaussian's texture coordinates (None: the body model has no UVs).
    pub fn gaussian_uvs(&self) -> Option<Vec<f32>> {
        self.uv.as_ref().map(|u| u.per_vertex(&self.faces, self.n))
    }

    /// Per-joint transforms taking canonical means to the pose `full_pose` (55 x 3 axis-angle)
    /// with translation `transl`: FK(pose) FK(canonical)^-1, then the translation.
    pub fn frame_transforms(&self, full_pose: &[f64], transl: [f64; 3]) -> Vec<Rigid> {
        self.transforms_from_rotations(&joint_rotations(full_pose, NUM_JOINTS), transl)
    }

    /// `frame_transforms` from each joint's local rotation (`body::pose::transforms_bwd` is its
    /// backward).
    pub fn transforms_from_rotations(&self, rots: &[crate::math::DMat3], transl: [f64; 3]) -> Vec<Rigid> {
        let target = skinning_transforms(&forward_kinematics(rots, &self.rest_joints, &self.parents), &self.rest_joints);
        target
            .iter()
            .zip(&self.canonical)
            .map(|(t, c)| {
                let mut a = t.compose(&c.inverse());
                a.t += DVec3::from_array(transl);
                a
            })
            .collect()
    }
}
