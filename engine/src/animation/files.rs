//! Motion files: PERSONA's `smplx_params/{i}.json` folders and AMASS-style npz.
use super::{Motion, MotionFrame};
use crate::body::NUM_JOINTS;
use crate::io::npz::{Dim, Npz};
use crate::{Error, Result};
use std::path::Path;

/// Every number of a value (a number or nested lists of them), or None if it holds anything
/// else.
pub(crate) fn numbers(x: &serde_json::Value) -> Option<Vec<f64>> {
    fn walk(x: &serde_json::Value, out: &mut Vec<f64>) -> bool {
        match x {
            serde_json::Value::Number(n) => {
                out.push(n.as_f64().unwrap_or(f64::NAN));
                true
            }
            serde_json::Value::Array(a) => a.iter().all(|e| walk(e, out)),
            _ => false,
        }
    }
    let mut out = Vec::new();
    walk(x, &mut out).then_some(out)
}

pub(crate) fn floats(file: &str, v: &serde_json::Value, key: &str, want: usize) -> Result<Vec<f64>> {
    let x = v.get(key).ok_or_else(|| Error::input(file, key, "missing"))?;
    let out = numbers(x).ok_or_else(|| Error::input(file, key, "expected numbers (nested lists)"))?;
    if out.len() != want {
        return Err(Error::input(file, key, format!("expected {want} numbers, found {}", out.len())));
    }
    if let Some(b) = out.iter().find(|x| !x.is_finite()) {
        return Err(Error::input(file, key, format!("expected finite values, found {b}")));
    }
    Ok(out)
}

/// One PERSONA frame: root_pose 3, body_pose 21x3, jaw/leye/reye_pose 3, l/rhand_pose 15x3,
/// trans 3 (axis-angle).
pub fn read_persona_frame(path: &Path) -> Result<MotionFrame> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| Error::file(&file, e))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| Error::file(&file, format!("not JSON: {e}")))?;
    let mut p = Vec::with_capacity(NUM_JOINTS * 3);
    p.extend(floats(&file, &v, "root_pose", 3)?);
    p.extend(floats(&file, &v, "body_pose", 63)?);
    p.extend(floats(&file, &v, "jaw_pose", 3)?);
    p.extend(floats(&file, &v, "leye_pose", 3)?);
    p.extend(floats(&file, &v, "reye_pose", 3)?);
    p.extend(floats(&file, &v, "lhand_pose", 45)?);
    p.extend(floats(&file, &v, "rhand_pose", 45)?);
    let t = floats(&file, &v, "trans", 3)?;
    let expression = if v.get("expr").is_some() { floats(&file, &v, "expr", crate::body::EXPRESSIONS)? } else { Vec::new() };
    Ok(MotionFrame { full_pose: p, transl: [t[0], t[1], t[2]], expression })
}

/// A folder of `{i}.json` frames (PERSONA's `smplx_optimized/smplx_params/`), in the order of
/// `frame_idx_list.txt` beside or above it when present, else by frame number.
pub fn read_persona_folder(dir: &Path) -> Result<Motion> {
    let name = dir.display().to_string();
    let mut ids: Vec<u64> = Vec::new();
    for e in std::fs::read_dir(dir).map_err(|e| Error::file(&name, e))? {
        let p = e.map_err(|e| Error::file(&name, e))?.path();
        if p.extension().is_some_and(|x| x == "json") {
            if let Some(i) = p.file_stem().and_then(|s| s.to_str()).and_then(|s| s.parse().ok()) {
                ids.push(i);
            }
        }
    }
    ids.sort();
    for list in [dir.join("frame_idx_list.txt"), dir.join("../../frame_idx_list.txt")] {
        if let Ok(text) = std::fs::read_to_string(&list) {
            let wanted: Vec<u64> = text.split_whitespace().filter_map(|s| s.parse().ok()).collect();
            if !wanted.is_empty() {
                ids = wanted;
            }
            break;
        }
    }
    if ids.is_empty() {
        return Err(Error::file(&name, "no {i}.json frames in this folder"));
    }
    let frames = ids.iter().map(|i| read_persona_frame(&dir.join(format!("{i}.json")))).collect::<Result<Vec<_>>>()?;
    // The split's cameras, two folders up (SPLIT/cam_params beside SPLIT/smplx_optimized):
    // all of them or none. Their size comes from the caller (the files have none).
    let cams = dir.join("../../cam_params");
    let cameras = if ids.iter().all(|i| cams.join(format!("{i}.json")).exists()) {
        Some(ids.iter().map(|i| crate::data::read_camera(&cams.join(format!("{i}.json")), 1, 1)).collect::<Result<Vec<_>>>()?)
    } else {
        None
    };
    Ok(Motion { name, fps: 30.0, frames, betas: vec![], cameras })
}

/// AMASS-style npz: `poses` [T,165] (SMPL-X) or [T,156] (SMPL-H: body, then hands), `trans`
/// [T,3], optional `betas`, optional `mocap_framerate`.
pub fn read_amass(path: &Path) -> Result<Motion> {
    let z = Npz::read(path)?;
    let f = z.file.clone();
    let a = z.get("poses", &[Dim::Any, Dim::Any])?;
    let (t, width) = (a.shape[0], a.shape[1]);
    if width != 165 && width != 156 {
        return Err(Error::input(&f, "poses", format!("expected [T,165] (SMPL-X) or [T,156] (SMPL-H), found {:?}", a.shape)));
    }
    let poses = z.f64s("poses", &[Dim::Exactly(t), Dim::Exactly(width)])?;
    let trans = z.f64s("trans", &[Dim::Exactly(t), Dim::Exactly(3)])?;
    let frames = (0..t)
        .map(|i| {
            let row = &poses[i * width..(i + 1) * width];
            let mut p = vec![0.0; NUM_JOINTS * 3];
            if width == 165 {
                p.copy_from_slice(row);
            } else {
                // SMPL-H: 22 body joints, then 15 + 15 hand joints; no jaw or eyes.
                p[..66].copy_from_slice(&row[..66]);
                p[75..].copy_from_slice(&row[66..]);
            }
            MotionFrame { full_pose: p, transl: [trans[3 * i], trans[3 * i + 1], trans[3 * i + 2]], expression: Vec::new() }
        })
        .collect();
    let fps = if z.has("mocap_framerate") { z.scalar_f64("mocap_framerate")? } else { 30.0 };
    let betas = if z.has("betas") { z.f64s("betas", &[Dim::Any])? } else { vec![] };
    Ok(Motion { name: f, fps, frames, betas, cameras: None })
}

/// A motion by name (built-in) or path (folder of PERSONA json frames, or an AMASS npz).
pub fn load_motion(spec: &str, builtin_frames: usize) -> Result<Motion> {
    if let Some(m) = super::builtin::builtin(spec, builtin_frames) {
        return Ok(m);
    }
    let p = Path::new(spec);
    if p.is_dir() {
        read_persona_folder(p)
    } else if p.exists() {
        read_amass(p)
    } else {
        Err(Error::Invalid(format!(
            "motion {spec:?} is neither a built-in ({}) nor an existing folder or npz file",
            super::builtin::BUILTIN.join(", ")
        )))
    }
}
