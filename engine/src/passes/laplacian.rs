//! The release's Laplacian regularisers on the GPU (`laplacian_reg`, `laplacian_reg_bwd`): a
//! mesh's neighbour lists (at most 10 per vertex, weights -1/n) and their transpose, so the
//! backward gathers instead of scattering; one call records a term's value (a mean into a
//! slot of the caller's values) and adds its weighted gradient into the source's gradient.
use super::loss::record_sum;
use crate::device::{Buffer, Device, Recorder, Texels};
use crate::Result;
use persona_kernels::cpu::laplacian::{neighbors, MAX_NEIGHBORS};
use persona_kernels::{LaplacianRegBwdPush, LaplacianRegBwdSpec, LaplacianRegPush, LaplacianRegSpec};

/// A mesh's neighbour lists on the GPU, with scratch for terms of up to three channels.
pub struct MeshLaplacian {
    pub n: u32,
    /// The neighbour lists [N,10] and the transposed ones [E] (each entry's row, at
    /// `t_offsets`) as (index, weight's f32 bits) u32 pairs: the texel variants fetch an entry
    /// as one uvec2.
    pairs: Buffer,
    t_offsets: Buffer,
    t_pairs: Buffer,
    res: Buffer,
    terms: Buffer,
    partial: Buffer,
}

/// A strided view of per-vertex values: `buf` [N,stride], channels from `offset`.
#[derive(Clone, Copy)]
pub struct Strided<'a> {
    pub buf: &'a Buffer,
    pub stride: u32,
    pub offset: u32,
}

/// One regulariser term: r = lap(a + b) + base, mean of r^2 vertex_weight over [N,channels],
/// times `weight` in the gradient. `base` [N,channels] is a term's constant part: against a
/// template, `template_base`.
pub struct LapTerm<'a> {
    pub a: Strided<'a>,
    pub b: Option<&'a Buffer>,
    pub base: Option<&'a Buffer>,
    pub vertex_weight: Option<&'a Buffer>,
    pub channels: u32,
    pub weight: f32,
    /// Where the gradient is added (same layout as `a`).
    pub grad: Strided<'a>,
}

impl MeshLaplacian {
    /// The lists of a mesh of `n` vertices with triangles `faces` (`neighbors`' order).
    pub fn from_faces(dev: &Device, n: usize, faces: &[u32]) -> Result<MeshLaplacian> {
        let (idx, w) = neighbors(n, faces);
        Self::new(dev, &idx, &w)
    }

