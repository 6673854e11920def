//! CPU twin of the pose-driven deformation network (`deform_*` kernels), f64: triplane
//! sampling (bilinear, align_corners=false, zeros outside, planes xy | xz | yz), the 6D pose
//! masked by the 4-ring of the dominant joint, hidden layers Linear -> GroupNorm (4 groups,
//! affine, eps 1e-5) -> ReLU, a linear output divided by 100, zero where the dominant joint is
//! 0 (hands and face use it that way too). Forward and backward to every parameter.

pub use crate::net::{DeformNet, GROUPS, POSE_JOINTS};
pub const GN_EPS: f64 = 1e-5;

/// Gradients, shaped like `DeformNet`'s tensors, plus the 6D pose.
#[derive(Clone, Debug)]
pub struct DeformGrads {
    pub triplane: Vec<f64>,
    pub layers: Vec<(Vec<f64>, Vec<f64>)>,
    pub norms: Vec<(Vec<f64>, Vec<f64>)>,
    /// [21, 6]
    pub pose6d: Vec<f64>,
}

/// First two rows of each body joint's rotation (axis-angle [21,3] in), [21,6].
pub fn pose_6d(body_pose: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(POSE_JOINTS * 6);
    for j in 0..POSE_JOINTS {
        let v = [body_pose[3 * j], body_pose[3 * j + 1], body_pose[3 * j + 2]];
        let r = super::rotation::rodrigues(v);
        out.extend([r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2]]);
    }
    out
}

/// Bilinear taps of plane coordinates (u, v) in [-1, 1]: (row, col, weight), inside only.
fn taps(u: f64, v: f64, res: usize) -> Vec<(usize, usize, f64)> {
    let ix = ((u + 1.0) * res as f64 - 1.0) / 2.0;
    let iy = ((v + 1.0) * res as f64 - 1.0) / 2.0;
    let (x0, y0) = (ix.floor(), iy.floor());
    let (fx, fy) = (ix - x0, iy - y0);
    let mut out = Vec::with_capacity(4);
    for (dy, wy) in [(0.0, 1.0 - fy), (1.0, fy)] {
        for (dx, wx) in [(0.0, 1.0 - fx), (1.0, fx)] {
            let (x, y) = (x0 + dx, y0 + dy);
            if x >= 0.0 && y >= 0.0 && x < res as f64 && y < res as f64 {
                out.push((y as usize, x as usize, wy * wx));
            }
        }
    }
    out
}

const PLANE_AXES: [(usize, usize); 3] = [(0, 1), (0, 2), (1, 2)];

impl DeformNet {
    fn input(&self, p: [f64; 3], dom: usize, pose6: &[f64], ring: &[[u8; POSE_JOINTS]]) -> Vec<f64> {
        let (c, r) = (self.channels, self.res);
        let mut x = Vec::with_capacity(3 * c + 6 * POSE_JOINTS);
        for (k, (a, b)) in PLANE_AXES.iter().enumerate() {
            let t = taps(p[*a], p[*b], r);
            for ch in 0..c {
                let plane = &self.triplane[(k * c + ch) * r * r..(k * c + ch + 1) * r * r];
                x.push(t.iter().map(|(y, xx, w)| w * plane[y * r + xx]).sum());
            }
        }
        for j in 0..POSE_JOINTS {
            let m = ring[dom][j] as f64;
            x.extend(pose6[6 * j..6 * j + 6].iter().map(|v| v * m));
        }
        x
    }

    /// Offsets [N,3] of normalised points [N,3].
    pub fn forward(&self, points: &[f64], dominant: &[usize], pose6: &[f64], ring: &[[u8; POSE_JOINTS]]) -> Vec<f64> {
        let n = dominant.len();
        let mut out = vec![0.0; 3 * n];
        for i in 0..n {
            let p = [points[3 * i], points[3 * i + 1], points[3 * i + 2]];
            let (y, _) = self.run(&self.input(p, dominant[i], pose6, ring));
            let gate = if dominant[i] > 0 { 0.01 } else { 0.0 };
            for k in 0..3 {
                out[3 * i + k] = y[k] * gate;
            }
        }
        out
    }

    /// Per Gaussian, the smallest |gamma x_hat + beta| over every hidden unit: how close it
    /// sits to a ReLU's kink, where a float32 evaluation may fall on either side.
    pub fn kink_distance(&self, points: &[f64], dominant: &[usize], pose6: &[f64], ring: &[[u8; POSE_JOINTS]]) -> Vec<f64> {
        (0..dominant.len())
            .map(|i| {
                let p = [points[3 * i], points[3 * i + 1], points[3 * i + 2]];
                let (_, saved) = self.run(&self.input(p, dominant[i], pose6, ring));
                let mut best = f64::INFINITY;
                for (l, (_, xhat, _, _)) in saved.iter().enumerate() {
                    let (g, b) = &self.norms[l];
                    best = xhat.iter().enumerate().fold(best, |m, (o, x)| m.min((g[o] * x + b[o]).abs()));
                }
                best
            })
            .collect()
    }

