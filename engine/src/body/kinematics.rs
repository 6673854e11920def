//! Rotations and forward kinematics in f64 (the CPU side of skinning).

pub type Mat3 = [[f64; 3]; 3];
/// Rigid transform: rotation and translation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rigid {
    pub r: Mat3,
    pub t: [f64; 3],
}

impl Rigid {
    pub const IDENTITY: Rigid = Rigid { r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], t: [0.0; 3] };

    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|i| self.r[i][0] * p[0] + self.r[i][1] * p[1] + self.r[i][2] * p[2] + self.t[i])
    }
    pub fn compose(&self, o: &Rigid) -> Rigid {
        Rigid { r: matmul(&self.r, &o.r), t: self.apply(o.t) }
    }
    pub fn inverse(&self) -> Rigid {
        let rt = transpose(&self.r);
        let t = [0, 1, 2].map(|i| -(rt[i][0] * self.t[0] + rt[i][1] * self.t[1] + rt[i][2] * self.t[2]));
        Rigid { r: rt, t }
    }
    /// Row-major 3x4 [R | t] as f32 (what the GPU reads).
    pub fn to_3x4(&self) -> [f32; 12] {
        let r = &self.r;
        [r[0][0], r[0][1], r[0][2], self.t[0], r[1][0], r[1][1], r[1][2], self.t[1], r[2][0], r[2][1], r[2][2], self.t[2]].map(|v| v as f32)
    }
}

pub fn matmul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut o = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            o[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    o
}

pub fn transpose(a: &Mat3) -> Mat3 {
    [[a[0][0], a[1][0], a[2][0]], [a[0][1], a[1][1], a[2][1]], [a[0][2], a[1][2], a[2][2]]]
}

pub use persona_kernels::cpu::rotation::rodrigues;

/// Forward kinematics: world transforms of every joint from local rotations and rest joint
/// positions. Parents precede children (SMPL-X order).
pub fn forward_kinematics(rots: &[Mat3], rest: &[[f64; 3]], parents: &[i32]) -> Vec<Rigid> {
    let mut g: Vec<Rigid> = Vec::with_capacity(rots.len());
    for j in 0..rots.len() {
        let p = parents[j];
        let local_t = if p < 0 { rest[j] } else { [0, 1, 2].map(|k| rest[j][k] - rest[p as usize][k]) };
        let local = Rigid { r: rots[j], t: local_t };
        g.push(if p < 0 { local } else { g[p as usize].compose(&local) });
    }
    g
}

/// Skinning transforms: joint world transform times the inverse rest placement, so that a
/// rest-pose point moves rigidly with the joint.
pub fn skinning_transforms(world: &[Rigid], rest: &[[f64; 3]]) -> Vec<Rigid> {
    world.iter().zip(rest).map(|(g, j)| g.compose(&Rigid { r: Rigid::IDENTITY.r, t: [-j[0], -j[1], -j[2]] })).collect()
}
