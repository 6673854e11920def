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
    let mut inputs = a.avatar.inputs();
    inputs.extend(a.motion.iter().map(PathBuf::from).filter(|p| p.exists()));
    persona_engine::io::Outputs::check(&inputs.iter().map(|p| p.as_path()).collect::<Vec<_>>(), &[&a.out])?;
    let frame = match &a.motion {
        Some(m) => {
            let motion = load_motion(m, a.frames)?;
            motion.frames.get(a.frame).cloned().with_context(|| format!("{m}: frame {}: the motion has {} frames", a.frame, motion.len()))?
        }
        None => persona_engine::animation::MotionFrame::rest(),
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
    match json {
        Some(p) => Ok(persona_engine::data::read_camera(p, width, height)?),
        None => Ok(Camera::framing(width, height)),
    }
}
