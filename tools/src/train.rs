//! `persona train`: an avatar from a subject (the release's layout or `persona synth`).
use anyhow::{Context, Result};
use persona_engine::avatar::file::{file_hash, save_avatar, BodyIdentity};
use persona_engine::avatar::{Avatar, BodyShape};
use persona_engine::body::procedural::procedural_body;
use persona_engine::body::smplx::BodyModel;
use persona_engine::data::eval::evaluate;
use persona_engine::data::subject::{FrameData, Subject};
use persona_engine::io::image::write_png;
use persona_engine::io::Outputs;
use persona_engine::training::avatar::{schedule, AvatarTrainer, TrainConfig};
use persona_engine::training::plot::training_plot;
use persona_engine::Device;
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Subject folder (captured, generated_0, generated_1, test)
    subject: PathBuf,
    /// The avatar file to write (checkpoints go to the same file, atomically)
    #[arg(long)]
    out: PathBuf,
    /// A user's SMPL-X model file (default: the procedural body)
    #[arg(long)]
    smplx: Option<PathBuf>,
    /// Steps (default: --epochs passes over the balanced frame list; 0 writes the initial avatar)
    #[arg(long)]
    steps: Option<u32>,
    #[arg(long, default_value_t = 5)]
    epochs: u32,
    /// Times the body mesh is subdivided (PERSONA: 2)
    #[arg(long, default_value_t = 2)]
    subdivisions: u32,
    /// Draw each frame once per epoch instead of the photo as often as all generated frames
    #[arg(long)]
    no_balance: bool,
    /// Bitwise-reproducible gradients
    #[arg(long)]
    deterministic: bool,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Write a checkpoint every this many steps (the avatar file and OUT's `.state.safetensors`)
    #[arg(long, default_value_t = 500)]
    checkpoint_every: u32,
    /// Continue from the last checkpoint (bit for bit with --deterministic)
    #[arg(long)]
    resume: bool,
    /// A JSON file overriding training settings (--help lists them)
    #[arg(long, long_help = persona_engine::training::config::settings_help())]
    config: Option<PathBuf>,
    /// Train the base render only, without the paper's refined render through the pose-driven
    /// deformation network (on by default; on software Vulkan the network makes an avatar step
    /// three to five times slower)
    #[arg(long)]
    no_deform: bool,
    /// Train without LPIPS-VGG (on by default when its weights are installed; costly on lavapipe)
    #[arg(long)]
    no_lpips: bool,
}

fn sibling(out: &Path, suffix: &str) -> PathBuf {
    let stem = out.file_stem().and_then(|s| s.to_str()).unwrap_or("avatar");
    out.with_file_name(format!("{stem}{suffix}"))
}

/// The untrained avatar of `subject` on the body model (`smplx`, else the procedural body): the
/// subject's identity applied, colours from its UV images when it has them.
pub fn initial_avatar(subject: &Subject, smplx: Option<&Path>, subdivisions: u32, seed: u64) -> Result<(Avatar, persona_engine::avatar::file::Learnables, BodyIdentity)> {
    let (model, parts, id) = match smplx {
        Some(p) => {
            let model = BodyModel::read(p)?;
            let parts = persona_engine::avatar::parts_from_weights(&model);
            let id = BodyIdentity::Smplx { name: p.file_name().and_then(|s| s.to_str()).unwrap_or_default().to_string(), hash: file_hash(p)? };
            (model, parts, id)
        }
        None => {
            let b = procedural_body();
            (b.model, b.parts, BodyIdentity::Procedural { betas: vec![] })
        }
    };
    // The subject's identity: shape coefficients, joint offsets, and the face offsets when
    // they are per vertex of this model.
    let ident = &subject.identity;
    let vertex_offsets = if ident.face_offset.is_empty() || ident.face_offset.len() == 3 * model.num_vertices() {
        ident.face_offset.clone()
    } else {
        eprintln!("warning: face_offset.json has {} vertices, the body model {}; face offsets are not applied", ident.face_offset.len() / 3, model.num_vertices());
        Vec::new()
    };
    let shape = BodyShape { betas: ident.shape.clone(), vertex_offsets, joint_offsets: ident.joint_offset.clone() };
    let avatar = Avatar::build_shaped(&model, &parts, &shape, subdivisions)?;
    let mut learn = avatar.initial_learnables(Default::default(), seed);
    if let Some(uv) = &subject.uv {
        println!("{}", uv.initialise(&avatar, &mut learn));
    }
    Ok((avatar, learn, id))
}

