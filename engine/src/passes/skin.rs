//! Skinning on the GPU: canonical means (plus offsets) to posed means through each Gaussian's
//! eight joint influences (`lbs_fwd`), and back to the canonical means and the joint
//! transforms (`lbs_bwd`, `lbs_bwd_transforms`); area-weighted normals of the posed surface
//! (`normals_fwd`) and their backward.
use super::render::GpuGaussians;
use crate::avatar::Avatar;
use crate::body::kinematics::Rigid;
use crate::body::NUM_JOINTS;
use crate::device::{Buffer, Device, Recorder, Texels};
use crate::Result;
use persona_kernels::{ExprBwdPush, ExprFwdPush, LbsBwdPush, LbsBwdSpec, LbsBwdTransformsPush, LbsBwdTransformsSpec, LbsBwdTransformsSumPush, LbsFwdPush, LbsFwdSpec, NormalsBwdFacesPush, NormalsBwdFacesSpec, NormalsBwdVertsPush, NormalsFwdFacesPush, NormalsFwdFacesSpec, NormalsFwdPush};

/// An avatar's skinning data on the GPU, and the posed Gaussians it renders.
pub struct GpuAvatar {
    pub n: u32,
    /// [N,3] canonical means
    pub canonical: Buffer,
    /// [N,3] canonical offsets (the deformation network's output; zero without it)
    pub offsets: Buffer,
    /// [N,8] u32 and f32
    pub joints: Buffer,
    pub weights: Buffer,
    /// [55,12] per-frame joint transforms, written by the host before each frame
    pub transforms: Buffer,
    /// Posed Gaussians (means written by `lbs_fwd`).
    pub posed: GpuGaussians,
    /// [F,3] u32 subdivided triangles and the CSR of each vertex's incident triangles.
    pub faces: Buffer,
    /// [F,4] u32: each face's corners and a pad, one uvec4 texel a face for the normals'
    /// texel kernels.
    pub faces4: Buffer,
    pub faces_count: u32,
    pub adj_offsets: Buffer,
    pub adj_faces: Buffer,
    /// [N,3] world-space unit normals of the posed surface (`normals_fwd`).
    pub normals: Buffer,
    normals_raw: Buffer,
    /// [F] vec4 each face's edge cross product (`normals_fwd_faces`, read by `normals_fwd`).
    face_cross: Buffer,
    /// [3F] u32 each vertex's incident corners (3 f + k), at `adj_offsets`' offsets.
    adj_corners: Buffer,
    /// [3F] vec4 each face's cross-product gradient at its corners (`normals_bwd_faces`).
    v_corner: Buffer,
    /// [ceil(N/1024),55,12] f32: each chunk's part of the transforms' gradient.
    transforms_partial: Buffer,
    /// The expression basis (none when the body model has no expression directions).
    expression: Option<GpuExpression>,
}

/// `ExpressionBasis` on the GPU and the frame's coefficients.
struct GpuExpression {
    /// [E] f32, written inside each recording
    coefficients: Buffer,
    /// [M] u32, [M,3,E] f32
    index: Buffer,
    dirs: Buffer,
    m: u32,
    basis_count: usize,
    /// [chunks, E] f32 `expr_bwd`'s chunk sums
    partial: Buffer,
}

/// Each vertex's incident triangles, in triangle order: (offsets [N+1], faces).
pub fn incident_faces(n: usize, faces: &[u32]) -> (Vec<u32>, Vec<u32>) {
    let mut deg = vec![0u32; n + 1];
    for &v in faces {
        deg[v as usize + 1] += 1;
    }
    for i in 0..n {
        deg[i + 1] += deg[i];
    }
    let mut at = deg.clone();
    let mut adj = vec![0u32; faces.len()];
    for (f, tri) in faces.chunks(3).enumerate() {
        for &v in tri {
            adj[at[v as usize] as usize] = f as u32;
            at[v as usize] += 1;
        }
    }
    (deg, adj)
}

/// Each vertex's incident corners, 3 f + k for corner k of face f, at `incident_faces`'
/// offsets (a face is listed once a corner there too).
pub fn incident_corners(offsets: &[u32], faces: &[u32]) -> Vec<u32> {
    let mut at = offsets.to_vec();
    let mut adj = vec![0u32; faces.len()];
    for (c, &v) in faces.iter().enumerate() {
        adj[at[v as usize] as usize] = c as u32;
        at[v as usize] += 1;
    }
    adj
}

