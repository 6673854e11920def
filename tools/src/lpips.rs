//! `persona lpips`: the LPIPS distance between two images (and its gradient), or a case in the
//! fixture schema.
use anyhow::{bail, Context, Result};
use persona_engine::io::image::read_rgb;
use persona_engine::io::npz::{Array, Dim, Npz};
use persona_engine::kernels::lpips::LpipsNet;
use persona_engine::passes::lpips::{Lpips, LpipsWeights};
use persona_engine::Device;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Two images (A B), or one case .npz in the fixture schema (`net`, `rendered`, `target`)
    #[arg(num_args = 1..=2, required = true)]
    inputs: Vec<PathBuf>,
    /// Backbone: alex (the paper's metric) or vgg (the trainer's loss); a case's `net` otherwise
    #[arg(long)]
    net: Option<String>,
    /// Converted weights (default: PERSONA_LPIPS_WEIGHTS, else ~/.cache/persona/lpips.safetensors)
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Two images: also write d LPIPS / d A as `d_rendered` [3,H,W] (with `lpips`) to this npz
    #[arg(long)]
    grad: Option<PathBuf>,
    /// A case: where to write `lpips` and `d_rendered`
    #[arg(long)]
    out: Option<PathBuf>,
}

fn parse_net(s: &str, what: &str) -> Result<LpipsNet> {
    LpipsNet::parse(s).with_context(|| format!("{what}: unknown LPIPS network {s:?} (expected alex or vgg)"))
}

fn chw(hwc: &[f32], px: usize) -> Vec<f32> {
    (0..3 * px).map(|i| hwc[(i % px) * 3 + i / px]).collect()
}

fn hwc(chw: &[f32], px: usize) -> Vec<f32> {
    (0..3 * px).map(|i| chw[(i % 3) * px + i / 3]).collect()
}

fn write(path: &Path, value: f32, grad: &[f32], h: u32, w: u32) -> Result<()> {
    let mut z = Npz::new(&path.display().to_string());
    z.insert("lpips", Array::from_f64(&[], &[value as f64]));
    z.insert("d_rendered", Array::from_f32(&[3, h as usize, w as usize], &chw(grad, (w * h) as usize)));
    crate::splat::finite_npz(path, &z)?;
    Ok(z.write(path)?)
}

pub fn run(dev: &Device, a: &Args) -> Result<()> {
    let (net, (w, h, x, y), out) = match &a.inputs[..] {
        [p, q] => {
            if a.out.is_some() {
                bail!("--out is for a case file; with two images use --grad OUT.npz");
            }
            let (wa, ha, x) = read_rgb(p)?;
            let (wb, hb, y) = read_rgb(q)?;
            if (wa, ha) != (wb, hb) {
                bail!("{} is {wa}x{ha} but {} is {wb}x{hb}: LPIPS compares images of one size", p.display(), q.display());
            }
            let net = parse_net(a.net.as_deref().unwrap_or("alex"), "--net")?;
            (net, (wa, ha, x, y), a.grad.clone())
        }
        [case] => {
            let Some(out) = a.out.clone() else { bail!("a case file needs --out OUT.npz") };
            let z = Npz::read(case)?;
            let net = match &a.net {
                Some(n) => parse_net(n, "--net")?,
                None => parse_net(z.string("net")?, &format!("{}: net", case.display()))?,
            };
            let s = z.get("rendered", &[Dim::Exactly(3), Dim::Any, Dim::Any])?.shape.clone();
            let dims = [Dim::Exactly(3), Dim::Exactly(s[1]), Dim::Exactly(s[2])];
            let px = s[1] * s[2];
            let (x, y) = (hwc(&z.f32s("rendered", &dims)?, px), hwc(&z.f32s("target", &dims)?, px));
            (net, (s[2] as u32, s[1] as u32, x, y), Some(out))
        }
        _ => unreachable!("clap takes one or two inputs"),
    };
    let inputs: Vec<&Path> = a.inputs.iter().map(|p| p.as_path()).chain(a.weights.as_deref()).collect();
    persona_engine::io::Outputs::check(&inputs, &out.iter().map(|p| p.as_path()).collect::<Vec<_>>())?;
    let weights = LpipsWeights::load(a.weights.as_deref(), net)?;
    let lp = Lpips::new(dev, &weights, w, h)?;
    let (value, grad) = lp.compute(&x, &y, out.is_some())?;
    println!("LPIPS-{} = {value:.6}", net.name());
    if let (Some(path), Some(g)) = (out, grad) {
        write(&path, value, &g, h, w)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
