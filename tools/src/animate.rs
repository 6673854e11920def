//! `persona animate` (and the demo): play a motion on an avatar, write the frames as PNG and a
//! contact sheet, report frames per second.
use anyhow::{Context, Result};
use persona_engine::animation::files::load_motion;
use persona_engine::animation::player::Player;
use persona_engine::animation::{CameraPath, Motion};
use persona_engine::avatar::file::Learnables;
use persona_engine::avatar::{parts_from_weights, Avatar};
use persona_engine::body::procedural::procedural_body;
use persona_engine::body::smplx::BodyModel;
use persona_engine::io::image::png;
use persona_engine::io::Outputs;
use persona_engine::Device;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Which avatar a command plays.
#[derive(clap::Args)]
pub struct AvatarChoice {
    /// The avatar: `procedural` (built in) or an avatar file (.safetensors, `persona avatar create`)
    #[arg(long, default_value = "procedural")]
    avatar: String,
    /// Build the avatar from this SMPL-X model file instead (.npz, SMPL-X layout)
    #[arg(long)]
    smplx: Option<PathBuf>,
}

impl AvatarChoice {
    /// The files this choice reads (no output may be one of them).
    pub fn inputs(&self) -> Vec<PathBuf> {
        let file = self.avatar.ends_with(".safetensors").then(|| PathBuf::from(&self.avatar));
        file.into_iter().chain(self.smplx.clone()).collect()
    }

    /// The avatar and its learnables (a new avatar's initial ones).
    pub fn load(&self) -> Result<(Avatar, Learnables)> {
        if self.avatar.ends_with(".safetensors") {
            let (avatar, learn, _) = persona_engine::avatar::file::load(Path::new(&self.avatar), self.smplx.as_deref())?;
            return Ok((avatar, learn));
        }
        let avatar = build_avatar(&self.avatar, self.smplx.as_deref())?;
        let learn = avatar.initial_learnables(Default::default(), 1);
        Ok((avatar, learn))
    }
}

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    avatar: AvatarChoice,
    /// A built-in motion (turntable, arm-raise, punch, kick, dance), a folder of PERSONA
    /// smplx_params/{i}.json frames, or an AMASS-style .npz
    #[arg(long)]
    motion: String,
    /// Frames of a built-in motion
    #[arg(long, default_value_t = 48)]
    frames: usize,
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 512)]
    width: u32,
    #[arg(long, default_value_t = 512)]
    height: u32,
    /// Camera path: fixed, orbit, or motion (a PERSONA folder's own cam_params, whose
    /// camera-space poses are rendered with the frames' intrinsics at --width x --height)
    #[arg(long, default_value = "fixed")]
    camera: CameraPath,
}

/// The avatar a user asked for.
pub fn build_avatar(avatar: &str, smplx: Option<&Path>) -> Result<Avatar> {
    if let Some(p) = smplx {
        let model = BodyModel::read(p)?;
        let parts = parts_from_weights(&model);
        return Ok(Avatar::build(&model, &parts, &[])?);
    }
    anyhow::ensure!(avatar == "procedural", "avatar {avatar:?}: expected `procedural` or an avatar file (.safetensors)");
    let body = procedural_body();
    Ok(Avatar::build(&body.model, &body.parts, &[])?)
}

/// The outputs of `play` into `out`, checked before any work: the frames (an earlier run's
/// frames that this one does not write are removed at the end) and the contact sheet.
pub fn frame_outputs(out: &Path, inputs: &[PathBuf]) -> Result<Outputs> {
    let mut outs = Outputs::new();
    for p in inputs {
        outs.input(p);
    }
    outs.folder(out, &["frame_*.png"])?;
    outs.file(&out.join("contact_sheet.png"))?;
    Ok(outs)
}

