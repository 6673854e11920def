//! `persona avatar`: create and inspect avatar files.
use anyhow::Result;
use persona_engine::avatar::file::{file_hash, load, save, BodyIdentity};
use persona_engine::avatar::network::DeformConfig;
use std::path::PathBuf;

#[derive(clap::Subcommand)]
pub enum Which {
    /// Build an avatar (the procedural body, or --smplx FILE) and write its file
    Create {
        #[arg(long)]
        out: PathBuf,
        /// Build from this SMPL-X model file
        #[arg(long)]
        smplx: Option<PathBuf>,
        /// Seed of the deformation network's initial weights
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Print what an avatar file holds
    Info {
        file: PathBuf,
        #[arg(long)]
        smplx: Option<PathBuf>,
    },
}

pub fn run(w: &Which) -> Result<()> {
    match w {
        Which::Create { out, smplx, seed } => {
            persona_engine::io::Outputs::check(&smplx.iter().map(|p| p.as_path()).collect::<Vec<_>>(), &[out])?;
            let avatar = super::animate::build_avatar("procedural", smplx.as_deref())?;
            let id = match smplx {
                Some(p) => BodyIdentity::Smplx { name: p.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default(), hash: file_hash(p)? },
                None => BodyIdentity::Procedural { betas: vec![] },
            };
            let learn = avatar.initial_learnables(DeformConfig::default(), *seed);
            save(out, &id, &learn)?;
            println!("{}: {} Gaussians, body {id:?}", out.display(), avatar.n);
        }
        Which::Info { file, smplx } => {
            let (avatar, learn, id) = load(file, smplx.as_deref())?;
            let c = learn.net.config;
            println!("{}: {} Gaussians; body {id:?}", file.display(), avatar.n);
            println!("  triplane 3 x {} x {} x {}; network {}-{}x{}-3", c.channels, c.res, c.res, 3 * c.channels + 126, c.hidden, c.hidden_layers);
        }
    }
    Ok(())
}
