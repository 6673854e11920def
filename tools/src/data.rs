//! `persona data check`, `persona synth` and `persona eval`: training data in the release's
//! subject layout.
use persona_engine::training::pose_fit::PoseFitConfig;
use anyhow::Result;
use persona_engine::avatar::file::load;
use persona_engine::data::eval::evaluate;
use persona_engine::data::subject::{open_split, Subject};
use persona_engine::data::synth::{write_subject, SynthSize};
use persona_engine::kernels::lpips::LpipsNet;
use persona_engine::passes::lpips::LpipsWeights;
use persona_engine::Device;
use std::io::Write;
use persona_engine::io::Outputs;
use std::path::PathBuf;

#[derive(clap::Subcommand)]
pub enum Which {
    /// Check a subject folder and print a summary (frames per split, sizes, maps)
    Check {
        subject: PathBuf,
    },
}

#[derive(clap::Args)]
pub struct SynthArgs {
    /// Output subject folder (must not exist)
    #[arg(long)]
    out: PathBuf,
    /// tiny (CI), small, or full (the paper's size)
    #[arg(long, default_value = "tiny")]
    size: SynthSize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

#[derive(clap::Args)]
pub struct EvalArgs {
    /// Avatar file (safetensors)
    avatar: PathBuf,
    /// A split folder of a subject, usually SUBJECT/test
    split: PathBuf,
    /// Output folder: eval.json and frames/{i}.png (render, target, error)
    #[arg(long)]
    out: PathBuf,
    /// The SMPL-X model file the avatar was built from (not needed for the procedural body)
    #[arg(long)]
    smplx: Option<PathBuf>,
    /// LPIPS weights (default: PERSONA_LPIPS_WEIGHTS, else ~/.cache/persona/lpips.safetensors)
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Refit each frame's SMPL-X pose with the avatar frozen before scoring it (the release's
    /// protocol)
    #[arg(long)]
    fit_poses: bool,
    /// Adam steps per frame for --fit-poses
    #[arg(long, default_value_t = PoseFitConfig::default().steps)]
    fit_steps: u32,
    /// Adam's learning rate for --fit-poses (hands: a tenth)
    #[arg(long, default_value_t = PoseFitConfig::default().lr)]
    fit_lr: f64,
}

pub fn check(w: &Which) -> Result<()> {
    let Which::Check { subject } = w;
    let s = Subject::open(subject)?;
    print!("{}", s.summary());
    Ok(())
}

pub fn synth(dev: &Device, a: &SynthArgs) -> Result<()> {
    let t0 = std::time::Instant::now();
    let n = write_subject(dev, &a.out, a.size, a.seed, &mut |split, i, count| {
        eprint!("\r{split:<12} {:>4}/{count}", i + 1);
        let _ = std::io::stderr().flush();
    })?;
    eprintln!();
    println!("{}: {n} frames ({:?}, seed {}) in {:.1} s; ground truth in ground_truth.safetensors", a.out.display(), a.size, a.seed, t0.elapsed().as_secs_f64());
    Ok(())
}

pub fn eval(dev: &Device, a: &EvalArgs) -> Result<()> {
    // The folder's outputs are checked first and written together at the end.
    let mut outs = Outputs::new();
    outs.input(&a.avatar).input(&a.split);
    for p in a.smplx.iter().chain(&a.weights) {
        outs.input(p);
    }
    outs.folder(&a.out, &[])?;
    let json = a.out.join("eval.json");
    outs.file(&json)?;
    let (avatar, learn, _) = load(&a.avatar, a.smplx.as_deref())?;
    let (split, warnings) = open_split(&a.split)?;
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    let weights = match LpipsWeights::load(a.weights.as_deref(), LpipsNet::Alex) {
        Ok(w) => Some(w),
        Err(e) => {
            eprintln!("warning: {e}; LPIPS is left out");
            None
        }
    };
    let report = evaluate(dev, avatar, &learn, &split, Some((&mut outs, &a.out)), weights.as_ref(), a.fit_poses.then_some(PoseFitConfig { steps: a.fit_steps, lr: a.fit_lr }))?;
    outs.write(&json, |f| f.write_all(report.to_json().as_bytes()))?;
    outs.commit()?;
    print!("{}", report.table());
    for n in &report.notes {
        println!("note: {n}");
    }
    println!("wrote {}", a.out.join("eval.json").display());
    Ok(())
}