impl GpuAvatar {
    pub fn upload(dev: &Device, a: &Avatar) -> Result<GpuAvatar> {
        let n = a.n;
        let sigmas: Vec<f32> = a.log_scales.iter().map(|s| s.exp()).collect();
        let (offsets, adj) = incident_faces(n, &a.faces);
        let faces_count = (a.faces.len() / 3) as u32;
        let ex = &a.expression;
        let expression = if ex.index.is_empty() || ex.count == 0 {
            None
        } else {
            Some(GpuExpression {
                coefficients: Buffer::new(dev, "expression", ex.count as u64 * 4)?,
                index: Buffer::from_slice(dev, "expression_index", &ex.index)?,
                dirs: Buffer::from_slice(dev, "expression_dirs", &ex.dirs)?,
                m: ex.index.len() as u32,
                basis_count: ex.count,
                partial: Buffer::new(dev, "expression_partial", (ex.index.len().div_ceil(persona_kernels::consts::expr_bwd::CHUNK as usize) * ex.count).max(1) as u64 * 4)?,
            })
        };
        Ok(GpuAvatar {
            expression,
            faces: Buffer::from_slice(dev, "faces", &a.faces)?,
            faces4: Buffer::from_slice(dev, "faces4", &a.faces.chunks(3).flat_map(|t| [t[0], t[1], t[2], 0]).collect::<Vec<u32>>())?,
            faces_count,
            adj_offsets: Buffer::from_slice(dev, "adj_offsets", &offsets)?,
            adj_faces: Buffer::from_slice(dev, "adj_faces", &adj)?,
            normals: Buffer::new(dev, "normals", n as u64 * 12)?,
            normals_raw: Buffer::new(dev, "normals_raw", n as u64 * 12)?,
            face_cross: Buffer::new(dev, "face_cross", faces_count as u64 * 16)?,
            adj_corners: Buffer::from_slice(dev, "adj_corners", &incident_corners(&offsets, &a.faces))?,
            v_corner: Buffer::new(dev, "v_corner", faces_count as u64 * 48)?,
            transforms_partial: Buffer::new(dev, "transforms_partial", transform_chunks(n as u32) as u64 * NUM_JOINTS as u64 * 48)?,
            n: n as u32,
            canonical: Buffer::from_slice(dev, "canonical_means", &a.canonical_means)?,
            offsets: Buffer::from_slice(dev, "canonical_offsets", &vec![0.0f32; 3 * n])?,
            joints: Buffer::from_slice(dev, "skin_joints", &a.skin_joints)?,
            weights: Buffer::from_slice(dev, "skin_weights", &a.skin_weights)?,
            transforms: Buffer::new(dev, "joint_transforms", (NUM_JOINTS * 12 * 4) as u64)?,
            posed: GpuGaussians {
                n: n as u32,
                channels: 3,
                means: Buffer::new(dev, "posed_means", n as u64 * 12)?,
                sigmas: Buffer::from_slice(dev, "sigmas", &sigmas)?,
                opacities: Buffer::from_slice(dev, "opacities", &vec![1.0f32; n])?,
                features: Buffer::from_slice(dev, "colors", &a.colors)?,
            },
        })
    }

    /// Writes the frame's joint transforms (host to GPU before recording; no readback).
    pub fn set_transforms(&self, dev: &Device, t: &[Rigid]) -> Result<()> {
        self.transforms.write(dev, 0, bytemuck::cast_slice(&flat_3x4(t)))
    }

    /// Records the upload of the frame's joint transforms into the command stream.
    pub fn record_transforms(&self, rec: &mut Recorder, t: &[Rigid]) {
        rec.update(&self.transforms, 0, bytemuck::cast_slice(&flat_3x4(t)));
    }

    /// Whether the avatar's body model has expression directions (`record_expression` then
    /// moves Gaussians).
    pub fn has_expression(&self) -> bool {
        self.expression.is_some()
    }

