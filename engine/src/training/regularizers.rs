//! The regularisers' meshes and per-Gaussian labels for the avatar trainer: the subdivided
//! mesh and the body model's own (for the scales' Laplacians), which Gaussians keep their
//! template's shape, the release's vertex weights, and the hands' colour targets.
use crate::avatar::Avatar;
use crate::device::{Buffer, Device};
use crate::passes::color_reg::{ColorReg, MouthReg};
use crate::passes::laplacian::{template_base, MeshLaplacian};
use persona_kernels::cpu::laplacian::neighbors;
use crate::Result;

/// The Laplacian regularisers' meshes and per-Gaussian labels, and their three values.
pub(super) struct Regularizers {
    pub fine: MeshLaplacian,
    pub coarse: MeshLaplacian,
    /// [N] f32 vertex weights.
    pub vertex_weight: Buffer,
    /// [N,3] f32 the mean offsets' term's constant part on the fine mesh: the canonical means'
    /// Laplacian where a Gaussian does not keep its template's shape, else 0 (`template_base`:
    /// the term then reads the offsets alone).
    pub mean_base: Buffer,
    /// [N] f32 the refined means' Laplacian weights: the vertex weight where the Gaussian does
    /// not keep its template's shape, else 0 (the release's `(1 - use_template) * weight`).
    pub refined_weight: Buffer,
    /// The hands towards their `rgb_aux` colours (none when the body has no hands).
    pub hand_rgb: Option<ColorReg>,
    /// The inner mouth towards the ring around it (none when the body has no inner mouth).
    pub mouth_rgb: Option<MouthReg>,
    /// [8] f32 lap_mean, lap_scale (fine + coarse as two slots), lap_rgb, hand_rgb,
    /// lap_mean_refined, mouth_in_rgb.
    pub values: Buffer,
}

impl Regularizers {
    /// `rgb_aux_logits` [N,3]: the auxiliary colours (their sigmoid is the hands' target).
    pub fn new(dev: &Device, avatar: &Avatar, rgb_aux_logits: &[f32]) -> Result<Regularizers> {
        let n = avatar.n;
        let expressive: std::collections::HashSet<u32> = avatar.expression.index.iter().copied().collect();
        let (fine_idx, fine_w) = neighbors(n, &avatar.faces);
        let fine = MeshLaplacian::new(dev, &fine_idx, &fine_w)?;
        let coarse_n = avatar.base_faces.iter().map(|&v| v as usize + 1).max().unwrap_or(0);
        let coarse = MeshLaplacian::from_faces(dev, coarse_n, &avatar.base_faces)?;
        // The expression boundary: Gaussians next to an expressive one but not expressive.
        let mut boundary = vec![false; n];
        for t in avatar.faces.chunks(3) {
            let e = t.iter().map(|v| expressive.contains(v)).collect::<Vec<_>>();
            if e.iter().any(|&x| x) {
                for (k, &v) in t.iter().enumerate() {
                    boundary[v as usize] |= !e[k];
                }
            }
        }
        // Which Gaussians keep their template's shape (the release's use_template).
        let mut keeps = vec![false; n];
        let mut vw = vec![1.0f32; n];
        for i in 0..n {
            let (face, hand, expr) = (avatar.parts[i] == crate::body::procedural::PART_FACE, avatar.parts[i] == crate::body::procedural::PART_HANDS, expressive.contains(&(i as u32)));
            keeps[i] = face || hand || expr;
            if face || expr {
                vw[i] = 50.0;
            }
            if hand || boundary[i] {
                vw[i] = 10.0;
            }
        }
        let mean_base = template_base(dev, &fine_idx, &fine_w, &avatar.canonical_means, 3, &keeps)?;
        let refined: Vec<f32> = vw.iter().zip(&keeps).map(|(&w, &k)| if k { 0.0 } else { w }).collect();
        let hands: Vec<u32> = (0..n as u32).filter(|&i| avatar.parts[i as usize] == crate::body::procedural::PART_HANDS).collect();
        let aux: Vec<f32> = rgb_aux_logits.iter().map(|&l| crate::math::sigmoid(l)).collect();
        Ok(Regularizers {
            hand_rgb: ColorReg::new(dev, "reg.hand_rgb", &hands, &aux)?,
            mouth_rgb: {
                let (inner, ring) = super::parts::mouth_sets(avatar);
                MouthReg::new(dev, &inner, &ring)?
            },
            fine,
            coarse,
            vertex_weight: Buffer::from_slice(dev, "reg.vertex_weight", &vw)?,
            mean_base,
            refined_weight: Buffer::from_slice(dev, "reg.refined_weight", &refined)?,
            values: Buffer::from_slice(dev, "reg.values", &[0.0f32; 8])?,
        })
    }
}
