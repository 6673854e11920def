//! `persona splat`: render a scene file.
use anyhow::Result;
use persona_engine::io::image::{exr, png};
use persona_engine::io::Outputs;
use persona_engine::io::npz::{Array, Dim, Npz};
use persona_engine::passes::render_bwd::{Cotangents, GpuGradients};
use persona_engine::io::scene::SceneFile;
use persona_engine::{Camera, Device, Gaussians, GpuGaussians, RenderSettings, Renderer};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Scene .npz (means, sigmas, colors, opacities, R, t, fx, fy, cx, cy, width, height,
    /// filter2d, compensation, background), or a 3DGS .ply of isotropic Gaussians
    scene: PathBuf,
    /// Camera JSON for a .ply scene (R, t, focal, princpt[, width, height]); without it, the
    /// framing camera of a standing body
    #[arg(long)]
    camera: Option<PathBuf>,
    /// Image size for a .ply scene when the camera gives none
    #[arg(long, default_value_t = 512)]
    width: u32,
    #[arg(long, default_value_t = 512)]
    height: u32,
    /// Output .npz with rgb [H,W,C], alpha [H,W], depth [H,W] (float32)
    #[arg(long)]
    out: PathBuf,
    /// Also write the colour image as PNG
    #[arg(long)]
    png: Option<PathBuf>,
    /// Also write an OpenEXR with the colour, alpha (A) and depth (Z) channels
    #[arg(long)]
    exr: Option<PathBuf>,
    /// Also differentiate: read cotangents g_rgb [H,W,C], g_alpha [H,W], g_depth [H,W] from the
    /// scene file and write d_means, d_sigmas, d_colors, d_opacities
    #[arg(long)]
    grad: bool,
    /// Bitwise-reproducible gradients (fixed-order sums instead of float atomics); needs --grad
    #[arg(long, requires = "grad")]
    deterministic: bool,
}

/// Gaussians, camera and filters of a scene file: an .npz in the fixture schema, or a 3DGS .ply
/// with a camera from `camera` (or the framing camera) and PERSONA's filters on white.
pub fn read_scene(path: &Path, camera: Option<&Path>, width: u32, height: u32) -> Result<(Gaussians, Camera, RenderSettings)> {
    if path.extension().is_some_and(|e| e == "ply") {
        let g = persona_engine::io::ply::read(path)?;
        let cam = crate::ply::camera(camera, width, height)?;
        let mut s = RenderSettings::persona(3);
        s.background = vec![1.0; 3];
        return Ok((g, cam, s));
    }
    anyhow::ensure!(camera.is_none(), "{}: --camera is for .ply scenes; an .npz scene holds its own", path.display());
    let s = SceneFile::read(path)?;
    Ok((s.gaussians, s.camera, s.settings))
}

