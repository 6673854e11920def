//! The avatar's deformation network: PERSONA's sizes by default (triplane 3 x 32 x 128 x 128
//! over a 2 m cube centred on the template's mean; 222-128-128-128-3), initialised so that a new
//! avatar's offsets are zero (the output layer starts at zero) while every other parameter is
//! random and trainable.
use crate::math::Rng;
use persona_kernels::net::{DeformNet, POSE_JOINTS};

/// Network sizes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DeformConfig {
    pub channels: usize,
    pub res: usize,
    pub hidden: usize,
    pub hidden_layers: usize,
}

impl Default for DeformConfig {
    fn default() -> Self {
        DeformConfig { channels: 32, res: 128, hidden: 128, hidden_layers: 3 }
    }
}

/// A freshly initialised network (deterministic for a seed).
pub fn init_network(cfg: DeformConfig, seed: u64) -> DeformNet {
    let mut rng = Rng::new(seed);
    let mut uniform = move |a: f64| rng.symmetric(a);
    let input = 3 * cfg.channels + 6 * POSE_JOINTS;
    let triplane = (0..3 * cfg.channels * cfg.res * cfg.res).map(|_| uniform(0.1)).collect();
    let mut layers = Vec::new();
    let mut fan_in = input;
    for _ in 0..cfg.hidden_layers {
        let a = (1.0 / fan_in as f64).sqrt();
        layers.push(((0..cfg.hidden * fan_in).map(|_| uniform(a)).collect(), (0..cfg.hidden).map(|_| uniform(a)).collect()));
        fan_in = cfg.hidden;
    }
    layers.push((vec![0.0; 3 * cfg.hidden], vec![0.0; 3]));
    let norms = (0..cfg.hidden_layers).map(|_| (vec![1.0; cfg.hidden], vec![0.0; cfg.hidden])).collect();
    DeformNet { triplane, channels: cfg.channels, res: cfg.res, layers, norms }
}

/// Template positions normalised to the triplane's cube: 2 m wide, centred on their mean.
pub fn triplane_points(template: &[f32]) -> Vec<f32> {
    let n = (template.len() / 3).max(1);
    let mut mean = [0.0f64; 3];
    for p in template.chunks(3) {
        for k in 0..3 {
            mean[k] += p[k] as f64 / n as f64;
        }
    }
    template.chunks(3).flat_map(|p| [0, 1, 2].map(|k| (p[k] as f64 - mean[k]) as f32)).collect()
}