    /// Records `expr_fwd`: the frame's expression `coefficients` (checked against the basis;
    /// empty: neutral) added into the canonical offsets `offsets` [N,3]. Nothing for an avatar
    /// without an expression basis (then non-zero coefficients are an error).
    pub fn record_expression(&self, rec: &mut Recorder, basis: &crate::avatar::ExpressionBasis, offsets: &Buffer, coefficients: &[f64]) -> Result<()> {
        let c = basis.coefficients(coefficients)?;
        let Some(ex) = &self.expression else { return Ok(()) };
        debug_assert_eq!(ex.basis_count, c.len());
        rec.stage("expr_fwd");
        let c32: Vec<f32> = c.iter().map(|&x| x as f32).collect();
        rec.update(&ex.coefficients, 0, bytemuck::cast_slice(&c32));
        let push = ExprFwdPush { expr: ex.coefficients.gpu(), index: ex.index.gpu(), dirs: ex.dirs.gpu(), offsets: offsets.gpu(), m: ex.m, e: c.len() as u32 };
        rec.dispatch(&push, ex.m as u64)
    }

    /// Expression coefficients the avatar's body model shows (0 without expression directions).
    pub fn expression_count(&self) -> usize {
        self.expression.as_ref().map_or(0, |e| e.basis_count)
    }

    /// Records `expr_bwd`: the expression coefficients' gradient [E] into `grad` from the
    /// canonical offsets' gradient `v_offsets` [N,3] (a fixed-order sum; nothing without
    /// expression directions).
    pub fn record_expression_bwd(&self, rec: &mut Recorder, v_offsets: &Buffer, grad: &Buffer) -> Result<()> {
        let Some(ex) = &self.expression else { return Ok(()) };
        rec.stage("expr_bwd");
        let e = ex.basis_count as u32;
        let chunks = ex.m.div_ceil(persona_kernels::consts::expr_bwd::CHUNK);
        for pass in 0..2u32 {
            let push = ExprBwdPush { index: ex.index.gpu(), dirs: ex.dirs.gpu(), v_offsets: v_offsets.gpu(), partial: ex.partial.gpu(), grad: grad.gpu(), m: ex.m, e, pass, _pad: 0 };
            rec.dispatch(&push, if pass == 0 { chunks as u64 * e as u64 } else { e as u64 })?;
        }
        Ok(())
    }

    /// Records `lbs_fwd`: canonical means + offsets to `posed.means`.
    pub fn record_skin(&self, rec: &mut Recorder) -> Result<()> {
        rec.stage("lbs_fwd");
        self.record_skin_of(rec, Some(&self.offsets), &self.posed.means, self.n)
    }

    /// `lbs_fwd` of the first `n` canonical means plus `offsets` (none: the bare mesh) into
    /// `posed` [n,3] (the refined render's means, the body mesh posed without offsets).
    pub fn record_skin_of(&self, rec: &mut Recorder, offsets: Option<&Buffer>, posed: &Buffer, n: u32) -> Result<()> {
        let push = LbsFwdPush {
            means: self.canonical.gpu(),
            offsets: offsets.map(|o| o.gpu()).unwrap_or_default(),
            joints: self.joints.gpu(),
            weights: self.weights.gpu(),
            transforms: self.transforms.gpu(),
            posed: posed.gpu(),
            n,
            _pad: 0,
        };
        // Without offsets the kernel reads none; the means stand in for the binding.
        // The [N,3] arrays as vec3 texels where the device has them.
        let (means, offs) = (Texels::features(&self.canonical, 3), Texels::features(offsets.unwrap_or(&self.canonical), 3));
        let spec = LbsFwdSpec { vec3: means.floats_per_texel() == 3 };
        let texels = [means, offs, Texels::uvec4s(&self.joints), Texels::vec4s(&self.weights), Texels::vec4s(&self.transforms)];
        rec.dispatch_lane_texels_spec(&persona_kernels::LBS_FWD_TEXELS, &push, &spec, &texels, n as u64)
    }

    /// Records `normals_fwd` on the posed means.
    pub fn record_normals(&self, rec: &mut Recorder) -> Result<()> {
        self.record_normals_of(rec, &self.posed.means, &self.normals, &self.normals_raw)
    }

