//! Pose refinement on the CPU, in f64: a frame's SMPL-X pose as 6D rotations (the first two
//! rows of each joint's local rotation, turned back into a rotation by Gram-Schmidt, as the
//! release and the deformation network read them) and a translation; the backward of an
//! avatar's per-joint frame transforms `FK(pose) FK(canonical)^-1 (+ translation)` to them
//! (the forward-kinematics backward: the GPU gives the transforms' gradient, `lbs_bwd_transforms`);
//! and Adam over them with the release's rates (1e-3, hands 1e-4).
use super::kinematics::Rigid;
use super::NUM_JOINTS;
use crate::animation::MotionFrame;
use crate::avatar::Avatar;
use crate::math::{axis_angle, matrix_axis_angle, DMat3, DVec3};

/// Values per pose: 55 6D rotations, then the translation.
pub const POSE_VALUES: usize = NUM_JOINTS * 6 + 3;
/// Joints from here on (the fingers) learn at the hands' rate.
pub const FIRST_HAND_JOINT: usize = 25;

/// The rotation of a 6D vector: its two rows orthonormalised, the third their cross product.
pub fn rotation_6d(p: &[f64]) -> DMat3 {
    let (a1, a2) = (DVec3::new(p[0], p[1], p[2]), DVec3::new(p[3], p[4], p[5]));
    let b1 = a1.normalize();
    let b2 = (a2 - b1.dot(a2) * b1).normalize();
    DMat3::from_cols(b1, b2, b1.cross(b2)).transpose()
}

/// The gradient of `sum(g * rotation_6d(p))` with respect to `p`.
pub fn rotation_6d_bwd(p: &[f64], g: DMat3) -> [f64; 6] {
    let (a1, a2) = (DVec3::new(p[0], p[1], p[2]), DVec3::new(p[3], p[4], p[5]));
    let b1 = a1.normalize();
    let u = a2 - b1.dot(a2) * b1;
    let b2 = u.normalize();
    // Rows of g: the gradients of b1, b2 and b3 = b1 x b2.
    let (g1, g2, g3) = (g.row(0), g.row(1), g.row(2));
    let mut gb1 = g1 + b2.cross(g3);
    let gb2 = g2 + g3.cross(b1);
    let gu = (gb2 - b2 * b2.dot(gb2)) / u.length();
    let ga2 = gu - b1 * b1.dot(gu);
    gb1 -= b1.dot(a2) * gu + a2 * b1.dot(gu);
    let ga1 = (gb1 - b1 * b1.dot(gb1)) / a1.length();
    [ga1.x, ga1.y, ga1.z, ga2.x, ga2.y, ga2.z]
}

/// `x y^T`.
fn outer(x: DVec3, y: DVec3) -> DMat3 {
    DMat3::from_cols(x * y.x, x * y.y, x * y.z)
}

/// A frame's pose as the optimiser sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseParams {
    /// [POSE_VALUES]: 6D rotations of the 55 joints, then the translation.
    pub values: Vec<f64>,
}

impl PoseParams {
    pub fn from_frame(f: &MotionFrame) -> PoseParams {
        let mut values = Vec::with_capacity(POSE_VALUES);
        for j in 0..NUM_JOINTS {
            let r = axis_angle([f.full_pose[3 * j], f.full_pose[3 * j + 1], f.full_pose[3 * j + 2]]);
            values.extend(r.row(0).to_array());
            values.extend(r.row(1).to_array());
        }
        values.extend(f.transl);
        PoseParams { values }
    }

    pub fn rotations(&self) -> Vec<DMat3> {
        (0..NUM_JOINTS).map(|j| rotation_6d(&self.values[6 * j..6 * j + 6])).collect()
    }

    pub fn transl(&self) -> [f64; 3] {
        let t = &self.values[NUM_JOINTS * 6..];
        [t[0], t[1], t[2]]
    }

    /// The pose as a motion frame (axis-angles), keeping `like`'s expression.
    pub fn to_frame(&self, like: &MotionFrame) -> MotionFrame {
        let full_pose = self.rotations().into_iter().flat_map(matrix_axis_angle).collect();
        MotionFrame { full_pose, transl: self.transl(), expression: like.expression.clone() }
    }

    /// The avatar's frame transforms at this pose.
    pub fn transforms(&self, avatar: &Avatar) -> Vec<Rigid> {
        avatar.transforms_from_rotations(&self.rotations(), self.transl())
    }

