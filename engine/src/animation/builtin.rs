//! Built-in motions made in code (no data files): turntable, arm raise, punch, kick, dance.
use super::{Motion, MotionFrame};
use std::f64::consts::{PI, TAU};

/// Names of the built-in motions.
pub const BUILTIN: [&str; 5] = ["turntable", "arm-raise", "punch", "kick", "dance"];

fn set(p: &mut [f64], joint: usize, aa: [f64; 3]) {
    p[3 * joint..3 * joint + 3].copy_from_slice(&aa);
}

/// A smooth 0-1-0 bump over the motion.
fn bump(t: f64) -> f64 {
    0.5 - 0.5 * (TAU * t).cos()
}

/// The built-in motion `name` with `frames` frames at 30 FPS, or None.
pub fn builtin(name: &str, frames: usize) -> Option<Motion> {
    if !BUILTIN.contains(&name) {
        return None;
    }
    let frames = frames.max(1);
    let out = (0..frames)
        .map(|f| {
            let t = f as f64 / frames as f64;
            let mut m = MotionFrame::rest();
            let p = &mut m.full_pose;
            // Arms down from the T-pose a little, as people stand.
            set(p, 16, [0.0, 0.0, -1.1]);
            set(p, 17, [0.0, 0.0, 1.1]);
            match name {
                "turntable" => set(p, 0, [0.0, TAU * t, 0.0]),
                "arm-raise" => {
                    let b = bump(t);
                    set(p, 16, [0.0, 0.0, -1.1 + 1.9 * b]);
                    set(p, 17, [0.0, 0.0, 1.1 - 1.9 * b]);
                    set(p, 18, [0.0, -0.6 * b, 0.0]);
                    set(p, 19, [0.0, 0.6 * b, 0.0]);
                }
                "punch" => {
                    // Right arm: wind up, then straight forward; the torso twists into it.
                    let b = bump(t);
                    set(p, 17, [0.0, 1.3 * b, 1.1 - 1.1 * b]);
                    set(p, 19, [0.0, 1.8 * (1.0 - b) * b * 2.0, 0.0]);
                    set(p, 9, [0.0, -0.4 * b, 0.0]);
                    set(p, 16, [0.0, -0.9, -1.1]);
                    set(p, 18, [0.0, -1.6, 0.0]);
                }
                "kick" => {
                    let b = bump(t);
                    set(p, 2, [-1.3 * b, 0.0, 0.0]);
                    set(p, 5, [1.2 * b * (1.0 - b) * 3.0, 0.0, 0.0]);
                    set(p, 3, [0.15 * b, 0.0, 0.0]);
                    set(p, 16, [0.0, 0.0, -0.7]);
                    set(p, 17, [0.0, 0.0, 0.7]);
                }
                _ => {
                    // Dance: two beats a loop; hips sway, knees bend, arms swing, head bobs,
                    // the body turns a little and bounces.
                    let beat = (2.0 * TAU * t).sin();
                    let half = (TAU * t).sin();
                    set(p, 0, [0.0, 0.5 * half, 0.12 * beat]);
                    set(p, 3, [0.0, -0.2 * half, -0.1 * beat]);
                    set(p, 6, [0.05 * beat, 0.0, -0.05 * beat]);
                    set(p, 1, [-0.25 * (0.5 + 0.5 * beat), 0.0, 0.1]);
                    set(p, 2, [-0.25 * (0.5 - 0.5 * beat), 0.0, -0.1]);
                    set(p, 4, [0.5 * (0.5 + 0.5 * beat), 0.0, 0.0]);
                    set(p, 5, [0.5 * (0.5 - 0.5 * beat), 0.0, 0.0]);
                    set(p, 16, [0.0, 0.6 * half, -0.5 + 0.7 * beat]);
                    set(p, 17, [0.0, 0.6 * half, 0.5 + 0.7 * beat]);
                    set(p, 18, [0.0, -1.2 - 0.3 * beat, 0.0]);
                    set(p, 19, [0.0, 1.2 - 0.3 * beat, 0.0]);
                    set(p, 15, [0.15 * (2.0 * TAU * t + PI / 2.0).sin(), 0.0, 0.0]);
                    m.transl = [0.05 * half, -0.03 * (0.5 + 0.5 * beat), 0.0];
                }
            }
            m
        })
        .collect();
    Some(Motion { name: name.into(), fps: 30.0, frames: out, betas: vec![], cameras: None })
}