    /// From given lists `idx` [N,10] and weights `w` [N,10].
    pub fn new(dev: &Device, idx: &[u32], w: &[f64]) -> Result<MeshLaplacian> {
        let n = idx.len() / MAX_NEIGHBORS;
        // The transpose: for each u, the (v, w[v,k]) with idx[v,k] = u and w[v,k] != 0.
        let mut count = vec![0u32; n + 1];
        for (e, &u) in idx.iter().enumerate() {
            if w[e] != 0.0 {
                count[u as usize + 1] += 1;
            }
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let mut at = count.clone();
        let total = count[n] as usize;
        let mut t_pairs = vec![0u32; 2 * total.max(1)];
        for (e, &u) in idx.iter().enumerate() {
            if w[e] != 0.0 {
                let slot = at[u as usize] as usize;
                t_pairs[2 * slot] = (e / MAX_NEIGHBORS) as u32;
                t_pairs[2 * slot + 1] = (w[e] as f32).to_bits();
                at[u as usize] += 1;
            }
        }
        let pairs: Vec<u32> = idx.iter().zip(w).flat_map(|(&i, &w)| [i, (w as f32).to_bits()]).collect();
        let px = (n * 3) as u64;
        Ok(MeshLaplacian {
            n: n as u32,
            pairs: Buffer::from_slice(dev, "lap.pairs", &pairs)?,
            t_offsets: Buffer::from_slice(dev, "lap.t_offsets", &count)?,
            t_pairs: Buffer::from_slice(dev, "lap.t_pairs", &t_pairs)?,
            res: Buffer::new(dev, "lap.res", px * 4)?,
            terms: Buffer::new(dev, "lap.terms", px * 4)?,
            partial: Buffer::new(dev, "lap.partial", 2 * (px.div_ceil(4096) * 4).next_multiple_of(16))?,
        })
    }

    /// Records `term`: its value into `values` at byte `slot`, its gradient added to `term.grad`.
    pub fn record(&self, rec: &mut Recorder, term: &LapTerm, values: &Buffer, slot: u64) -> Result<()> {
        let (n, c) = (self.n, term.channels);
        if !(1..=3).contains(&c) {
            return Err(crate::Error::Invalid(format!("a Laplacian term of {c} channels; 1 to 3")));
        }
        rec.stage("laplacian_reg");
        let push = LaplacianRegPush {
            a: term.a.buf.gpu(),
            b: term.b.map_or(Default::default(), |b| b.gpu()),
            base: term.base.map_or(Default::default(), |b| b.gpu()),
            vertex_weight: term.vertex_weight.map_or(Default::default(), |b| b.gpu()),
            nbr: self.pairs.gpu(),
            res: self.res.gpu(),
            terms: self.terms.gpu(),
            n,
            c,
            a_stride: term.a.stride,
            a_offset: term.a.offset,
        };
        // One invocation per vertex, all of its channels (laplacian_reg.comp). In the texel
        // layout an absent input's binding holds `a`'s buffer (the kernel never reads it).
        let items = n as u64;
        let a = term.a.buf;
        let (b, base, vw) = (term.b.unwrap_or(a), term.base.unwrap_or(a), term.vertex_weight.unwrap_or(a));
        let buffers = [a, b, base, vw, &self.pairs, &self.res, &self.t_offsets, &self.t_pairs];
        // Three channels as one texel where the layouts allow: `a` as vec4s when its stride
        // and offset are multiples of four, as vec3s when it is [N,3]; `b`, the constant part
        // and the residual ([N,3]) as vec3s, where the device has them.
        let vec3 = c == 3 && rec.device().info().texel_vec3;
        let (a_t, a_texel) = if c == 3 && term.a.stride % 4 == 0 && term.a.offset % 4 == 0 {
            (Texels::vec4s(a), 4)
        } else if vec3 && term.a.stride == 3 && term.a.offset == 0 {
            (Texels::features(a, 3), 3)
        } else {
            (Texels::floats(a), 1)
        };
        // With three channels a texel (and the neighbours' pairs a uvec2) the texel variants pay
        // on Mesa 25.0.7 as well (`vec4_texels`): by the median of nine pairs (the avatar
        // step) the forward 0.72 of the storage kernel's time there, the backward 0.81; a
        // channel a texel (the log-scales' terms) keeps storage there.
        if rec.vec4_texels(&buffers, vec3 && a_texel > 1) {
            let t = [a_t, three(b, vec3), three(base, vec3), Texels::floats(vw), Texels::uvec2s(&self.pairs)];
            rec.dispatch_texels(&persona_kernels::LAPLACIAN_REG_TEXELS, &push, &LaplacianRegSpec { a_texel, vec3 }, &t, items)?;
        } else {
            rec.dispatch(&push, items)?;
        }
        record_sum(rec, &self.terms, n, 1.0 / (n * c) as f32, &self.partial, values, slot)?;
        let push = LaplacianRegBwdPush {
            res: self.res.gpu(),
            vertex_weight: term.vertex_weight.map_or(Default::default(), |b| b.gpu()),
            t_offsets: self.t_offsets.gpu(),
            t_pairs: self.t_pairs.gpu(),
            v_out: term.grad.buf.gpu(),
            n,
            c,
            out_stride: term.grad.stride,
            out_offset: term.grad.offset,
            scale: 2.0 * term.weight / (n * c) as f32,
            _pad: 0,
        };
        if rec.vec4_texels(&buffers, vec3) {
            let t = [three(&self.res, vec3), Texels::floats(vw), Texels::u32s(&self.t_offsets), Texels::uvec2s(&self.t_pairs)];
            return rec.dispatch_texels(&persona_kernels::LAPLACIAN_REG_BWD_TEXELS, &push, &LaplacianRegBwdSpec { vec3 }, &t, items);
        }
        rec.dispatch(&push, items)
    }
}

/// The constant part of a term against a template (`cpu::laplacian::template_base`, in f64):
/// for x = `template` [N,channels] plus learnt offsets, the term of the offsets alone with this
/// base gives the release's r = lap(x) - lap(template) where `use_template`, else lap(x).
pub fn template_base(dev: &Device, idx: &[u32], w: &[f64], template: &[f32], channels: usize, use_template: &[bool]) -> Result<Buffer> {
    let t: Vec<f64> = template.iter().map(|&x| x as f64).collect();
    let base = persona_kernels::cpu::laplacian::template_base(&t, channels, idx, w, use_template);
    Buffer::from_slice(dev, "lap.template_base", &base.iter().map(|&x| x as f32).collect::<Vec<_>>())
}

/// `buf` ([N,3]) as vec3 texels where `vec3`, else as floats.
fn three(buf: &Buffer, vec3: bool) -> Texels<'_> {
    if vec3 { Texels::features(buf, 3) } else { Texels::floats(buf) }
}
