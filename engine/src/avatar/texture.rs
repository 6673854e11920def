//! A procedural texture for the built-in avatar: part colours and patterns (stripes on the
//! shirt, checks on the trousers, darker shoes, eyes and mouth on the face) so that motion and
//! twisting are visible.
use crate::body::procedural::{PART_FACE, PART_HANDS};

pub fn procedural_colors(template: &[f32], parts: &[u8]) -> Vec<f32> {
    let n = parts.len();
    let mut out = Vec::with_capacity(3 * n);
    for i in 0..n {
        let (x, y, z) = (template[3 * i], template[3 * i + 1], template[3 * i + 2]);
        let skin = [0.88f32, 0.68, 0.55];
        let c = if parts[i] == PART_HANDS {
            skin
        } else if parts[i] == PART_FACE {
            let eye = ((x.abs() - 0.032).powi(2) + (y - 1.60).powi(2)).sqrt() < 0.011 && z > 0.07;
            let mouth = (y - 1.525).abs() < 0.006 && x.abs() < 0.025;
            if eye { [0.1, 0.1, 0.15] } else if mouth { [0.7, 0.25, 0.25] } else { skin }
        } else if y > 1.47 {
            skin // neck and head
        } else if y > 0.98 && x.abs() < 0.2 {
            // Shirt: horizontal stripes, and a colour change between front and back.
            let stripe = ((y * 25.0).floor() as i32).rem_euclid(2) == 0;
            let front = z > 0.0;
            match (stripe, front) {
                (true, true) => [0.15, 0.35, 0.75],
                (false, true) => [0.9, 0.9, 0.95],
                (true, false) => [0.75, 0.2, 0.2],
                (false, false) => [0.95, 0.85, 0.85],
            }
        } else if y > 1.30 {
            // Sleeves: a band pattern along the arm.
            if ((x.abs() * 30.0).floor() as i32).rem_euclid(2) == 0 { [0.15, 0.35, 0.75] } else { [0.9, 0.9, 0.95] }
        } else if y > 0.12 {
            // Trousers: checks.
            let check = (((x + 1.0) * 18.0).floor() as i32 + (y * 18.0).floor() as i32).rem_euclid(2) == 0;
            if check { [0.25, 0.25, 0.32] } else { [0.35, 0.33, 0.45] }
        } else {
            [0.45, 0.2, 0.1] // shoes
        };
        out.extend(c);
    }
    out
}
