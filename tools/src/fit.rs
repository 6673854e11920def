//! `persona fit`: fit isotropic Gaussians to an image.
use anyhow::Result;
use persona_engine::io::image::{png, read_rgb};
use persona_engine::io::Outputs;
use persona_engine::io::scene::scene_npz;
use persona_engine::training::fit::{FitConfig, Fitter};
use persona_engine::training::plot::psnr_plot;
use persona_engine::Device;
use std::io::Write;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Target image (PNG, or any 8-bit image format)
    target: PathBuf,
    #[arg(long, default_value_t = 20_000)]
    gaussians: usize,
    #[arg(long, default_value_t = 1000)]
    steps: u32,
    /// Output folder: scene.npz (fixture schema), render.png, psnr.png
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Bitwise-reproducible gradients
    #[arg(long)]
    deterministic: bool,
}

pub fn run(dev: &Device, a: &Args) -> Result<()> {
    anyhow::ensure!(a.gaussians > 0 && a.steps > 0, "--gaussians and --steps must be positive");
    // The outputs are checked before training and written together at the end.
    let mut outs = Outputs::new();
    outs.input(&a.target).folder(&a.out, &[])?;
    let (scene, render, plot) = (a.out.join("scene.npz"), a.out.join("render.png"), a.out.join("psnr.png"));
    for p in [&scene, &render, &plot] {
        outs.file(p)?;
    }
    let (w, h, target) = read_rgb(&a.target)?;
    let cfg = FitConfig { gaussians: a.gaussians, steps: a.steps, seed: a.seed, deterministic: a.deterministic, ..Default::default() };
    let mut fit = Fitter::new(dev, &target, w, h, &cfg)?;
    let mut psnr = Vec::with_capacity(a.steps as usize);
    let t0 = std::time::Instant::now();
    for s in 0..a.steps {
        let r = fit.step()?;
        psnr.push(r.psnr);
        if s % 5 == 0 || s + 1 == a.steps {
            let done = (s + 1) as usize * 30 / a.steps as usize;
            eprint!(
                "\r[{}{}] step {}/{} loss {:.4} PSNR {:.2} dB  {:.1} steps/s ",
                "#".repeat(done),
                ".".repeat(30 - done),
                s + 1,
                a.steps,
                r.loss,
                r.psnr,
                (s + 1) as f64 / t0.elapsed().as_secs_f64()
            );
            let _ = std::io::stderr().flush();
        }
    }
    eprintln!();
    let (g, img) = fit.result()?;
    let mse = img.iter().zip(&target).map(|(x, y)| ((x - y) as f64).powi(2)).sum::<f64>() / target.len() as f64;
    let z = scene_npz(&scene.display().to_string(), &g, &fit.camera, &fit.settings);
    outs.write(&scene, |f| z.encode(f))?;
    outs.write(&render, png(w, h, &img, None))?;
    let curve = psnr_plot(&psnr, 640, 360);
    outs.write(&plot, png(640, 360, &curve, None))?;
    outs.commit()?;
    println!(
        "{}: {} Gaussians, {} steps in {:.1} s, final PSNR {:.2} dB; wrote scene.npz, render.png, psnr.png to {}",
        a.target.display(),
        g.len(),
        a.steps,
        t0.elapsed().as_secs_f64(),
        -10.0 * mse.log10(),
        a.out.display()
    );
    Ok(())
}