pub fn run(dev: &Device, a: &Args) -> Result<()> {
    // Checked before any work: the avatar, its state, plot and contact sheet (written one by one
    // as training goes, each atomically) and the evaluation folder (written together at the end).
    let (state, plot, sheet, eval_dir) = (sibling(&a.out, ".state.safetensors"), sibling(&a.out, ".curves.png"), sibling(&a.out, ".contact.png"), sibling(&a.out, ".eval"));
    let inputs: Vec<&Path> = std::iter::once(a.subject.as_path()).chain(a.smplx.as_deref()).chain(a.config.as_deref()).collect();
    Outputs::check(&inputs, &[&a.out, &state, &plot, &sheet])?;
    let mut outs = Outputs::new();
    outs.folder(&eval_dir, &[])?;
    let json = eval_dir.join("eval.json");
    outs.file(&json)?;
    let subject = Subject::open(&a.subject)?;
    for w in &subject.warnings {
        eprintln!("warning: {w}");
    }
    let (avatar, learn, id) = initial_avatar(&subject, a.smplx.as_deref(), a.subdivisions, a.seed)?;
    if subject.splits.iter().flat_map(|s| &s.frames).any(|f| avatar.expression.ignores(&f.smplx.pose.expression)) {
        eprintln!("warning: the subject's frames have expression coefficients beyond the body model's {}; those are ignored (train with the SMPL-X model they were fitted with: --smplx)", avatar.expression.count);
    }
    let mut cfg = TrainConfig { epochs: a.epochs, steps: a.steps, seed: a.seed, deterministic: a.deterministic, balance: !a.no_balance, deform: !a.no_deform, ..Default::default() };
    if let Some(c) = &a.config {
        cfg.apply_file(c)?;
    }
    if cfg.deform && dev.info().kind == "CPU" {
        eprintln!("note: the refined render through the deformation network is on (the paper's); on a CPU Vulkan device its backward dominates each step (--no-deform trains the base render only)");
    }
    let lpips = if a.no_lpips || cfg.lpips_weight == 0.0 {
        None
    } else {
        match persona_engine::passes::lpips::LpipsWeights::load(None, persona_engine::kernels::lpips::LpipsNet::Vgg) {
            Ok(w) => {
                eprintln!("note: LPIPS-VGG is in the image loss (the release's); on software Vulkan it dominates each step (--no-lpips turns it off)");
                Some(w)
            }
            Err(e) => {
                eprintln!("note: training with LPIPS off: {e}");
                None
            }
        }
    };
    let order = schedule(&subject, &cfg);
    let total = order.len() as u32;
    println!("{} Gaussians, {} steps on {} frames", avatar.n, total, subject.splits.iter().map(|s| s.frames.len()).sum::<usize>());
    let save = |l: &persona_engine::avatar::file::Learnables| save_avatar(&a.out, &id, l, &avatar).with_context(|| format!("writing {}", a.out.display()));
    if total == 0 {
        save(&learn)?;
        println!("wrote the initial avatar to {}", a.out.display());
        return Ok(());
    }
    let mut trainer = AvatarTrainer::new(dev, avatar.clone(), learn, &cfg, total, lpips)?;
    let start = if a.resume {
        let s = trainer.resume(&state, total)?;
        println!("resuming at step {s} of {total} from {}", state.display());
        s as usize
    } else {
        0
    };
    let mut cache: HashMap<(usize, usize), FrameData> = HashMap::new();
    let mut cached_bytes = 0usize;
    let (mut psnrs, mut losses, mut last_good) = (Vec::new(), Vec::new(), None);
    let t0 = std::time::Instant::now();
    for (s, &(si, fi)) in order.iter().enumerate().skip(start) {
        let split = &subject.splits[si];
        // Frames are read once and kept while they fit in 2 GiB; the rest are read per step.
        let loaded;
        let data = if let Some(d) = cache.get(&(si, fi)) {
            d
        } else {
            let d = split.load(fi)?;
            let bytes = 64 * d.mask.len();
            if cached_bytes + bytes < 2 << 30 {
                cached_bytes += bytes;
                cache.entry((si, fi)).or_insert(d)
            } else {
                loaded = d;
                &loaded
            }
        };
        let r = match trainer.step(&split.name, &split.frames[fi], data, false) {
            Ok((r, _)) => r,
            Err(e) => {
                let kept = last_good.map_or(String::new(), |s| format!("; the checkpoint of step {s} in {} is kept", a.out.display()));
                return Err(anyhow::anyhow!("step {}: {e}{kept}", s + 1));
            }
        };
        psnrs.push(r.psnr);
        losses.push(r.loss);
        let done = s as u32 + 1;
        if done % 5 == 0 || done == total {
            let rate = (done as usize - start) as f64 / t0.elapsed().as_secs_f64();
            let eta = (total - done) as f64 / rate.max(1e-9);
            let bar = (done as usize * 30) / total as usize;
            eprint!("\r[{}{}] {done}/{total} loss {:.4} ({}) PSNR {:.2} dB {rate:.1} it/s ETA {eta:.0} s ", "#".repeat(bar), " ".repeat(30 - bar), r.loss, r.parts.brief(), r.psnr);
            let _ = std::io::stderr().flush();
        }
        if done % a.checkpoint_every.max(1) == 0 && done < total {
            trainer.save_state(&state, total)?;
            save(&trainer.learnables()?)?;
            last_good = Some(done);
        }
    }
    eprintln!();
    let learned = trainer.learnables()?;
    trainer.save_state(&state, total)?;
    save(&learned)?;
    write_png(&plot, 640, 480, &training_plot(&losses, &psnrs, 640, 480), None)?;
    println!("wrote {} and {} ({:.1} s)", a.out.display(), plot.display(), t0.elapsed().as_secs_f64());
    let lpips = persona_engine::passes::lpips::LpipsWeights::load(None, persona_engine::kernels::lpips::LpipsNet::Alex).ok();
    let report = evaluate(dev, avatar, &learned, subject.split("test"), Some((&mut outs, &eval_dir)), lpips.as_ref(), None)?;
    outs.write(&json, |f| f.write_all(report.to_json().as_bytes()))?;
    outs.commit()?;
    let m = report.mean();
    // The contact sheet: every test frame's render, target and error, one row each.
    let rows: Vec<(u32, u32, Vec<f32>)> = report
        .frames
        .iter()
        .map(|f| persona_engine::io::image::read_rgb(&eval_dir.join(format!("frames/{}.png", f.id))))
        .collect::<persona_engine::Result<_>>()?;
    let (sw, sh) = (rows.iter().map(|r| r.0).max().unwrap_or(1), rows.iter().map(|r| r.1).sum::<u32>().max(1));
    let mut pixels = vec![1.0f32; 3 * (sw * sh) as usize];
    let mut y0 = 0usize;
    for (w, h, rgb) in &rows {
        for y in 0..*h as usize {
            let dst = 3 * ((y0 + y) * sw as usize);
            pixels[dst..dst + 3 * *w as usize].copy_from_slice(&rgb[3 * y * *w as usize..3 * (y + 1) * *w as usize]);
        }
        y0 += *h as usize;
    }
    write_png(&sheet, sw, sh, &pixels, None)?;
    println!("held-out (test split): PSNR {:.2} dB, SSIM {:.4}, mask IoU {:.4}; renders in {}, contact sheet {}", m.psnr, m.ssim, m.iou, eval_dir.join("frames").display(), sheet.display());
    Ok(())
}
