//! `persona body`: run a body model (SMPL-X layout) for checks.
use anyhow::Result;
use persona_engine::body::smplx::{BodyModel, BodyParams};
use persona_engine::io::npz::{Array, Npz};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Body model .npz in the SMPL-X layout
    model: PathBuf,
    /// Parameters .npz: full_pose [55,3], betas, expression, transl [3]
    #[arg(long)]
    params: PathBuf,
    /// Output .npz with vertices [V,3] and joints [55,3] (float64)
    #[arg(long)]
    out: PathBuf,
    /// Skin without the pose correctives (as PERSONA's Gaussians are)
    #[arg(long)]
    no_posedirs: bool,
}

pub fn run(a: &Args) -> Result<()> {
    let model = BodyModel::read(&a.model)?;
    let pz = Npz::read(&a.params)?;
    let params = BodyParams::from_npz(&pz)?;
    let out = model.forward(&params, !a.no_posedirs).map_err(|e| anyhow::anyhow!("{}: {e}", a.params.display()))?;
    let v = model.num_vertices();
    let mut z = Npz::new(&a.out.display().to_string());
    z.insert("vertices", Array::from_f64(&[v, 3], &out.vertices));
    z.insert("joints", Array::from_f64(&[55, 3], &out.joints));
    z.write(&a.out)?;
    eprintln!("{}: {v} vertices posed -> {}", a.model.display(), a.out.display());
    Ok(())
}
