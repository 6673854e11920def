//! Rigid transforms and forward kinematics in f64 (the CPU side of skinning), on glam types.
use crate::math::{axis_angle, DMat3, DVec3};

/// Rigid transform: rotation and translation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rigid {
    pub r: DMat3,
    pub t: DVec3,
}

impl Rigid {
    pub const IDENTITY: Rigid = Rigid { r: DMat3::IDENTITY, t: DVec3::ZERO };

    pub fn apply(&self, p: DVec3) -> DVec3 {
        self.r * p + self.t
    }
    pub fn compose(&self, o: &Rigid) -> Rigid {
        Rigid { r: self.r * o.r, t: self.apply(o.t) }
    }
    pub fn inverse(&self) -> Rigid {
        let rt = self.r.transpose();
        Rigid { r: rt, t: -(rt * self.t) }
    }
    /// Row-major 3x4 [R | t] in f64.
    pub fn to_3x4_f64(&self) -> [f64; 12] {
        let mut o = [0.0; 12];
        for i in 0..3 {
            let row = self.r.row(i);
            o[4 * i..4 * i + 4].copy_from_slice(&[row.x, row.y, row.z, self.t[i]]);
        }
        o
    }

    /// Row-major 3x4 [R | t] as f32 (what the GPU reads).
    pub fn to_3x4(&self) -> [f32; 12] {
        let mut o = [0.0f32; 12];
        for i in 0..3 {
            let row = self.r.row(i);
            o[4 * i..4 * i + 4].copy_from_slice(&[row.x as f32, row.y as f32, row.z as f32, self.t[i] as f32]);
        }
        o
    }
}

/// Local rotations of every joint from a [J,3] axis-angle pose.
pub fn joint_rotations(pose: &[f64], joints: usize) -> Vec<DMat3> {
    (0..joints).map(|j| axis_angle([pose[3 * j], pose[3 * j + 1], pose[3 * j + 2]])).collect()
}

/// Forward kinematics: world transforms of every joint from local rotations and rest joint
/// positions. Parents precede children (SMPL-X order).
pub fn forward_kinematics(rots: &[DMat3], rest: &[[f64; 3]], parents: &[i32]) -> Vec<Rigid> {
    let mut g: Vec<Rigid> = Vec::with_capacity(rots.len());
    for j in 0..rots.len() {
        let p = parents[j];
        let here = DVec3::from_array(rest[j]);
        let local_t = if p < 0 { here } else { here - DVec3::from_array(rest[p as usize]) };
        let local = Rigid { r: rots[j], t: local_t };
        g.push(if p < 0 { local } else { g[p as usize].compose(&local) });
    }
    g
}

/// Linear blend skinning of one point by dense weights `w` [joints] (joints of weight 0 left
/// out), summed in joint order.
pub fn blend(transforms: &[Rigid], w: &[f64], x: DVec3) -> DVec3 {
    let mut p = DVec3::ZERO;
    for (t, &wj) in transforms.iter().zip(w) {
        if wj != 0.0 {
            p += t.apply(x) * wj;
        }
    }
    p
}

/// Skinning transforms: joint world transform times the inverse rest placement, so that a
/// rest-pose point moves rigidly with the joint.
pub fn skinning_transforms(world: &[Rigid], rest: &[[f64; 3]]) -> Vec<Rigid> {
    world.iter().zip(rest).map(|(g, j)| g.compose(&Rigid { r: DMat3::IDENTITY, t: -DVec3::from_array(*j) })).collect()
}