    /// `record_normals` of other positions of the same mesh (the refined render's posed
    /// means): unit normals and the raw sums [N,3] into `normals` and `raw`.
    pub fn record_normals_of(&self, rec: &mut Recorder, positions: &Buffer, normals: &Buffer, raw: &Buffer) -> Result<()> {
        rec.stage("normals_fwd");
        // Each face's cross product once, then each vertex's sum over its incident faces: one
        // vec4 fetch an incident face where the vertex pass fetched the face's corners and
        // their positions (18 position fetches a vertex).
        let faces = NormalsFwdFacesPush { positions: positions.gpu(), faces: self.faces.gpu(), face_cross: self.face_cross.gpu(), faces_count: self.faces_count, _pad: 0 };
        // The positions, [N,3], as three-channel features are: a vec3 texel each where the
        // device has them. Then the texel variant pays on Mesa 25.0.7 as well (`vec4_texels`).
        let pos = Texels::features(positions, 3);
        let spec = NormalsFwdFacesSpec { pos_texel: pos.floats_per_texel() };
        let wide = spec.pos_texel == 3;
        rec.dispatch_vec4_texels_spec(&persona_kernels::NORMALS_FWD_FACES_TEXELS, &faces, &spec, &[pos, Texels::uvec4s(&self.faces4)], wide, self.faces_count as u64)?;
        let push = NormalsFwdPush {
            face_cross: self.face_cross.gpu(),
            adj_offsets: self.adj_offsets.gpu(),
            adj_faces: self.adj_faces.gpu(),
            normals: normals.gpu(),
            raw: raw.gpu(),
            n: self.n,
            _pad: 0,
        };
        let texels = [Texels::vec4s(&self.face_cross), Texels::u32s(&self.adj_offsets), Texels::u32s(&self.adj_faces)];
        // Texels on Mesa 25.0.7 too, though half of the fetches are u32s: the vertex pass took
        // 4.1-6.9 ms on storage against 3.3-4.7 as texels (`bench frame`, five pairs).
        rec.dispatch_vec4_texels_spec(&persona_kernels::NORMALS_FWD_TEXELS, &push, &Default::default(), &texels, true, self.n as u64)
    }

    /// Records the normals' backward: `v_normals` [N,3] added into `v_posed` [N,3].
    pub fn record_normals_bwd(&self, rec: &mut Recorder, v_normals: &Buffer, v_posed: &Buffer) -> Result<()> {
        self.record_normals_bwd_of(rec, &self.posed.means, &self.normals_raw, v_normals, v_posed)
    }

    /// `record_normals_bwd` for `record_normals_of`'s positions and raw sums.
    pub fn record_normals_bwd_of(&self, rec: &mut Recorder, positions: &Buffer, raw: &Buffer, v_normals: &Buffer, v_posed: &Buffer) -> Result<()> {
        rec.stage("normals_bwd");
        let push = NormalsBwdFacesPush {
            v_normals: v_normals.gpu(),
            raw: raw.gpu(),
            positions: positions.gpu(),
            faces: self.faces.gpu(),
            v_corner: self.v_corner.gpu(),
            faces_count: self.faces_count,
            _pad: 0,
        };
        let buffers = [v_normals, raw, positions, &self.faces4];
        // The [N,3] arrays as vec3 texels where the device has them, else floats
        // (`Texels::features` asks the device: all or none).
        let [gn, rw, ps] = [v_normals, raw, positions].map(|b| Texels::features(b, 3));
        let vec3 = gn.floats_per_texel() == 3;
        // The faces' texel variant on Mesa 25.0.7 too where the views are vec3s: with the
        // positions it fetches nine vec3s a face, and took 0.61-0.95 of the storage kernel's
        // time there (median 0.78, five pairs; 0.62-1.25 when it read six and no positions).
        if rec.vec4_texels(&buffers, vec3) {
            let t = [gn, rw, ps, Texels::uvec4s(&self.faces4)];
            rec.dispatch_texels(&persona_kernels::NORMALS_BWD_FACES_TEXELS, &push, &NormalsBwdFacesSpec { vec3 }, &t, self.faces_count as u64)?;
        } else {
            rec.dispatch(&push, self.faces_count as u64)?;
        }
        let push = NormalsBwdVertsPush {
            adj_offsets: self.adj_offsets.gpu(),
            adj_corners: self.adj_corners.gpu(),
            v_corner: self.v_corner.gpu(),
            v_positions: v_posed.gpu(),
            n: self.n,
            _pad: 0,
        };
        // Texels on Mesa 25.0.7 too, as `normals_fwd`'s vertex pass: 5.1-7.9 ms in the avatar
        // step against 7.5-12.0 on storage (four pairs).
        let t = [Texels::u32s(&self.adj_offsets), Texels::u32s(&self.adj_corners), Texels::vec4s(&self.v_corner)];
        rec.dispatch_vec4_texels_spec(&persona_kernels::NORMALS_BWD_VERTS_TEXELS, &push, &Default::default(), &t, true, self.n as u64)
    }

