//! `persona demo`: the built-in demo, with no download and no licensed file.
use anyhow::Result;
use persona_engine::io::image::write_png;
use persona_engine::synth::{body_cloud, orbit_camera};
use persona_engine::{Device, GpuGaussians, RenderSettings, Renderer};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Output folder for frame PNGs and the contact sheet
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    #[arg(long, default_value_t = 24)]
    frames: u32,
    #[arg(long, default_value_t = 512)]
    width: u32,
    #[arg(long, default_value_t = 512)]
    height: u32,
    #[arg(long, default_value_t = 167_000)]
    gaussians: usize,
}

pub fn run(dev: &Device, a: &Args) -> Result<()> {
    anyhow::ensure!(a.frames > 0 && a.width > 0 && a.height > 0, "frames, width and height must be positive");
    std::fs::create_dir_all(&a.out)?;
    let cloud = body_cloud(a.gaussians, 1);
    let g = GpuGaussians::upload(dev, &cloud)?;
    let mut r = Renderer::new(dev)?;
    let mut s = RenderSettings::persona(3);
    s.background = vec![1.0, 1.0, 1.0];
    let cols = (a.frames as f64).sqrt().ceil() as u32;
    let rows = a.frames.div_ceil(cols);
    let (tw, th) = (a.width / 4, a.height / 4);
    let mut sheet = vec![1.0f32; (cols * tw * rows * th * 3) as usize];
    let t0 = std::time::Instant::now();
    let mut gpu_ms = 0.0;
    for f in 0..a.frames {
        let cam = orbit_camera(a.width, a.height, f as f64 / a.frames as f64 * std::f64::consts::TAU);
        let t = std::time::Instant::now();
        r.render(&g, &cam, &s, false)?;
        gpu_ms += t.elapsed().as_secs_f64() * 1e3;
        let img = r.images()?;
        write_png(&a.out.join(format!("frame_{f:04}.png")), a.width, a.height, &img.features, None)?;
        // Box-filtered thumbnail into the contact sheet.
        let (ox, oy) = ((f % cols) * tw, (f / cols) * th);
        for y in 0..th {
            for x in 0..tw {
                for c in 0..3 {
                    let mut acc = 0.0;
                    for dy in 0..4 {
                        for dx in 0..4 {
                            acc += img.features[(((y * 4 + dy) * a.width + x * 4 + dx) * 3 + c) as usize];
                        }
                    }
                    sheet[(((oy + y) * cols * tw + ox + x) * 3 + c) as usize] = acc / 16.0;
                }
            }
        }
        eprint!("\rframe {}/{}", f + 1, a.frames);
    }
    eprintln!();
    let sheet_path = a.out.join("contact_sheet.png");
    write_png(&sheet_path, cols * tw, rows * th, &sheet, None)?;
    println!(
        "{} frames of {} Gaussians at {}x{} on {}: {:.1} FPS rendering ({:.1} s in all); frames and {} in {}",
        a.frames,
        g.n,
        a.width,
        a.height,
        dev.info().name,
        a.frames as f64 * 1e3 / gpu_ms,
        t0.elapsed().as_secs_f64(),
        sheet_path.file_name().unwrap().to_string_lossy(),
        a.out.display()
    );
    Ok(())
}
