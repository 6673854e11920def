//! CPU twin of `color_reg`: the release's colour regularisers that pull chosen Gaussians'
//! colours towards a detached target (`hand_rgb_reg`: the hands towards their `rgb_aux`
//! colours; `mouth_in_rgb_reg`: the inner mouth towards its surroundings' mean), in f64.

/// `loss = mean_{m, c} (rgb[idx_m, c] - target[idx_m, c])^2` over the listed Gaussians and 3
/// channels, with `rgb`, `target` [N,3]; the gradient is [N,3] (zero off the list, none to the
/// target).
pub fn color_reg(rgb: &[f64], target: &[f64], idx: &[u32]) -> (f64, Vec<f64>) {
    let mut grad = vec![0.0; rgb.len()];
    if idx.is_empty() {
        return (0.0, grad);
    }
    let count = (3 * idx.len()) as f64;
    let mut loss = 0.0;
    for &i in idx {
        for c in 0..3 {
            let k = 3 * i as usize + c;
            let r = rgb[k] - target[k];
            loss += r * r / count;
            grad[k] += 2.0 * r / count;
        }
    }
    (loss, grad)
}