    /// The layers on one input; returns the output and, per hidden layer, (input, x_hat, sigma, post-ReLU).
    #[allow(clippy::type_complexity)]
    fn run(&self, x0: &[f64]) -> (Vec<f64>, Vec<(Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>)>) {
        let mut x = x0.to_vec();
        let mut saved = Vec::new();
        for (l, (w, b)) in self.layers.iter().enumerate() {
            let (outs, ins) = (b.len(), x.len());
            let z: Vec<f64> = (0..outs).map(|o| b[o] + (0..ins).map(|k| w[o * ins + k] * x[k]).sum::<f64>()).collect();
            if l + 1 == self.layers.len() {
                return (z, saved);
            }
            let (g, beta) = &self.norms[l];
            let per = outs / GROUPS;
            let mut xhat = vec![0.0; outs];
            let mut sig = vec![0.0; GROUPS];
            for gr in 0..GROUPS {
                let s = &z[gr * per..(gr + 1) * per];
                let mean = s.iter().sum::<f64>() / per as f64;
                let var = s.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / per as f64;
                sig[gr] = (var + GN_EPS).sqrt();
                for k in 0..per {
                    xhat[gr * per + k] = (s[k] - mean) / sig[gr];
                }
            }
            let y: Vec<f64> = (0..outs).map(|o| (g[o] * xhat[o] + beta[o]).max(0.0)).collect();
            saved.push((x, xhat, sig, y.clone()));
            x = y;
        }
        unreachable!("the network has an output layer")
    }

    /// Gradients of `sum(g_offset * offset)`.
    pub fn backward(&self, points: &[f64], dominant: &[usize], pose6: &[f64], ring: &[[u8; POSE_JOINTS]], g_offset: &[f64]) -> DeformGrads {
        let mut gr = DeformGrads {
            triplane: vec![0.0; self.triplane.len()],
            layers: self.layers.iter().map(|(w, b)| (vec![0.0; w.len()], vec![0.0; b.len()])).collect(),
            norms: self.norms.iter().map(|(g, b)| (vec![0.0; g.len()], vec![0.0; b.len()])).collect(),
            pose6d: vec![0.0; 6 * POSE_JOINTS],
        };
        let (c, r) = (self.channels, self.res);
        for i in 0..dominant.len() {
            if dominant[i] == 0 {
                continue;
            }
            let p = [points[3 * i], points[3 * i + 1], points[3 * i + 2]];
            let x0 = self.input(p, dominant[i], pose6, ring);
            let (_, saved) = self.run(&x0);
            // d loss / d output of the last layer.
            let mut dy: Vec<f64> = (0..3).map(|k| g_offset[3 * i + k] * 0.01).collect();
            for l in (0..self.layers.len()).rev() {
                let x = if l == 0 { &x0 } else { &saved[l - 1].3 };
                let (w, _) = &self.layers[l];
                let (outs, ins) = (dy.len(), x.len());
                let (dw, db) = &mut gr.layers[l];
                for o in 0..outs {
                    db[o] += dy[o];
                    for k in 0..ins {
                        dw[o * ins + k] += dy[o] * x[k];
                    }
                }
                let mut dx: Vec<f64> = (0..ins).map(|k| (0..outs).map(|o| w[o * ins + k] * dy[o]).sum()).collect();
                if l == 0 {
                    // Into the triplane and the pose.
                    for (kp, (a, b)) in PLANE_AXES.iter().enumerate() {
                        for (y, xx, wt) in taps(p[*a], p[*b], r) {
                            for ch in 0..c {
                                gr.triplane[((kp * c + ch) * r + y) * r + xx] += wt * dx[kp * c + ch];
                            }
                        }
                    }
                    for j in 0..POSE_JOINTS {
                        let m = ring[dominant[i]][j] as f64;
                        for k in 0..6 {
                            gr.pose6d[6 * j + k] += m * dx[3 * c + 6 * j + k];
                        }
                    }
                    break;
                }
                // Back through ReLU and GroupNorm of hidden layer l - 1.
                let (_, xhat, sig, y) = &saved[l - 1];
                let (g, _) = &self.norms[l - 1];
                let n_out = xhat.len();
                for k in 0..n_out {
                    if y[k] <= 0.0 {
                        dx[k] = 0.0;
                    }
                }
                let (dg, dbeta) = &mut gr.norms[l - 1];
                let per = n_out / GROUPS;
                let mut dz = vec![0.0; n_out];
                for grp in 0..GROUPS {
                    let idx = grp * per..(grp + 1) * per;
                    let dxh: Vec<f64> = idx.clone().map(|k| dx[k] * g[k]).collect();
                    for k in idx.clone() {
                        dg[k] += dx[k] * xhat[k];
                        dbeta[k] += dx[k];
                    }
                    let m1 = dxh.iter().sum::<f64>() / per as f64;
                    let m2 = dxh.iter().zip(&xhat[idx.clone()]).map(|(a, b)| a * b).sum::<f64>() / per as f64;
                    for (t, k) in idx.enumerate() {
                        dz[k] = (dxh[t] - m1 - xhat[k] * m2) / sig[grp];
                    }
                }
                dy = dz;
            }
        }
        gr
    }
}