    /// Records the backward: `v_posed` [N,3] to `v_means` [N,3] (canonical means and offsets)
    /// and `v_transforms` [55,12].
    pub fn record_skin_bwd(&self, rec: &mut Recorder, v_posed: &Buffer, v_means: &Buffer, v_transforms: &Buffer) -> Result<()> {
        rec.stage("lbs_bwd");
        self.record_means_bwd(rec, v_posed, v_means, self.n)?;
        self.record_transforms_bwd(rec, v_posed, &self.offsets, v_transforms)
    }

    /// `lbs_bwd` alone: the first `n` Gaussians' posed-mean gradient `v_posed` [n,3] back to
    /// their canonical means (and offsets) into `v_means` [n,3].
    pub fn record_means_bwd(&self, rec: &mut Recorder, v_posed: &Buffer, v_means: &Buffer, n: u32) -> Result<()> {
        let push = LbsBwdPush { v_posed: v_posed.gpu(), joints: self.joints.gpu(), weights: self.weights.gpu(), transforms: self.transforms.gpu(), v_means: v_means.gpu(), n, _pad: 0 };
        let grads = Texels::features(v_posed, 3);
        let spec = LbsBwdSpec { vec3: grads.floats_per_texel() == 3 };
        let texels = [grads, Texels::uvec4s(&self.joints), Texels::vec4s(&self.weights), Texels::vec4s(&self.transforms)];
        rec.dispatch_lane_texels_spec(&persona_kernels::LBS_BWD_TEXELS, &push, &spec, &texels, n as u64)
    }

    /// Records `lbs_bwd_transforms` alone: `v_posed` [N,3] of Gaussians skinned from the
    /// canonical means plus `offsets` to the joint transforms' gradient `v_transforms` [55,12]
    /// (overwritten), which `body::pose` carries to the pose.
    pub fn record_transforms_bwd(&self, rec: &mut Recorder, v_posed: &Buffer, offsets: &Buffer, v_transforms: &Buffer) -> Result<()> {
        rec.stage("lbs_bwd_transforms");
        let push = LbsBwdTransformsPush {
            v_posed: v_posed.gpu(),
            means: self.canonical.gpu(),
            offsets: offsets.gpu(),
            joints: self.joints.gpu(),
            weights: self.weights.gpu(),
            partial: self.transforms_partial.gpu(),
            n: self.n,
            _pad: 0,
        };
        // The [N,3] arrays as vec3 texels where the device has them (all or none): a third of
        // the walk's fetches (the texel variant 0.74-0.97 of its time on Mesa 22.3.6, five
        // pairs). Then every fetch reads several floats, and the texel variant pays on Mesa
        // 25.0.7 too (`vec4_texels`: 0.73 of the storage kernel's time, the median of nine
        // pairs).
        let [g, x, o] = [v_posed, &self.canonical, offsets].map(|b| Texels::features(b, 3));
        let vec3 = g.floats_per_texel() == 3;
        let texels = [g, x, o, Texels::uvec4s(&self.joints), Texels::vec4s(&self.weights)];
        rec.dispatch_vec4_texels_spec(&persona_kernels::LBS_BWD_TRANSFORMS_TEXELS, &push, &LbsBwdTransformsSpec { vec3 }, &texels, vec3, self.n.max(1) as u64)?;
        let sum = LbsBwdTransformsSumPush { partial: self.transforms_partial.gpu(), v_transforms: v_transforms.gpu(), chunks: transform_chunks(self.n), _pad: 0 };
        rec.dispatch(&sum, NUM_JOINTS)
    }
}

/// Chunks of `lbs_bwd_transforms` (its ITEMS_PER_GROUP Gaussians each) for `n` Gaussians.
fn transform_chunks(n: u32) -> u32 {
    n.max(1).div_ceil(persona_kernels::LBS_BWD_TRANSFORMS.items_per_group[0])
}

/// [J,12] row-major [R | t] of each joint, as `lbs_fwd` reads them.
fn flat_3x4(t: &[Rigid]) -> Vec<f32> {
    t.iter().flat_map(|r| r.to_3x4()).collect()
}
