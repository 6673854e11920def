//! `persona ablate`: the paper's ablations at a small size, each a full training run from the
//! same initial avatar, scored on the held-out test split and on the photo's view.
use anyhow::Result;
use persona_engine::data::eval::evaluate;
use persona_engine::data::subject::Subject;
use persona_engine::training::avatar::TrainConfig;
use persona_engine::training::run::train_subject;
use persona_engine::Device;
use std::io::Write;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Subject folder (captured, generated_0, generated_1, test)
    subject: PathBuf,
    /// Output folder: table.md, table.json and each variant's eval.json
    #[arg(long)]
    out: PathBuf,
    /// Steps per variant
    #[arg(long, default_value_t = 120)]
    steps: u32,
    /// Times the body mesh is subdivided
    #[arg(long, default_value_t = 0)]
    subdivisions: u32,
    /// A user's SMPL-X model file (default: the procedural body)
    #[arg(long)]
    smplx: Option<PathBuf>,
    /// Also the ablations that need the refined render (geometry/image weight 1/1, 1/0.1,
    /// 1/0.01 and with vs without pose-driven deformation); slow on software Vulkan
    #[arg(long)]
    with_deform: bool,
    /// Use LPIPS-VGG in the image loss (off by default here: it dominates each step on lavapipe)
    #[arg(long)]
    lpips: bool,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// The variants: a name, what the paper compares, and the settings.
fn variants(a: &Args) -> Vec<(&'static str, &'static str, TrainConfig)> {
    // The base render only unless --with-deform asks for the refined render's variants.
    let base = TrainConfig { steps: Some(a.steps), seed: a.seed, deform: false, ..Default::default() };
    let mut v = vec![
        ("default", "the release's settings (balanced, geometry losses, mean and scale offsets)", base.clone()),
        ("no-balance", "each frame once per epoch instead of the photo as often as all generated frames", TrainConfig { balance: false, ..base.clone() }),
        ("no-geometry", "without the depth, normal and segmentation losses", TrainConfig { geometry: false, ..base.clone() }),
        ("means-only", "mean offsets only (log-scales frozen) instead of mean and scale offsets", TrainConfig { lr_log_scales: 0.0, ..base.clone() }),
    ];
    if a.with_deform {
        for (name, w) in [("deform-1/1", 1.0), ("deform-1/0.1", 0.1), ("deform-1/0.01", 0.01)] {
            v.push((name, "the refined render with geometry weight 1 and this image weight", TrainConfig { deform: true, refined_image_weight: w, ..base.clone() }));
        }
    }
    v
}

pub fn run(dev: &Device, a: &Args) -> Result<()> {
    let subject = Subject::open(&a.subject)?;
    if a.out.exists() && std::fs::read_dir(&a.out)?.next().is_some() {
        anyhow::bail!("{}: exists and is not empty; choose a new --out", a.out.display());
    }
    std::fs::create_dir_all(&a.out)?;
    let lpips_alex = persona_engine::passes::lpips::LpipsWeights::load(None, persona_engine::kernels::lpips::LpipsNet::Alex).ok();
    let lpips_vgg = if a.lpips { Some(persona_engine::passes::lpips::LpipsWeights::load(None, persona_engine::kernels::lpips::LpipsNet::Vgg)?) } else { None };
    let (avatar, learn, _) = super::train::initial_avatar(&subject, a.smplx.as_deref(), a.subdivisions, a.seed)?;
    let mut rows = Vec::new();
    for (name, what, cfg) in variants(a) {
        let t0 = std::time::Instant::now();
        let trainer = train_subject(dev, &subject, avatar.clone(), learn.clone(), &cfg, lpips_vgg.clone(), &mut |s, total, r| {
            eprint!("\r{name:<14} {s:>5}/{total} PSNR {:.2} dB", r.psnr);
            let _ = std::io::stderr().flush();
        })?;
        let learned = trainer.learnables()?;
        let held_out = evaluate(dev, avatar.clone(), &learned, subject.split("test"), None, lpips_alex.as_ref(), None)?;
        let photo = evaluate(dev, avatar.clone(), &learned, subject.split("captured"), None, lpips_alex.as_ref(), None)?;
        let dir = a.out.join(name.replace('/', "_"));
        std::fs::create_dir_all(&dir)?;
        persona_engine::io::write_atomic(&dir.join("eval.json"), |f| f.write_all(held_out.to_json().as_bytes()))?;
        let (m, p) = (held_out.mean(), photo.mean());
        eprintln!("\r{name:<14} held-out {:.2} dB, photo {:.2} dB ({:.0} s)", m.psnr, p.psnr, t0.elapsed().as_secs_f64());
        rows.push((name, what, m, p));
    }
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.4}"));
    let mut md = format!("Ablations on {} ({} steps each, {} subdivisions)\n\n| variant | held-out PSNR | SSIM | LPIPS | IoU | photo PSNR | what |\n|---|---:|---:|---:|---:|---:|---|\n", subject.root.display(), a.steps, a.subdivisions);
    for (name, what, m, p) in &rows {
        md += &format!("| {name} | {:.2} | {:.4} | {} | {:.4} | {:.2} | {what} |\n", m.psnr, m.ssim, opt(m.lpips), m.iou, p.psnr);
    }
    let json: Vec<serde_json::Value> = rows.iter().map(|(name, what, m, p)| serde_json::json!({ "variant": name, "what": what, "psnr": m.psnr, "ssim": m.ssim, "lpips_alex": m.lpips, "mask_iou": m.iou, "photo_psnr": p.psnr, "photo_ssim": p.ssim })).collect();
    persona_engine::io::write_atomic(&a.out.join("table.md"), |f| f.write_all(md.as_bytes()))?;
    persona_engine::io::write_atomic(&a.out.join("table.json"), |f| f.write_all(serde_json::Value::Array(json).to_string().as_bytes()))?;
    print!("{md}");
    println!("wrote {} and table.json", a.out.join("table.md").display());
    Ok(())
}
