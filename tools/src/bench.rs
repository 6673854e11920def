//! `persona bench`: timings with GPU timestamps; `--json` prints one object per run.
use anyhow::Result;
use persona_engine::bench::{bench_ceiling, bench_frame, bench_sort, bench_splat, bench_train_step, BenchReport};
use persona_engine::Device;

#[derive(clap::Subcommand)]
pub enum Which {
    /// The forward render of a body-shaped cloud
    Splat {
        /// Time this scene instead of the body-shaped cloud: an .npz in the fixture schema (its
        /// camera and filters) or a 3DGS .ply (camera from --camera, else the framing camera
        /// at --width x --height), so that the same scene can be timed in another renderer
        #[arg(long)]
        scene: Option<std::path::PathBuf>,
        /// Camera JSON for a .ply scene (R, t, focal, princpt[, width, height])
        #[arg(long)]
        camera: Option<std::path::PathBuf>,
        #[arg(long, default_value_t = 167_000)]
        gaussians: usize,
        #[arg(long, default_value_t = 512)]
        width: u32,
        #[arg(long, default_value_t = 512)]
        height: u32,
        /// Timed frames (after 3 warm-up frames)
        #[arg(long, default_value_t = 20)]
        frames: u32,
        #[arg(long)]
        json: bool,
    },
    /// One training step (forward, L1 + SSIM loss, backward, Adam) on the body-shaped cloud;
    /// with --avatar, an avatar training step on the procedural avatar (skinning and its
    /// backward, image and mask losses; --deform adds the refined render through the network)
    TrainStep {
        #[arg(long)]
        avatar: bool,
        #[arg(long)]
        deform: bool,
        /// With --avatar: a step on the photo (seam map, seam and albedo terms, face_geo and the
        /// 256x256 face patch's terms) instead of a
        /// generated frame
        #[arg(long)]
        photo: bool,
        #[arg(long, default_value_t = 167_000)]
        gaussians: usize,
        #[arg(long, default_value_t = 512)]
        width: u32,
        #[arg(long, default_value_t = 512)]
        height: u32,
        #[arg(long, default_value_t = 10)]
        frames: u32,
        /// Deterministic gradients
        #[arg(long)]
        deterministic: bool,
        #[arg(long)]
        json: bool,
    },
    /// A whole avatar frame: forward kinematics, skinning, normals and the render of the
    /// procedural avatar (at 512x512 and 1024x576 unless a size is given)
    Frame {
        /// Include the pose-driven deformation network (stages deform_pose, deform_norm and
        /// deform_dense, with their GFLOP/s)
        #[arg(long)]
        deform: bool,
        #[arg(long)]
        width: Option<u32>,
        #[arg(long)]
        height: Option<u32>,
        #[arg(long, default_value_t = 20)]
        frames: u32,
        #[arg(long)]
        json: bool,
    },
    /// The device's floating-point ceiling (a peak-FMA microbenchmark); JSON adds `gflops`
    Ceiling {
        #[arg(long, default_value_t = 10)]
        frames: u32,
        #[arg(long)]
        json: bool,
    },
    /// LPIPS forward (both images) and backward (to the rendered one), with GFLOP/s of the
    /// convolutions and their share of the device's ceiling (measured in the same run)
    Lpips {
        /// alex or vgg
        #[arg(long, default_value = "vgg")]
        net: String,
        #[arg(long, default_value_t = 512)]
        width: u32,
        #[arg(long, default_value_t = 512)]
        height: u32,
        #[arg(long, default_value_t = 3)]
        frames: u32,
        /// Converted weights; without the file, random weights of the same shape (the timing
        /// does not depend on the values)
        #[arg(long)]
        weights: Option<std::path::PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Many frames of `animate` at a small size: resident memory and device buffers must stay
    /// flat after warm-up (exits non-zero when they grow)
    Soak {
        #[arg(long, default_value_t = 10_000)]
        frames: usize,
        /// 128 is the smallest size at which no 16x16 tile of the dancing avatar holds more
        /// than a CPU device's 60,000 Gaussians
        #[arg(long, default_value_t = 128)]
        width: u32,
        #[arg(long, default_value_t = 128)]
        height: u32,
        #[arg(long)]
        json: bool,
    },
    /// The deformation network alone: its forward, or with --backward its backward (the
    /// batched path; --plain the first kernel, atomics per parameter; --deterministic the
    /// batched path with the triplane's gradient in a fixed order), with GFLOP/s and the share
    /// of the device's ceiling (measured in the same run)
    Deform {
        /// The full avatar's count by default (the procedural body twice subdivided)
        #[arg(long, default_value_t = 152_000)]
        gaussians: usize,
        #[arg(long)]
        backward: bool,
        #[arg(long)]
        plain: bool,
        #[arg(long)]
        deterministic: bool,
        #[arg(long, default_value_t = 3)]
        frames: u32,
        #[arg(long)]
        json: bool,
    },
    /// The radix sort on random keys
    Sort {
        #[arg(long, default_value_t = 10_000_000)]
        keys: u32,
        /// Key bits (32: full u32 keys)
        #[arg(long, default_value_t = 32)]
        bits: u32,
        #[arg(long, default_value_t = 20)]
        frames: u32,
        #[arg(long)]
        json: bool,
    },
}

fn print(r: &BenchReport, json: bool) {
    if json {
        println!("{}", r.to_json());
    } else {
        print!("{}", r.to_table());
    }
}

pub fn run(dev: &Device, w: &Which) -> Result<()> {
    if !dev.info().timestamps {
        anyhow::bail!("device {} has no compute timestamps; benchmarks need them", dev.info().name);
    }
    match *w {
        Which::Splat { scene: Some(ref path), ref camera, width, height, frames, json, .. } => {
            anyhow::ensure!(frames > 0, "frames must be positive");
            let (g, cam, settings) = crate::splat::read_scene(path, camera.as_deref(), width, height)?;
            print(&persona_engine::bench::bench_scene(dev, &g, &cam, &settings, frames, 3)?, json)
        }
        Which::Splat { gaussians, width, height, frames, json, .. } => {
            anyhow::ensure!(frames > 0 && width > 0 && height > 0, "frames, width and height must be positive");
            print(&bench_splat(dev, gaussians, width, height, frames, 3)?, json)
        }
        Which::TrainStep { avatar: true, deform, photo, width, height, frames, json, .. } => {
            anyhow::ensure!(frames > 0 && width > 0 && height > 0, "frames, width and height must be positive");
            print(&persona_engine::bench::bench_avatar_step(dev, width, height, frames, deform, photo)?, json)
        }
        Which::TrainStep { photo: true, .. } => anyhow::bail!("--photo is for --avatar (the cloud's train step has no photo)"),
        Which::TrainStep { gaussians, width, height, frames, deterministic, json, .. } => {
            anyhow::ensure!(frames > 0 && width > 0 && height > 0, "frames, width and height must be positive");
            print(&bench_train_step(dev, gaussians, width, height, frames, deterministic)?, json)
        }
        Which::Ceiling { frames, json } => {
            anyhow::ensure!(frames > 0, "frames must be positive");
            let (r, gflops) = bench_ceiling(dev, frames)?;
            if json {
                let j = r.to_json();
                println!("{}, \"gflops\": {gflops:.2}}}", &j[..j.len() - 1]);
            } else {
                print!("{}", r.to_table());
                println!("  {gflops:.1} GFLOP/s");
            }
        }
        Which::Frame { deform, width, height, frames, json } => {
            anyhow::ensure!(frames > 0, "frames must be positive");
            let sizes = match (width, height) {
                (Some(w), Some(h)) => vec![(w, h)],
                (None, None) => vec![(512, 512), (1024, 576)],
                _ => anyhow::bail!("give both --width and --height, or neither"),
            };
            for (w, h) in sizes {
                anyhow::ensure!(w > 0 && h > 0, "width and height must be positive");
                let (r, gflops) = bench_frame(dev, w, h, frames, deform)?;
                match (gflops, json) {
                    (Some(g), true) => {
                        let j = r.to_json();
                        println!("{}, \"deform_gflops\": {g:.2}}}", &j[..j.len() - 1]);
                    }
                    (Some(g), false) => {
                        print!("{}", r.to_table());
                        println!("  the network (deform_pose, deform_norm, deform_dense): {g:.1} GFLOP/s");
                    }
                    (None, _) => print(&r, json),
                }
            }
        }
        Which::Lpips { ref net, width, height, frames, ref weights, json } => {
            anyhow::ensure!(frames > 0 && width > 0 && height > 0, "frames, width and height must be positive");
            let net = persona_engine::kernels::lpips::LpipsNet::parse(net).ok_or_else(|| anyhow::anyhow!("--net: expected alex or vgg, found {net:?}"))?;
            use persona_engine::passes::lpips::LpipsWeights;
            let wt = match weights {
                Some(p) => LpipsWeights::load(Some(p), net)?,
                None if LpipsWeights::default_path().exists() => LpipsWeights::load(None, net)?,
                None => {
                    eprintln!("note: no LPIPS weights at {}; timing random weights of the same shape", LpipsWeights::default_path().display());
                    LpipsWeights::random(net, 1)
                }
            };
            let (r, fwd_gflop, bwd_gflop) = persona_engine::bench::bench_lpips(dev, &wt, width, height, frames)?;
            let (_, ceiling) = bench_ceiling(dev, 5)?;
            let ms = |n: &str| r.stage_ms(n).unwrap_or(0.0);
            let rate = |gflop: f64, ms: f64| if ms > 0.0 { gflop / (ms * 1e-3) } else { 0.0 };
            let (f, b) = (rate(fwd_gflop, ms("conv_fwd")), rate(bwd_gflop, ms("conv_bwd")));
            let all = rate(fwd_gflop + bwd_gflop, r.total_ms);
            if json {
                let j = r.to_json();
                println!(
                    "{}, \"net\": \"{}\", \"fwd_gflop\": {fwd_gflop:.3}, \"bwd_gflop\": {bwd_gflop:.3}, \"conv_fwd_gflops\": {f:.3}, \"conv_bwd_gflops\": {b:.3}, \"total_gflops\": {all:.3}, \"ceiling_gflops\": {ceiling:.3}, \"share_of_ceiling\": {:.4}}}",
                    &j[..j.len() - 1],
                    net.name(),
                    all / ceiling
                );
            } else {
                print!("{}", r.to_table());
                println!("  conv_fwd {fwd_gflop:.1} GFLOP at {f:.2} GFLOP/s, conv_bwd {bwd_gflop:.1} GFLOP at {b:.2} GFLOP/s");
                println!("  whole LPIPS {all:.2} GFLOP/s = {:.1}% of the ceiling ({ceiling:.1} GFLOP/s, same run; target 50%)", 100.0 * all / ceiling);
            }
        }
        Which::Deform { gaussians, backward, plain, deterministic, frames, json } => {
            anyhow::ensure!(frames > 0 && gaussians > 0, "frames and gaussians must be positive");
            anyhow::ensure!(backward || !(plain || deterministic), "--plain and --deterministic are for the backward: give --backward too");
            anyhow::ensure!(!(plain && deterministic), "--plain and --deterministic are two backwards: give one");
            let (r, gflop) = persona_engine::bench::bench_deform(dev, gaussians, frames, backward, plain, deterministic)?;
            let (_, ceiling) = bench_ceiling(dev, 5)?;
            let rate = gflop / (r.total_ms * 1e-3);
            let what = if !backward { "forward" } else if plain { "plain backward" } else if deterministic { "deterministic backward" } else { "backward" };
            if json {
                let j = r.to_json();
                println!("{}, \"pass\": \"{what}\", \"gflop\": {gflop:.3}, \"gflops\": {rate:.3}, \"ceiling_gflops\": {ceiling:.3}, \"share_of_ceiling\": {:.4}}}", &j[..j.len() - 1], rate / ceiling);
            } else {
                print!("{}", r.to_table());
                println!("  network {what}: {gflop:.2} GFLOP at {rate:.2} GFLOP/s = {:.1}% of the ceiling ({ceiling:.1} GFLOP/s, same run)", 100.0 * rate / ceiling);
            }
        }
        Which::Soak { frames, width, height, json } => crate::soak::run(dev, frames, width, height, json)?,
        Which::Sort { keys, bits, frames, json } => {
            anyhow::ensure!(frames > 0 && (1..=32).contains(&bits), "frames > 0 and bits in 1..=32");
            let r = bench_sort(dev, keys, bits, frames)?;
            print(&r, json);
            if !json {
                println!("  {:.1} million keys per second", keys as f64 / r.total_ms / 1e3);
            }
        }
    }
    Ok(())
}
