//! Training and evaluation data in the PERSONA release's subject layout: the reader
//! (`subject`), a synthetic subject with ground truth (`synth`), and the evaluation protocol
//! (`eval`). Shared here: the camera file and the per-frame SMPL-X parameters.
pub mod eval;
pub mod maps;
pub mod subject;
pub mod synth;
pub mod uv;

use crate::animation::files::floats;
use crate::animation::MotionFrame;
use crate::scene::Camera;
use crate::{Error, Result};
use std::path::Path;

fn json(path: &Path) -> Result<serde_json::Value> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| Error::file(&file, e))?;
    serde_json::from_str(&text).map_err(|e| Error::file(&file, format!("not JSON: {e}")))
}

/// A `cam_params/{i}.json` camera: `R` 3x3 (a rotation), `t` 3, `focal` [fx, fy], `princpt`
/// [cx, cy]; `width`, `height` from the file when it has them, else the given ones.
pub fn read_camera(path: &Path, width: u32, height: u32) -> Result<Camera> {
    let file = path.display().to_string();
    let v = json(path)?;
    let (r, t, f, c) = (floats(&file, &v, "R", 9)?, floats(&file, &v, "t", 3)?, floats(&file, &v, "focal", 2)?, floats(&file, &v, "princpt", 2)?);
    let size = |key: &str, dflt: u32| match v.get(key) {
        None => Ok(dflt),
        Some(x) => x.as_u64().and_then(|x| u32::try_from(x).ok()).ok_or_else(|| Error::input(&file, key, "expected a positive integer")),
    };
    let rot = [[r[0], r[1], r[2]], [r[3], r[4], r[5]], [r[6], r[7], r[8]]];
    check_rotation(&file, &rot)?;
    let cam = Camera { rot, trans: [t[0], t[1], t[2]], fx: f[0], fy: f[1], cx: c[0], cy: c[1], width: size("width", width)?, height: size("height", height)? };
    cam.validate(&file)?;
    Ok(cam)
}

/// Writes a camera in the same layout.
pub fn write_camera(path: &Path, cam: &Camera) -> Result<()> {
    let v = serde_json::json!({ "R": cam.rot, "t": cam.trans, "focal": [cam.fx, cam.fy], "princpt": [cam.cx, cam.cy] });
    crate::io::write_atomic(path, |f| std::io::Write::write_all(f, v.to_string().as_bytes()))
}

/// R must be orthonormal with determinant +1 (to 1e-4).
fn check_rotation(file: &str, r: &[[f64; 3]; 3]) -> Result<()> {
    let mut worst = 0.0f64;
    for i in 0..3 {
        for j in 0..3 {
            let d: f64 = (0..3).map(|k| r[i][k] * r[j][k]).sum();
            worst = worst.max((d - if i == j { 1.0 } else { 0.0 }).abs());
        }
    }
    let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1]) - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0]) + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
    if worst > 1e-4 || (det - 1.0).abs() > 1e-4 {
        return Err(Error::input(file, "R", format!("expected a rotation (R R^T = I, det 1); R R^T is off by {worst:.2e}, det {det:.4}")));
    }
    Ok(())
}

/// One frame's SMPL-X parameters (camera space): the pose, translation and `expr` (50;
/// zeros when the file has none) in `pose.expression`.
#[derive(Clone, Debug, PartialEq)]
pub struct SmplxFrame {
    pub pose: MotionFrame,
}

pub use crate::body::EXPRESSIONS;

pub fn read_smplx(path: &Path) -> Result<SmplxFrame> {
    let mut pose = crate::animation::files::read_persona_frame(path)?;
    pose.expression.resize(EXPRESSIONS, 0.0);
    Ok(SmplxFrame { pose })
}

pub fn write_smplx(path: &Path, f: &SmplxFrame) -> Result<()> {
    let p = &f.pose.full_pose;
    let rows = |a: usize, n: usize| (0..n).map(|j| [p[3 * (a + j)], p[3 * (a + j) + 1], p[3 * (a + j) + 2]]).collect::<Vec<_>>();
    let v = serde_json::json!({
        "root_pose": rows(0, 1)[0], "body_pose": rows(1, 21), "jaw_pose": rows(22, 1)[0], "leye_pose": rows(23, 1)[0],
        "reye_pose": rows(24, 1)[0], "lhand_pose": rows(25, 15), "rhand_pose": rows(40, 15), "expr": (0..EXPRESSIONS).map(|i| f.pose.expression.get(i).copied().unwrap_or(0.0)).collect::<Vec<_>>(), "trans": f.pose.transl,
    });
    crate::io::write_atomic(path, |w| std::io::Write::write_all(w, v.to_string().as_bytes()))
}
