//! The release's skinning rule, an option beside the paper's 16 nearest template vertices
//! (`skin.rs`): a weight field on a grid over the template in the canonical star pose, the
//! model's weights on the voxels near the surface, diffused into the rest of the box, and
//! sampled by each body Gaussian at its mean and at one and two scales along each axis.
//!
//! The build follows the release's `make_skinning_weight.py`: a box 30% larger than the
//! template on each side, `res` points per axis (the box's ends included); voxels within 2 cm of
//! a template vertex take that (nearest) vertex's weights and stay fixed; every joint but the
//! fingers' is diffused by 100 steps of `v += 0.1 * laplacian(v)` (a 7-point stencil, the box's
//! edge replicated); then weights are clamped at zero and divided by their sum per voxel. The
//! release builds it from the neutral SMPL-X body; here it is the subject's shaped template, the
//! one the 16-nearest rule reads. Each voxel keeps its 16 strongest joints, so the 128^3 field
//! takes 168 MB instead of 460; what the rest hold is below 2e-4 of a voxel's weight near the
//! surface on a 40^3 grid of the procedural body (finer grids mix fewer joints per voxel), and a
//! Gaussian keeps only its `INFLUENCES` = 8 strongest in the end.
use super::skin::{strongest, Influences};
use crate::body::pose::FIRST_HAND_JOINT;
use crate::body::NUM_JOINTS;

/// The release's grid: 128 points per axis.
pub const FIELD_RES: u32 = 128;
/// Most grid points per axis (256^3 voxels of 16 slots: 1.3 GB).
pub const MAX_FIELD_RES: u32 = 256;
/// Joints kept per voxel.
pub const SLOTS: usize = 16;
/// Voxels nearer a template vertex than this take its weights (m).
const PROXIMITY: f64 = 0.02;
/// The box's margin on each side, as a fraction of the template's extent.
const EXPANSION: f64 = 0.3;
const ITERATIONS: usize = 100;
const RATE: f32 = 0.1;

/// The release's sample points around a Gaussian's mean, in units of its scale, and their
/// weights (the Gaussian's density at one and two sigma, rounded as the release rounds them).
const OFFSETS: [([f64; 3], f64); 13] = [
    ([0.0, 0.0, 0.0], 1.0),
    ([1.0, 0.0, 0.0], 0.5),
    ([-1.0, 0.0, 0.0], 0.5),
    ([0.0, 1.0, 0.0], 0.5),
    ([0.0, -1.0, 0.0], 0.5),
    ([0.0, 0.0, 1.0], 0.5),
    ([0.0, 0.0, -1.0], 0.5),
    ([2.0, 0.0, 0.0], 0.3),
    ([-2.0, 0.0, 0.0], 0.3),
    ([0.0, 2.0, 0.0], 0.3),
    ([0.0, -2.0, 0.0], 0.3),
    ([0.0, 0.0, 2.0], 0.3),
    ([0.0, 0.0, -2.0], 0.3),
];

/// A diffused skinning-weight field: `res`^3 voxels, x fastest, each with `SLOTS` (joint,
/// weight) pairs, strongest first (weight 0: an empty slot).
#[derive(Debug)]
pub struct SkinField {
    pub res: usize,
    /// The box's first and last grid points per axis (canonical space, m).
    pub lo: [f64; 3],
    pub hi: [f64; 3],
    /// [res^3, SLOTS]
    pub joints: Vec<u8>,
    pub weights: Vec<f32>,
}

impl SkinField {
    /// The field of a template: `vertices` [V,3] in the star pose, `weights` [V, NUM_JOINTS].
    pub fn build(vertices: &[f64], weights: &[f64], res: usize) -> crate::Result<SkinField> {
        if !(2..=MAX_FIELD_RES as usize).contains(&res) {
            return Err(crate::Error::Invalid(format!("a skinning field of {res} points per axis; expected 2 to {MAX_FIELD_RES}")));
        }
        let nv = vertices.len() / 3;
        if nv == 0 || weights.len() != nv * NUM_JOINTS {
            return Err(crate::Error::Invalid(format!("a skinning field needs a template with weights ({nv} vertices, {} weights)", weights.len())));
        }
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for v in vertices.chunks(3) {
            for a in 0..3 {
                lo[a] = lo[a].min(v[a]);
                hi[a] = hi[a].max(v[a]);
            }
        }
        for a in 0..3 {
            let m = EXPANSION * (hi[a] - lo[a]);
            lo[a] -= m;
            hi[a] += m;
        }
        let field = SkinField { res, lo, hi, joints: vec![0; res * res * res * SLOTS], weights: vec![0.0; res * res * res * SLOTS] };
        let surface = field.surface(vertices);
        Ok(field.diffuse(&surface, weights))
    }

