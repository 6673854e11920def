//! The deformation network's parameters as the `deform_*` kernels and their CPU twin read them
//! (the engine packs them for the GPU; `cpu::deform` evaluates them in f64).

pub const GROUPS: usize = 4;
pub const POSE_JOINTS: usize = 21;

/// Network weights: `layers[i] = (W [out,in] row-major, b [out])`; `norms[i] = (gamma, beta)`
/// for every hidden layer (all but the last).
#[derive(Clone, Debug)]
pub struct DeformNet {
    /// [3, C, R, R]
    pub triplane: Vec<f64>,
    pub channels: usize,
    pub res: usize,
    pub layers: Vec<(Vec<f64>, Vec<f64>)>,
    pub norms: Vec<(Vec<f64>, Vec<f64>)>,
}

