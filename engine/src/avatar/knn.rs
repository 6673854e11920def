//! k nearest neighbours by a uniform grid: exact, for the avatar's skinning weights (16 nearest
//! template vertices) and initial scales (3 nearest Gaussians).
use std::collections::HashMap;

pub struct Grid<'a> {
    points: &'a [f64],
    cell: f64,
    cells: HashMap<(i64, i64, i64), Vec<u32>>,
}

impl<'a> Grid<'a> {
    /// `points` [N,3]; `cell` about the typical neighbour distance.
    pub fn new(points: &'a [f64], cell: f64) -> Grid<'a> {
        let mut cells: HashMap<(i64, i64, i64), Vec<u32>> = HashMap::new();
        for i in 0..points.len() / 3 {
            cells.entry(Self::key_of(points, i, cell)).or_default().push(i as u32);
        }
        Grid { points, cell, cells }
    }

    fn key_of(p: &[f64], i: usize, cell: f64) -> (i64, i64, i64) {
        ((p[3 * i] / cell).floor() as i64, (p[3 * i + 1] / cell).floor() as i64, (p[3 * i + 2] / cell).floor() as i64)
    }

    /// The `k` nearest points to `q` (squared distance, index), nearest first; `skip` excludes
    /// one index (the query itself).
    pub fn nearest(&self, q: [f64; 3], k: usize, skip: Option<u32>) -> Vec<(f64, u32)> {
        let n = self.points.len() / 3;
        let want = k.min(n - skip.is_some() as usize);
        let c = [(q[0] / self.cell).floor() as i64, (q[1] / self.cell).floor() as i64, (q[2] / self.cell).floor() as i64];
        let mut best: Vec<(f64, u32)> = Vec::new();
        let mut r = 0i64;
        loop {
            // Visit the shell of cells at Chebyshev radius r.
            for dx in -r..=r {
                for dy in -r..=r {
                    for dz in -r..=r {
                        if dx.abs().max(dy.abs()).max(dz.abs()) != r {
                            continue;
                        }
                        if let Some(list) = self.cells.get(&(c[0] + dx, c[1] + dy, c[2] + dz)) {
                            for &i in list {
                                if Some(i) == skip {
                                    continue;
                                }
                                let p = &self.points[3 * i as usize..3 * i as usize + 3];
                                let d = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2);
                                best.push((d, i));
                            }
                        }
                    }
                }
            }
            best.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            best.truncate(want);
            // Every point outside the visited cube is farther than r * cell.
            if best.len() == want && best.last().is_none_or(|b| b.0 <= (r as f64 * self.cell).powi(2)) {
                return best;
            }
            r += 1;
        }
    }
}
