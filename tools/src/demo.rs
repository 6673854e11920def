//! `persona demo`: the built-in demo, with no download and no licensed file: the procedural
//! avatar with its procedural texture dances; frames, a contact sheet and frames per second.
use anyhow::Result;
use persona_engine::animation::builtin::builtin;
use persona_engine::animation::CameraPath;
use persona_engine::Device;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Output folder for frame PNGs and the contact sheet
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    #[arg(long, default_value_t = 36)]
    frames: usize,
    #[arg(long, default_value_t = 512)]
    width: u32,
    #[arg(long, default_value_t = 512)]
    height: u32,
    /// Camera path: fixed or orbit
    #[arg(long, default_value = "orbit")]
    camera: CameraPath,
}

pub fn run(dev: &Device, a: &Args) -> Result<()> {
    super::animate::check_frames(a.frames)?;
    let outs = super::animate::frame_outputs(&a.out, &[])?;
    let t0 = std::time::Instant::now();
    let avatar = super::animate::build_avatar("procedural", None)?;
    eprintln!("procedural avatar: {} Gaussians, built in {:.2} s", avatar.n, t0.elapsed().as_secs_f64());
    let motion = builtin("dance", a.frames.max(1)).expect("built-in dance");
    // A new avatar's network: its offsets start at zero, and run in every frame.
    let learn = avatar.initial_learnables(Default::default(), 1);
    super::animate::play(dev, avatar, Some(&learn), &motion, outs, &a.out, a.width, a.height, a.camera)
}