    /// The gradient [POSE_VALUES] of a loss whose gradient with respect to the frame
    /// transforms is `v_transforms` [55,12] (row-major 3x4, as `lbs_bwd_transforms` writes it).
    pub fn backward(&self, avatar: &Avatar, v_transforms: &[f64]) -> Vec<f64> {
        let rots = self.rotations();
        let (g_rots, g_t) = transforms_bwd(avatar, &rots, v_transforms);
        let mut out = Vec::with_capacity(POSE_VALUES);
        for j in 0..NUM_JOINTS {
            out.extend(rotation_6d_bwd(&self.values[6 * j..6 * j + 6], g_rots[j]));
        }
        out.extend(g_t);
        out
    }
}

/// The backward of `Avatar::transforms_from_rotations`: gradients of the local rotations and of
/// the translation.
pub fn transforms_bwd(avatar: &Avatar, rots: &[DMat3], v_transforms: &[f64]) -> (Vec<DMat3>, [f64; 3]) {
    let (rest, parents) = (&avatar.rest_joints, &avatar.parents);
    let local_t = |j: usize| {
        let here = DVec3::from_array(rest[j]);
        if parents[j] < 0 { here } else { here - DVec3::from_array(rest[parents[j] as usize]) }
    };
    // The forward's world transforms G_j.
    let mut world: Vec<Rigid> = Vec::with_capacity(NUM_JOINTS);
    for j in 0..NUM_JOINTS {
        let local = Rigid { r: rots[j], t: local_t(j) };
        world.push(if parents[j] < 0 { local } else { world[parents[j] as usize].compose(&local) });
    }
    let mut g_world: Vec<(DMat3, DVec3)> = vec![(DMat3::ZERO, DVec3::ZERO); NUM_JOINTS];
    let mut g_transl = DVec3::ZERO;
    for j in 0..NUM_JOINTS {
        let v = &v_transforms[12 * j..12 * j + 12];
        let ga_r = DMat3::from_cols(DVec3::new(v[0], v[4], v[8]), DVec3::new(v[1], v[5], v[9]), DVec3::new(v[2], v[6], v[10]));
        let ga_t = DVec3::new(v[3], v[7], v[11]);
        // A = T C^-1 + transl, T = G (I, -rest).
        let ci = avatar.canonical[j].inverse();
        let gt_r = ga_r * ci.r.transpose() + outer(ga_t, ci.t);
        g_transl += ga_t;
        let restj = DVec3::from_array(rest[j]);
        g_world[j].0 += gt_r - outer(ga_t, restj);
        g_world[j].1 += ga_t;
    }
    let mut g_rots = vec![DMat3::ZERO; NUM_JOINTS];
    for j in (0..NUM_JOINTS).rev() {
        let (gr, gt) = g_world[j];
        match parents[j] {
            p if p < 0 => g_rots[j] = gr,
            p => {
                let p = p as usize;
                let gp = world[p];
                g_rots[j] = gp.r.transpose() * gr;
                g_world[p].0 += gr * rots[j].transpose() + outer(gt, local_t(j));
                g_world[p].1 += gt;
            }
        }
    }
    (g_rots, g_transl.to_array())
}

/// Adam over one frame's pose (the release's rates; eps 1e-15 as the other groups).
#[derive(Clone, Debug, PartialEq)]
pub struct PoseOptimizer {
    pub pose: PoseParams,
    pub m: Vec<f64>,
    pub v: Vec<f64>,
    pub steps: u32,
    pub lr: f64,
    pub lr_hands: f64,
}

impl PoseOptimizer {
    pub fn new(pose: PoseParams, lr: f64, lr_hands: f64) -> PoseOptimizer {
        PoseOptimizer { pose, m: vec![0.0; POSE_VALUES], v: vec![0.0; POSE_VALUES], steps: 0, lr, lr_hands }
    }

    /// One step with `grad` [POSE_VALUES], learning rates scaled by `scale`; returns how many
    /// gradient values were not finite (those values are left alone).
    pub fn step(&mut self, grad: &[f64], scale: f64) -> usize {
        self.steps += 1;
        let split = FIRST_HAND_JOINT * 6;
        let hands = NUM_JOINTS * 6;
        let (p, m, v) = (&mut self.pose.values, &mut self.m, &mut self.v);
        let adam = persona_kernels::cpu::adam::adam_step;
        let mut bad = 0;
        for (range, lr) in [(0..split, self.lr), (split..hands, self.lr_hands), (hands..POSE_VALUES, self.lr)] {
            bad += adam(&mut p[range.clone()], &grad[range.clone()], &mut m[range.clone()], &mut v[range.clone()], self.steps, lr * scale, 0.9, 0.999, 1e-15);
        }
        bad
    }
}