pub fn run(dev: &Device, a: &Args) -> Result<()> {
    // Every output is checked before any work and all are written together at the end.
    let mut outs = Outputs::new();
    outs.input(&a.scene);
    if let Some(c) = &a.camera {
        outs.input(c);
    }
    for p in std::iter::once(&a.out).chain(&a.png).chain(&a.exr) {
        outs.file(p)?;
    }
    let scene = if a.scene.extension().is_some_and(|e| e == "ply") {
        anyhow::ensure!(!a.grad, "{}: --grad reads cotangents from an .npz scene", a.scene.display());
        let (gaussians, camera, settings) = read_scene(&a.scene, a.camera.as_deref(), a.width, a.height)?;
        SceneFile { gaussians, camera, settings, npz: Npz::new(&a.scene.display().to_string()) }
    } else {
        anyhow::ensure!(a.camera.is_none(), "{}: --camera is for .ply scenes; an .npz scene holds its own", a.scene.display());
        SceneFile::read(&a.scene)?
    };
    let (w, h, c) = (scene.camera.width, scene.camera.height, scene.gaussians.channels);
    // Cotangents are read (and checked) before anything runs, so bad input writes nothing.
    let cotangents = if a.grad {
        let z = &scene.npz;
        let (hu, wu) = (h as usize, w as usize);
        Some((
            z.f32s("g_rgb", &[Dim::Exactly(hu), Dim::Exactly(wu), Dim::Exactly(c)])?,
            z.f32s("g_alpha", &[Dim::Exactly(hu), Dim::Exactly(wu)])?,
            z.f32s("g_depth", &[Dim::Exactly(hu), Dim::Exactly(wu)])?,
        ))
    } else {
        None
    };
    let g = GpuGaussians::upload(dev, &scene.gaussians)?;
    let mut r = Renderer::new(dev)?;
    let t0 = std::time::Instant::now();
    let fwd = r.render(&g, &scene.camera, &scene.settings, false)?;
    let img = fwd.images()?;
    let mut out = Npz::new(&a.out.display().to_string());
    if let Some((gf, ga, gd)) = &cotangents {
        let cot = Cotangents::upload(dev, w, h, c as u32, gf, ga, gd)?;
        let mut grads = GpuGradients::new(dev, g.n, c as u32)?;
        r.backward(&fwd, &g, &cot, &mut grads, a.deterministic)?;
        let (dm, ds, dop, dc) = grads.read(dev)?;
        let n = g.n as usize;
        out.insert("d_means", Array::from_f32(&[n, 3], &dm));
        out.insert("d_sigmas", Array::from_f32(&[n], &ds));
        out.insert("d_colors", Array::from_f32(&[n, c], &dc));
        out.insert("d_opacities", Array::from_f32(&[n], &dop));
    }
    out.insert("rgb", Array::from_f32(&[h as usize, w as usize, c], &img.features));
    out.insert("alpha", Array::from_f32(&[h as usize, w as usize], &img.alpha));
    out.insert("depth", Array::from_f32(&[h as usize, w as usize], &img.depth));
    // Images and gradients: a non-finite value is refused before anything is written.
    finite_npz(&a.scene, &out)?;
    outs.write(&a.out, |f| out.encode(f))?;
    let rgb3 = rgb_of(&img.features, c);
    if let Some(p) = &a.png {
        outs.write(p, png(w, h, &rgb3, None))?;
    }
    if let Some(p) = &a.exr {
        let px = (w * h) as usize;
        let ch: Vec<Vec<f32>> = (0..3).map(|k| (0..px).map(|i| rgb3[3 * i + k]).collect()).collect();
        outs.write(p, exr(w, h, &[("R", &ch[0]), ("G", &ch[1]), ("B", &ch[2]), ("A", &img.alpha), ("Z", &img.depth)]))?;
    }
    outs.commit()?;
    eprintln!(
        "{}: {} Gaussians, {}x{}, {} intersections, {:.1} ms -> {}",
        a.scene.display(),
        g.n,
        w,
        h,
        fwd.stats.n_isects,
        t0.elapsed().as_secs_f64() * 1e3,
        a.out.display()
    );
    Ok(())
}

/// Refuses to write a non-finite output (finite but huge cotangents can overflow float32 in
/// the backward): the file says which tensor and how many values.
pub fn finite(input: &Path, name: &str, v: &[f32]) -> Result<()> {
    let bad = v.iter().filter(|x| !x.is_finite()).count();
    anyhow::ensure!(bad == 0, "{}: {name}: {bad} of {} values are NaN or infinite (float32 overflow: are the inputs or cotangents near 3e38?); nothing was written", input.display(), v.len());
    Ok(())
}

/// `finite` for every array of an output file.
pub fn finite_npz(input: &Path, z: &Npz) -> Result<()> {
    for (name, a) in &z.arrays {
        let v: Vec<f32> = a.to_f64().iter().map(|&x| x as f32).collect();
        finite(input, name, &v)?;
    }
    Ok(())
}

/// The first three channels as RGB (one channel is shown as grey).
pub fn rgb_of(features: &[f32], c: usize) -> Vec<f32> {
    features.chunks(c).flat_map(|p| if c >= 3 { [p[0], p[1], p[2]] } else { [p[0]; 3] }).collect()
}