    /// The box's grid point `i` along axis `a`.
    fn point(&self, a: usize, i: usize) -> f64 {
        self.lo[a] + (self.hi[a] - self.lo[a]) * i as f64 / (self.res - 1) as f64
    }

    /// The voxels nearer a vertex than `PROXIMITY`, each with its nearest vertex (the lower
    /// index on a tie), in voxel order.
    fn surface(&self, vertices: &[f64]) -> Vec<(u32, u32)> {
        let r = self.res;
        let mut best: std::collections::HashMap<u32, (f64, u32)> = std::collections::HashMap::new();
        for (vi, v) in vertices.chunks(3).enumerate() {
            // The grid points within PROXIMITY of the vertex along each axis.
            let span = |a: usize| {
                let step = (self.hi[a] - self.lo[a]) / (r - 1) as f64;
                let first = ((v[a] - PROXIMITY - self.lo[a]) / step).ceil().max(0.0) as usize;
                let last = (((v[a] + PROXIMITY - self.lo[a]) / step).floor().max(-1.0) as i64).min(r as i64 - 1);
                first as i64..=last
            };
            for z in span(2) {
                for y in span(1) {
                    for x in span(0) {
                        let (x, y, z) = (x as usize, y as usize, z as usize);
                        let d = (self.point(0, x) - v[0]).powi(2) + (self.point(1, y) - v[1]).powi(2) + (self.point(2, z) - v[2]).powi(2);
                        if d < PROXIMITY * PROXIMITY {
                            let e = best.entry(((z * r + y) * r + x) as u32).or_insert((f64::INFINITY, 0));
                            if d < e.0 {
                                *e = (d, vi as u32);
                            }
                        }
                    }
                }
            }
        }
        let mut s: Vec<(u32, u32)> = best.into_iter().map(|(k, (_, v))| (k, v)).collect();
        s.sort_unstable();
        s
    }

    /// Diffuses each joint's surface values into the box (a batch of joints at a time, one per
    /// thread), then keeps each voxel's strongest joints, divided by the voxel's sum over all
    /// joints. Joints are merged in order, so the field is the same on any number of threads.
    fn diffuse(mut self, surface: &[(u32, u32)], weights: &[f64]) -> SkinField {
        let (res, cells) = (self.res, self.res * self.res * self.res);
        let threads = std::thread::available_parallelism().map_or(1, |t| t.get()).min(8);
        let mut sum = vec![0f32; cells];
        for batch in (0..NUM_JOINTS).collect::<Vec<_>>().chunks(threads) {
            let grids: Vec<Option<Vec<f32>>> = std::thread::scope(|s| {
                let hs: Vec<_> = batch.iter().map(|&j| s.spawn(move || joint_grid(surface, weights, j, res))).collect();
                hs.into_iter().map(|h| h.join().expect("a skinning-field thread panicked")).collect()
            });
            for (&j, grid) in batch.iter().zip(grids) {
                let Some(grid) = grid else { continue };
                for (c, &v) in grid.iter().enumerate() {
                    let v = v.max(0.0);
                    if v > 0.0 {
                        sum[c] += v;
                        insert(&mut self.joints[c * SLOTS..(c + 1) * SLOTS], &mut self.weights[c * SLOTS..(c + 1) * SLOTS], j as u8, v);
                    }
                }
            }
        }
        for (c, &t) in sum.iter().enumerate() {
            self.weights[c * SLOTS..(c + 1) * SLOTS].iter_mut().for_each(|w| *w /= t + 1e-8);
        }
        self
    }

