//! Skinning weights that follow the means (the paper: each body Gaussian takes the average of
//! the weights of its 16 nearest template vertices, recomputed as the means move; hands and
//! face keep the model's own). The build and `Avatar::reskin` share one rule, so an avatar
//! whose mean offsets are zero keeps its built weights bit for bit.
use super::knn::Grid;
use crate::body::kinematics::blend;
use super::skin_field::SkinField;
use super::{body_ancestor, Avatar, INFLUENCES};
use crate::body::procedural::PART_BODY;
use crate::body::NUM_JOINTS;
use crate::math::{DMat3, DVec3};

/// Template vertices closer than this are on one grid cell (about their spacing on SMPL-X).
pub(super) const GRID_CELL: f64 = 0.02;
/// Template vertices averaged per body Gaussian.
pub const NEAREST: usize = 16;

/// What the weights are recomputed from: the shaped template and the model's own weights, each
/// Gaussian's rest position, and the map from a canonical (star pose) offset back to rest.
#[derive(Debug)]
pub struct SkinSource {
    /// [V,3] the shaped template's vertices; [V, NUM_JOINTS] their weights.
    pub template: Vec<f64>,
    pub weights: Vec<f64>,
    /// [N,3] each Gaussian's rest position.
    pub rest: Vec<f64>,
    /// [N] the inverse of each Gaussian's blended canonical rotation at the build (a rest
    /// offset turned by it is the canonical one).
    pub to_rest: Vec<DMat3>,
}

impl SkinSource {
    /// Gaussian `i`'s influences by the paper's rule at its rest position plus `mean_offsets`
    /// [N,3] (canonical space, taken back to rest); `grid` over `template`.
    fn nearest_rule(&self, grid: &Grid, mean_offsets: &[f32], i: usize, parents: &[i32]) -> Influences {
        let o = DVec3::new(mean_offsets[3 * i] as f64, mean_offsets[3 * i + 1] as f64, mean_offsets[3 * i + 2] as f64);
        // Zero offsets query the very point the build did.
        let d = if o == DVec3::ZERO { DVec3::ZERO } else { self.to_rest[i] * o };
        let q = [self.rest[3 * i] + d.x, self.rest[3 * i + 1] + d.y, self.rest[3 * i + 2] + d.z];
        strongest(&average_weights(grid, &self.weights, q), parents)
    }
}

/// The mean of the model's weights over the `NEAREST` template vertices nearest `q` (rest space).
pub(super) fn average_weights(grid: &Grid, weights: &[f64], q: [f64; 3]) -> Vec<f64> {
    let nn = grid.nearest(q, NEAREST, None);
    let mut row = vec![0.0; NUM_JOINTS];
    for &(_, v) in &nn {
        for j in 0..NUM_JOINTS {
            row[j] += weights[v as usize * NUM_JOINTS + j] / nn.len() as f64;
        }
    }
    row
}

/// One Gaussian's skinning: its joints, their weights, its dominant body joint.
pub(super) type Influences = ([u32; INFLUENCES], [f32; INFLUENCES], u8);

/// A dense weight row's `INFLUENCES` strongest joints (ties to the lower index), renormalised,
/// and its dominant body joint.
pub(super) fn strongest(row: &[f64], parents: &[i32]) -> Influences {
    let mut order: Vec<usize> = (0..NUM_JOINTS).collect();
    order.sort_by(|&a, &b| row[b].total_cmp(&row[a]).then(a.cmp(&b)));
    let total: f64 = order[..INFLUENCES].iter().map(|&j| row[j]).sum();
    let (mut j, mut w) = ([0u32; INFLUENCES], [0f32; INFLUENCES]);
    for (k, &o) in order[..INFLUENCES].iter().enumerate() {
        j[k] = o as u32;
        w[k] = (row[o] / total.max(1e-12)) as f32;
    }
    (j, w, body_ancestor(parents, order[0]) as u8)
}

impl Avatar {
    /// Recomputes the body Gaussians' skinning weights (and dominant joints) at their canonical
    /// means plus `mean_offsets` [N,3] (canonical space), as the build does at the template;
    /// hands and face keep the model's own. Returns how many Gaussians' weights changed.
    /// Without a source (an avatar assembled by hand) nothing changes.
    pub fn reskin(&mut self, mean_offsets: &[f32]) -> usize {
        let Some(src) = self.skin_source.clone() else { return 0 };
        let grid = Grid::new(&src.template, GRID_CELL);
        let parents = self.parents.clone();
        self.reskin_by(|i| src.nearest_rule(&grid, mean_offsets, i, &parents))
    }

    /// The release's field (`skin_field.rs`) of this avatar's template in the canonical star
    /// pose, `res` points per axis; None without a source.
    pub fn skin_field(&self, res: u32) -> crate::Result<Option<SkinField>> {
        let Some(src) = self.skin_source.as_ref() else { return Ok(None) };
        let star: Vec<f64> = src
            .template
            .chunks(3)
            .enumerate()
            .flat_map(|(v, x)| blend(&self.canonical, &src.weights[v * NUM_JOINTS..(v + 1) * NUM_JOINTS], DVec3::new(x[0], x[1], x[2])).to_array())
            .collect();
        SkinField::build(&star, &src.weights, res as usize).map(Some)
    }

    /// `reskin` by the release's rule: each body Gaussian samples `field` around its canonical
    /// mean plus `mean_offsets` [N,3] at its scale (`log_scales` [N]). A Gaussian the field does
    /// not reach (outside its box) takes the 16-nearest rule's weights.
    pub fn reskin_field(&mut self, field: &SkinField, mean_offsets: &[f32], log_scales: &[f32]) -> usize {
        let Some(src) = self.skin_source.clone() else { return 0 };
        let grid = Grid::new(&src.template, GRID_CELL);
        let (parents, means) = (self.parents.clone(), self.canonical_means.clone());
        self.reskin_by(|i| {
            let p = [0, 1, 2].map(|a| means[3 * i + a] as f64 + mean_offsets[3 * i + a] as f64);
            field.influences(p, (log_scales[i] as f64).exp(), &parents).unwrap_or_else(|| src.nearest_rule(&grid, mean_offsets, i, &parents))
        })
    }

    /// Sets each body Gaussian's influences to `rule(i)` (on up to 8 threads); returns how many
    /// changed.
    fn reskin_by(&mut self, rule: impl Fn(usize) -> Influences + Sync) -> usize {
        let body: Vec<usize> = (0..self.n).filter(|&i| self.parts[i] == PART_BODY).collect();
        let threads = std::thread::available_parallelism().map_or(1, |t| t.get()).min(8);
        let chunk = body.len().div_ceil(threads).max(1);
        let rule = &rule;
        let rows: Vec<Vec<(usize, Influences)>> = std::thread::scope(|s| {
            let handles: Vec<_> = body.chunks(chunk).map(|part| s.spawn(move || part.iter().map(|&i| (i, rule(i))).collect())).collect();
            handles.into_iter().map(|h| h.join().expect("a reskin thread panicked")).collect()
        });
        let mut changed = 0;
        for (i, (j, w, dom)) in rows.into_iter().flatten() {
            let r = i * INFLUENCES..(i + 1) * INFLUENCES;
            if self.skin_joints[r.clone()] != j || self.skin_weights[r.clone()] != w {
                changed += 1;
            }
            self.skin_joints[r.clone()].copy_from_slice(&j);
            self.skin_weights[r].copy_from_slice(&w);
            self.dominant_joint[i] = dom;
        }
        changed
    }
}