/// Renders every frame of `motion`, writes `frame_XXXX.png` and `contact_sheet.png` into `out`
/// (declared in `outs` by `frame_outputs`), all in place at the end.
/// With learnables (an avatar file, or the built-in avatar's initial ones), the deformation
/// network's offsets are applied before skinning.
#[allow(clippy::too_many_arguments)]
pub fn play(dev: &Device, avatar: Avatar, learn: Option<&Learnables>, motion: &Motion, mut outs: Outputs, out: &Path, width: u32, height: u32, camera: CameraPath) -> Result<()> {
    anyhow::ensure!(width > 0 && height > 0 && !motion.is_empty(), "width, height and the motion's length must be positive");
    if camera == CameraPath::Motion && motion.cameras.is_none() {
        anyhow::bail!("{}: --camera motion needs the motion's cameras (cam_params/{{i}}.json beside smplx_optimized/ in a PERSONA folder)", motion.name);
    }
    if motion.frames.iter().any(|f| avatar.expression.ignores(&f.expression)) {
        eprintln!("warning: {} has expression coefficients beyond the body model's {}; those are ignored", motion.name, avatar.expression.count);
    }
    let mut player = Player::with_learnables(dev, avatar, learn, [1.0, 1.0, 1.0])?;
    let count = motion.len();
    let cols = (count as f64).sqrt().ceil() as u32;
    let rows = (count as u32).div_ceil(cols);
    // Thumbnails a quarter of the frame (frames under 4 pixels: full size).
    let scale = if width.min(height) >= 4 { 4u32 } else { 1 };
    let (tw, th) = (width / scale, height / scale);
    let mut sheet = vec![1.0f32; (cols * tw * rows * th * 3) as usize];
    let (t0, mut render_s) = (std::time::Instant::now(), 0.0);
    // Two frames in flight: the next frame renders while this one is written to disk.
    player.set_frames_in_flight(2);
    let submit = |player: &mut Player, i: usize| {
        let cam = match (&motion.cameras, camera) {
            (Some(cams), CameraPath::Motion) => persona_engine::data::maps::render_camera(&persona_engine::scene::Camera { width, height, ..cams[i].clone() }),
            _ => Player::camera(camera, width, height, i, count),
        };
        player.submit(&motion.frames[i], &cam, false).with_context(|| format!("{}: frame {i}", motion.name))
    };
    let t = std::time::Instant::now();
    let mut pending = Some(submit(&mut player, 0)?);
    render_s += t.elapsed().as_secs_f64();
    for i in 0..count {
        let t = std::time::Instant::now();
        let next = if i + 1 < count { Some(submit(&mut player, i + 1)?) } else { None };
        let (fwd, _) = pending.take().unwrap().wait(&mut player).with_context(|| format!("{}: frame {i}", motion.name))?;
        pending = next;
        render_s += t.elapsed().as_secs_f64();
        let img = fwd.images()?;
        outs.write(&out.join(format!("frame_{i:04}.png")), png(width, height, &img.features, None))?;
        let (ox, oy) = ((i as u32 % cols) * tw, (i as u32 / cols) * th);
        for y in 0..th {
            for x in 0..tw {
                for c in 0..3 {
                    let mut acc = 0.0;
                    for dy in 0..scale {
                        for dx in 0..scale {
                            acc += img.features[(((y * scale + dy) * width + x * scale + dx) * 3 + c) as usize];
                        }
                    }
                    sheet[(((oy + y) * cols * tw + ox + x) * 3 + c) as usize] = acc / (scale * scale) as f32;
                }
            }
        }
        eprint!("\rframe {}/{count}", i + 1);
        let _ = std::io::stderr().flush();
    }
    eprintln!();
    outs.write(&out.join("contact_sheet.png"), png(cols * tw, rows * th, &sheet, None))?;
    outs.commit()?;
    println!(
        "{count} frames of {} ({} Gaussians) at {width}x{height} on {}: {:.2} FPS (skinning and render), {:.1} s in all; frames and contact_sheet.png in {}",
        motion.name,
        player.gpu.n,
        dev.info().name,
        count as f64 / render_s,
        t0.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(())
}

/// The most frames a built-in motion may have (each is a PNG on disk).
pub const MAX_FRAMES: usize = 100_000;

/// `--frames` checked: at least one, at most `MAX_FRAMES`.
pub fn check_frames(frames: usize) -> Result<()> {
    anyhow::ensure!((1..=MAX_FRAMES).contains(&frames), "--frames {frames}: expected 1 to {MAX_FRAMES}");
    Ok(())
}

pub fn run(dev: &Device, a: &Args) -> Result<()> {
    check_frames(a.frames)?;
    let mut inputs = a.avatar.inputs();
    if Path::new(&a.motion).exists() {
        inputs.push(PathBuf::from(&a.motion));
    }
    let outs = frame_outputs(&a.out, &inputs)?;
    let motion = load_motion(&a.motion, a.frames)?;
    let (avatar, learn) = a.avatar.load()?;
    play(dev, avatar, Some(&learn), &motion, outs, &a.out, a.width, a.height, a.camera)
}