    /// Adds `weight` times the field's trilinear value at `p` (the grid points' values, zero
    /// outside the box, as `grid_sample` with `align_corners` reads it) to `row` [NUM_JOINTS].
    pub fn accumulate(&self, p: [f64; 3], weight: f64, row: &mut [f64]) {
        let r = self.res;
        let mut base = [0i64; 3];
        let mut frac = [0f64; 3];
        for a in 0..3 {
            let u = (p[a] - self.lo[a]) / (self.hi[a] - self.lo[a]) * (r - 1) as f64;
            if !u.is_finite() {
                return;
            }
            base[a] = u.floor() as i64;
            frac[a] = u - u.floor();
        }
        for corner in 0..8 {
            let mut w = weight;
            let mut idx = [0usize; 3];
            let mut inside = true;
            for a in 0..3 {
                let up = (corner >> a) & 1 == 1;
                let i = base[a] + up as i64;
                inside &= (0..r as i64).contains(&i);
                idx[a] = i.max(0) as usize;
                w *= if up { frac[a] } else { 1.0 - frac[a] };
            }
            if !inside || w == 0.0 {
                continue;
            }
            let c = (idx[2] * r + idx[1]) * r + idx[0];
            for k in 0..SLOTS {
                let v = self.weights[c * SLOTS + k];
                if v > 0.0 {
                    row[self.joints[c * SLOTS + k] as usize] += w * v as f64;
                }
            }
        }
    }

    /// One Gaussian's skinning at canonical mean `p` with scale `scale` (m): the release's
    /// 13 weighted samples, clamped and normalised, its strongest joints. None where the field
    /// is zero at every sample (outside the box).
    pub fn influences(&self, p: [f64; 3], scale: f64, parents: &[i32]) -> Option<Influences> {
        let mut row = vec![0.0; NUM_JOINTS];
        for (o, w) in OFFSETS {
            self.accumulate([p[0] + o[0] * scale, p[1] + o[1] * scale, p[2] + o[2] * scale], w, &mut row);
        }
        let total: f64 = row.iter().map(|v| v.max(0.0)).sum();
        (total > 0.0).then(|| strongest(&row.iter().map(|v| v.max(0.0) / total).collect::<Vec<f64>>(), parents))
    }
}

/// Joint `j`'s values on the grid: the surface voxels' nearest-vertex weights, diffused unless
/// `j` is a finger joint (the release leaves those on the surface). None where the joint has no
/// weight on the surface (it is zero everywhere).
fn joint_grid(surface: &[(u32, u32)], weights: &[f64], j: usize, res: usize) -> Option<Vec<f32>> {
    // Every surface voxel stays fixed, those where the joint's weight is zero too.
    let fixed: Vec<(u32, f32)> = surface.iter().map(|&(c, v)| (c, weights[v as usize * NUM_JOINTS + j] as f32)).collect();
    if fixed.iter().all(|x| x.1 == 0.0) {
        return None;
    }
    let mut grid = vec![0f32; res * res * res];
    for &(c, w) in &fixed {
        grid[c as usize] = w;
    }
    if !(FIRST_HAND_JOINT..NUM_JOINTS).contains(&j) {
        let mut out = vec![0f32; grid.len()];
        for _ in 0..ITERATIONS {
            diffusion_step(&grid, &mut out, res);
            for &(c, w) in &fixed {
                out[c as usize] = w;
            }
            std::mem::swap(&mut grid, &mut out);
        }
    }
    Some(grid)
}

/// `out = v + RATE * laplacian(v)` on a `res`^3 grid (x fastest), the edges replicated.
fn diffusion_step(v: &[f32], out: &mut [f32], res: usize) {
    let r = res;
    for z in 0..r {
        for y in 0..r {
            let row = |yy: usize, zz: usize| &v[(zz * r + yy) * r..(zz * r + yy) * r + r];
            let (c, ym, yp) = (row(y, z), row(y.saturating_sub(1), z), row((y + 1).min(r - 1), z));
            let (zm, zp) = (row(y, z.saturating_sub(1)), row(y, (z + 1).min(r - 1)));
            let o = &mut out[(z * r + y) * r..(z * r + y) * r + r];
            for x in 0..r {
                let (xm, xp) = (c[x.saturating_sub(1)], c[(x + 1).min(r - 1)]);
                o[x] = c[x] + RATE * (xm + xp + ym[x] + yp[x] + zm[x] + zp[x] - 6.0 * c[x]);
            }
        }
    }
}

/// Puts (joint, v) into a voxel's slots (strongest first) if it beats the weakest.
fn insert(js: &mut [u8], ws: &mut [f32], j: u8, v: f32) {
    let mut k = SLOTS;
    while k > 0 && ws[k - 1] < v {
        k -= 1;
    }
    if k == SLOTS {
        return;
    }
    for m in (k + 1..SLOTS).rev() {
        ws[m] = ws[m - 1];
        js[m] = js[m - 1];
    }
    ws[k] = v;
    js[k] = j;
}
