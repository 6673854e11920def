//! `persona export-ply`: a posed avatar as a standard 3D Gaussian Splatting PLY file; and the
//! camera of PLY scenes (a JSON file or the framing camera).
use anyhow::{Context, Result};
use persona_engine::animation::files::load_motion;
use persona_engine::animation::player::Player;
use persona_engine::io::ply;
use persona_engine::{Camera, Device};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    avatar: crate::animate::AvatarChoice,
    /// Pose it with a frame of this motion (a built-in, a PERSONA folder or an AMASS .npz);
    /// without one, the rest pose
    #[arg(long)]
    motion: Option<String>,
    /// Which frame of the motion
    #[arg(long, default_value_t = 0)]
    frame: usize,
    /// Frames of a built-in motion
    #[arg(long, default_value_t = 48)]
    frames: usize,
    /// Output .ply
    #[arg(long)]
    out: PathBuf,
}

pub fn run(dev: &Device, a: &Args) -> Result<()> {
    anyhow::ensure!(a.out.extension().is_some_and(|e| e == "ply"), "{}: expected a .ply output path", a.out.display());
    let frame = match &a.motion {
        Some(m) => {
            let motion = load_motion(m, a.frames)?;
            motion.frames.get(a.frame).cloned().with_context(|| format!("{m}: frame {}: the motion has {} frames", a.frame, motion.len()))?
        }
        None => persona_engine::animation::MotionFrame { full_pose: vec![0.0; 165], transl: [0.0; 3] },
    };
    let (avatar, learn) = a.avatar.load()?;
    let mut player = Player::with_learnables(dev, avatar, Some(&learn), [1.0, 1.0, 1.0])?;
    player.with_normals = true;
    // Posing runs in the frame's recording; a small render carries it.
    player.render(&frame, &Camera::framing(64, 64), false)?;
    let g = player.gpu.posed.download(dev)?;
    let normals: Vec<f32> = player.gpu.normals.read_vec(dev, 3 * g.len())?;
    ply::write(&a.out, &g, Some(&normals))?;
    println!("{}: {} Gaussians (3DGS PLY: logit opacity, log scales, degree-0 SH)", a.out.display(), g.len());
    Ok(())
}

/// The camera of a PLY scene: a JSON file (`R` 3x3, `t` 3, `focal` [fx, fy], `princpt`
/// [cx, cy], as PERSONA's cam_params, and optionally `width`, `height`) or, without one, the
/// framing camera of a standing body; `width`/`height` from the flags when the file has none.
pub fn camera(json: Option<&Path>, width: u32, height: u32) -> Result<Camera> {
    let Some(p) = json else { return Ok(Camera::framing(width, height)) };
    let name = p.display().to_string();
    let text = std::fs::read_to_string(p).with_context(|| format!("{name}: reading the camera"))?;
    let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{name}: not JSON"))?;
    let nums = |key: &str, n: usize| -> Result<Vec<f64>> {
        let flat: Vec<f64> = match &v[key] {
            serde_json::Value::Array(a) => a.iter().flat_map(|x| if let Some(r) = x.as_array() { r.iter().map(|y| y.as_f64()).collect::<Vec<_>>() } else { vec![x.as_f64()] }).collect::<Option<Vec<f64>>>().with_context(|| format!("{name}: {key}: expected numbers"))?,
            serde_json::Value::Null => anyhow::bail!("{name}: {key}: missing"),
            _ => anyhow::bail!("{name}: {key}: expected an array"),
        };
        anyhow::ensure!(flat.len() == n, "{name}: {key}: expected {n} numbers, found {}", flat.len());
        Ok(flat)
    };
    let (r, t, f, c) = (nums("R", 9)?, nums("t", 3)?, nums("focal", 2)?, nums("princpt", 2)?);
    let size = |key: &str, flag: u32| v[key].as_u64().map_or(Ok(flag), |x| u32::try_from(x).with_context(|| format!("{name}: {key}")));
    let cam = Camera { rot: [[r[0], r[1], r[2]], [r[3], r[4], r[5]], [r[6], r[7], r[8]]], trans: [t[0], t[1], t[2]], fx: f[0], fy: f[1], cx: c[0], cy: c[1], width: size("width", width)?, height: size("height", height)? };
    cam.validate(&name)?;
    Ok(cam)
}
