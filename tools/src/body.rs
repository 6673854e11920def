//! `persona body`: run a body model (SMPL-X layout) for checks.
use anyhow::Result;
use persona_engine::body::smplx::{BodyModel, BodyParams};
use persona_engine::io::npz::{Array, Npz};
use std::path::PathBuf;

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Args {
    #[command(subcommand)]
    sub: Option<Sub>,
    /// Body model .npz in the SMPL-X layout
    model: Option<PathBuf>,
    /// Parameters .npz: full_pose [55,3], betas, expression, transl [3]
    #[arg(long)]
    params: Option<PathBuf>,
    /// Output .npz with vertices [V,3] and joints [55,3] (float64)
    #[arg(long)]
    out: Option<PathBuf>,
    /// Skin without the pose correctives (as PERSONA's Gaussians are)
    #[arg(long)]
    no_posedirs: bool,
}

#[derive(clap::Subcommand)]
enum Sub {
    /// Write the built-in procedural body in the SMPL-X npz layout
    Export {
        #[arg(long)]
        out: PathBuf,
        /// Height factor (1: 1.7 m)
        #[arg(long, default_value_t = 1.0)]
        height: f64,
        /// Girth factor
        #[arg(long, default_value_t = 1.0)]
        build: f64,
    },
}

fn export(out: &std::path::Path, height: f64, build: f64) -> Result<()> {
    use persona_engine::body::procedural::{procedural_body, to_npz};
    anyhow::ensure!(height > 0.3 && height < 3.0 && build > 0.3 && build < 3.0, "--height and --build are factors around 1 (0.3 to 3)");
    persona_engine::io::Outputs::check(&[], &[out])?;
    let mut body = procedural_body();
    // Bake the shape into the template (its blend shapes are 10% per unit).
    body.model.v_template = body.model.shaped(&[(height - 1.0) / 0.1, (build - 1.0) / 0.1], &[])?;
    to_npz(&body, &out.display().to_string()).write(out)?;
    eprintln!("procedural body: {} vertices, {} triangles -> {}", body.model.num_vertices(), body.model.faces.len() / 3, out.display());
    Ok(())
}

pub fn run(a: &Args) -> Result<()> {
    if let Some(Sub::Export { out, height, build }) = &a.sub {
        return export(out, *height, *build);
    }
    let (Some(model_path), Some(params_path), Some(out_path)) = (&a.model, &a.params, &a.out) else {
        anyhow::bail!("usage: persona body MODEL.npz --params P.npz --out OUT.npz [--no-posedirs], or persona body export --out FILE");
    };
    persona_engine::io::Outputs::check(&[model_path, params_path], &[out_path])?;
    let model = BodyModel::read(model_path)?;
    let pz = Npz::read(params_path)?;
    let params = BodyParams::from_npz(&pz)?;
    let out = model.forward(&params, !a.no_posedirs).map_err(|e| anyhow::anyhow!("{}: {e}", params_path.display()))?;
    let v = model.num_vertices();
    let mut z = Npz::new(&out_path.display().to_string());
    z.insert("vertices", Array::from_f64(&[v, 3], &out.vertices));
    z.insert("joints", Array::from_f64(&[55, 3], &out.joints));
    z.write(out_path)?;
    eprintln!("{}: {v} vertices posed -> {}", model_path.display(), out_path.display());
    Ok(())
}

