//! CPU twin of `adam_step`.

/// One Adam step at step `t` (1-based) on `param` with `grad`; non-finite gradients leave their
/// parameter untouched and are counted (returned).
#[allow(clippy::too_many_arguments)]
pub fn adam_step(param: &mut [f64], grad: &[f64], m: &mut [f64], v: &mut [f64], t: u32, lr: f64, beta1: f64, beta2: f64, eps: f64) -> usize {
    let (b1, b2) = (1.0 - beta1.powi(t as i32), 1.0 - beta2.powi(t as i32));
    let mut bad = 0;
    for i in 0..param.len() {
        let g = grad[i];
        if !g.is_finite() {
            bad += 1;
            continue;
        }
        m[i] = beta1 * m[i] + (1.0 - beta1) * g;
        v[i] = beta2 * v[i] + (1.0 - beta2) * g * g;
        param[i] -= lr * (m[i] / b1) / ((v[i] / b2).sqrt() + eps);
    }
    bad
}
