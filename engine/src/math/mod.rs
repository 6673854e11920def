//! The engine's CPU math: glam's f64 vectors, matrices and quaternions, rotations (axis-angle,
//! the network's 6D pose), rigid transforms and forward kinematics live in `body::kinematics`,
//! the one seeded random generator every initialisation draws from. The CPU twins in
//! `persona_kernels::cpu` are test references and are not used here.
pub use glam::{DMat3, DQuat, DVec3};

/// The logistic function: colour and segmentation logits to values in (0, 1).
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// The inverse of `sigmoid`, `p` clamped to [eps, 1 - eps] first so that 0 and 1 stay finite.
pub fn logit(p: f32, eps: f32) -> f32 {
    let p = p.clamp(eps, 1.0 - eps);
    (p / (1.0 - p)).ln()
}

/// Axis-angle (the rotation vector SMPL-X stores) to a rotation matrix.
pub fn axis_angle(v: [f64; 3]) -> DMat3 {
    let v = DVec3::from_array(v);
    let angle = v.length();
    if angle < 1e-12 {
        // First order, I + [v]x, so that derivatives through tiny angles stay right.
        return DMat3::from_cols(DVec3::new(1.0, v.z, -v.y), DVec3::new(-v.z, 1.0, v.x), DVec3::new(v.y, -v.x, 1.0));
    }
    DMat3::from_quat(DQuat::from_axis_angle(v / angle, angle))
}

/// The axis-angle vector of a rotation matrix (angle in [0, pi]).
pub fn matrix_axis_angle(m: DMat3) -> [f64; 3] {
    let (axis, angle) = glam::DQuat::from_mat3(&m).normalize().to_axis_angle();
    (axis * angle).to_array()
}

/// Joints of the network's pose input: SMPL-X's 21 body joints (1..21).
pub use persona_kernels::net::POSE_JOINTS;

/// The network's pose input: the first two rows of each body joint's rotation ([21,3]
/// axis-angle in, [21,6] out).
pub fn pose_6d(body_pose: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(POSE_JOINTS * 6);
    for j in 0..POSE_JOINTS {
        let r = axis_angle([body_pose[3 * j], body_pose[3 * j + 1], body_pose[3 * j + 2]]);
        out.extend(r.row(0).to_array());
        out.extend(r.row(1).to_array());
    }
    out
}

/// The engine's one seeded generator (xorshift64 with a golden-ratio seed mix): network
/// initialisation, fits and benchmarks draw from it, so a seed fixes a run.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.0 = x;
        x
    }

    /// Uniform in [0, 1).
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [-a, a).
    pub fn symmetric(&mut self, a: f64) -> f64 {
        (self.f64() * 2.0 - 1.0) * a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_angle_and_pose_6d_match_the_twins() {
        let mut rng = Rng::new(3);
        for scale in [0.0, 1e-13, 1e-6, 0.5, 3.0] {
            let v = [rng.symmetric(1.0) * scale, rng.symmetric(1.0) * scale, rng.symmetric(1.0) * scale];
            let a = axis_angle(v);
            let b = persona_kernels::cpu::rotation::rodrigues(v);
            for i in 0..3 {
                for j in 0..3 {
                    assert!((a.row(i)[j] - b[i][j]).abs() < 1e-14, "{v:?}");
                }
            }
        }
        let pose: Vec<f64> = (0..63).map(|_| rng.symmetric(2.0)).collect();
        let (a, b) = (pose_6d(&pose), persona_kernels::cpu::deform::pose_6d(&pose));
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-14));
    }
}
