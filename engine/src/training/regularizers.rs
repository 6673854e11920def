//! The Laplacian regularisers' meshes and per-Gaussian labels for the avatar trainer: the
//! subdivided mesh and the body model's own (for the scales), which Gaussians keep their
//! template's shape, and the release's vertex weights.
use crate::avatar::Avatar;
use crate::device::{Buffer, Device};
use crate::passes::laplacian::MeshLaplacian;
use crate::Result;

/// The Laplacian regularisers' meshes and per-Gaussian labels, and their three values.
pub(super) struct Regularizers {
    pub fine: MeshLaplacian,
    pub coarse: MeshLaplacian,
    /// [N] u32: against the template (hands, face, expressive); [N] f32 vertex weights.
    pub use_template: Buffer,
    pub vertex_weight: Buffer,
    /// [3] f32 lap_mean, lap_scale (fine + coarse as two slots), lap_rgb.
    pub values: Buffer,
}

impl Regularizers {
    pub fn new(dev: &Device, avatar: &Avatar) -> Result<Regularizers> {
        let n = avatar.n;
        let expressive: std::collections::HashSet<u32> = avatar.expression.index.iter().copied().collect();
        let fine = MeshLaplacian::from_faces(dev, n, &avatar.faces)?;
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
        let mut use_t = vec![0u32; n];
        let mut vw = vec![1.0f32; n];
        for i in 0..n {
            let (face, hand, expr) = (avatar.parts[i] == crate::body::procedural::PART_FACE, avatar.parts[i] == crate::body::procedural::PART_HANDS, expressive.contains(&(i as u32)));
            use_t[i] = (face || hand || expr) as u32;
            if face || expr {
                vw[i] = 50.0;
            }
            if hand || boundary[i] {
                vw[i] = 10.0;
            }
        }
        Ok(Regularizers {
            fine,
            coarse,
            use_template: Buffer::from_slice(dev, "reg.use_template", &use_t)?,
            vertex_weight: Buffer::from_slice(dev, "reg.vertex_weight", &vw)?,
            values: Buffer::from_slice(dev, "reg.values", &[0.0f32; 4])?,
        })
    }
}
