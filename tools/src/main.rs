//! `persona`: the command line of the engine. Arguments, progress, messages and exit codes
//! live here; the algorithms live in `persona-engine`.
mod ablate;
mod animate;
mod avatar;
mod bench;
mod data;
mod body;
mod deform;
mod demo;
mod fit;
mod lpips;
mod ply;
mod soak;
mod splat;
mod train;

use anyhow::Result;
use clap::{Parser, Subcommand};
use persona_engine::{Device, DeviceOptions};

#[derive(Parser)]
#[command(name = "persona", version, about = "Render, animate, train and benchmark PERSONA Gaussian avatars on Vulkan")]
struct Cli {
    /// Vulkan device: index or name substring (default: PERSONA_DEVICE, else the best device)
    #[arg(long, global = true)]
    device: Option<String>,
    /// Turn the Khronos validation layer on (also PERSONA_VALIDATION=1)
    #[arg(long, global = true)]
    validation: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List Vulkan devices and what the engine would miss on each
    Devices,
    /// Render a scene file (fixture schema) to npz, PNG and EXR
    Splat(splat::Args),
    /// Benchmarks with GPU timestamps per stage
    #[command(subcommand)]
    Bench(bench::Which),
    /// Fit isotropic Gaussians to an image (scene.npz, render.png and a PSNR plot)
    Fit(fit::Args),
    /// Create or inspect avatar files (safetensors)
    #[command(subcommand)]
    Avatar(avatar::Which),
    /// Run the deformation network on a case in the fixture schema: offsets and gradients
    Deform(deform::Args),
    /// Pose a body model (SMPL-X layout): vertices and joints to npz
    Body(body::Args),
    /// The built-in demo: the procedural avatar dances; frame PNGs, a contact sheet, FPS
    Demo(demo::Args),
    /// Play a motion on an avatar: frame PNGs and a contact sheet
    Animate(animate::Args),
    /// Write a posed avatar as a standard 3D Gaussian Splatting PLY file
    ExportPly(ply::Args),
    /// Training data in the release's subject layout
    #[command(subcommand)]
    Data(data::Which),
    /// Write a synthetic subject (with its ground-truth avatar) in the release's layout
    Synth(data::SynthArgs),
    /// Train an avatar on a subject: an avatar file, a PSNR plot and held-out scores
    Train(train::Args),
    /// The paper's ablations at a small size: a table of held-out and photo-view scores
    Ablate(ablate::Args),
    /// Score an avatar on a subject's test split: PSNR, SSIM, LPIPS, mask IoU, depth, normals
    Eval(data::EvalArgs),
    /// LPIPS distance (AlexNet or VGG16) between two images, with its gradient
    Lpips(lpips::Args),
}

fn open(cli: &Cli) -> Result<Device> {
    Ok(Device::new(&DeviceOptions { device: cli.device.clone(), validation: cli.validation, ..Default::default() })?)
}

fn devices() -> Result<()> {
    let list = match persona_engine::device::list_devices() {
        Ok(l) => l,
        Err(e @ (persona_engine::Error::NoDriver(_) | persona_engine::Error::NoDevice | persona_engine::Error::Loader(_))) => {
            println!("no Vulkan devices: {e}");
            return Ok(());
        }
        Err(e) => return Err(e.into()),
    };
    if list.is_empty() {
        println!("no Vulkan devices");
    }
    for d in list {
        let i = &d.info;
        println!("{}: {} ({}, Vulkan {}, {})", d.index, i.name, i.kind, i.api_version, i.driver);
        println!(
            "   subgroup size {}, workgroup memory {} KiB, max allocation {} MiB, timestamps {}, vec3 texel buffers {}, fp16 arithmetic {}",
            i.subgroup_size,
            i.max_shared_memory / 1024,
            i.max_allocation >> 20,
            if i.timestamps { "yes" } else { "no" },
            if i.texel_vec3 { "yes" } else { "no" },
            if i.float16 { "yes" } else { "no" }
        );
        if d.missing.is_empty() {
            println!("   usable: bufferDeviceAddress, scalarBlockLayout, shaderInt64 present");
        } else {
            println!("   NOT usable, missing: {}", d.missing.join(", "));
        }
    }
    Ok(())
}

/// A reader that closes stdout early (`persona devices | head -n 1`) ends the command quietly,
/// as it would for any Unix tool: Rust ignores SIGPIPE, so `println!` would otherwise panic
/// with "failed printing to stdout: Broken pipe". Every other panic keeps the default report.
fn quiet_on_closed_stdout() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let msg = info.payload().downcast_ref::<String>().map(String::as_str).or_else(|| info.payload().downcast_ref::<&str>().copied()).unwrap_or("");
        if msg.starts_with("failed printing to stdout") && msg.contains("Broken pipe") {
            std::process::exit(0);
        }
        default(info);
    }));
}

fn main() {
    quiet_on_closed_stdout();
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Devices => devices(),
        Command::Body(a) => body::run(a),
        Command::Avatar(w) => avatar::run(w),
        Command::Deform(a) => open(&cli).and_then(|d| deform::run(&d, a)),
        Command::Splat(a) => open(&cli).and_then(|d| splat::run(&d, a)),
        Command::Bench(w) => open(&cli).and_then(|d| bench::run(&d, w)),
        Command::Demo(a) => open(&cli).and_then(|d| demo::run(&d, a)),
        Command::Animate(a) => open(&cli).and_then(|d| animate::run(&d, a)),
        Command::ExportPly(a) => open(&cli).and_then(|d| ply::run(&d, a)),
        Command::Fit(a) => open(&cli).and_then(|d| fit::run(&d, a)),
        Command::Data(w) => data::check(w),
        Command::Synth(a) => open(&cli).and_then(|d| data::synth(&d, a)),
        Command::Train(a) => open(&cli).and_then(|d| train::run(&d, a)),
        Command::Ablate(a) => open(&cli).and_then(|d| ablate::run(&d, a)),
        Command::Eval(a) => open(&cli).and_then(|d| data::eval(&d, a)),
        Command::Lpips(a) => open(&cli).and_then(|d| lpips::run(&d, a)),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
    // With validation on, a message from the layer fails the command (CI allows none).
    let seen = persona_engine::device::validation_message_count();
    if seen > 0 {
        eprintln!("error: the Vulkan validation layer reported {seen} message(s) (above)");
        std::process::exit(2);
    }
}
