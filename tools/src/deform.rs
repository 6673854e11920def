//! `persona deform`: run the deformation network on a case in the fixture schema
//! (`../shared/fixtures/mlp/README.md`): offsets on the GPU (fast path) and the gradients of
//! `sum(g_offset * offset)` on the GPU (`deform_bwd`).
use anyhow::Result;
use persona_engine::io::npz::{Array, Dim, Npz};
use persona_engine::kernels::net::{DeformNet, POSE_JOINTS};
use persona_engine::math::pose_6d;
use persona_engine::passes::deform::GpuDeformNet;
use persona_engine::{Buffer, Device};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Case .npz: triplane, points, body_pose, dominant_joint, ring_mask, W{i}, b{i}, gn_gamma{i}, gn_beta{i}, g_offset
    case: PathBuf,
    /// Output .npz: offset and every d_* gradient (float32)
    #[arg(long)]
    out: PathBuf,
}

pub fn run(dev: &Device, a: &Args) -> Result<()> {
    persona_engine::io::Outputs::check(&[&a.case], &[&a.out])?;
    let z = Npz::read(&a.case)?;
    let file = z.file.clone();
    let tp = z.get("triplane", &[Dim::Exactly(3), Dim::Any, Dim::Any, Dim::Any])?.shape.clone();
    let (c, r) = (tp[1], tp[2]);
    anyhow::ensure!(tp[3] == r, "{file}: triplane: expected square planes [3,C,R,R], found {tp:?}");
    let n = z.get("points", &[Dim::Any, Dim::Exactly(3)])?.shape[0];
    let mut layers = Vec::new();
    let mut norms = Vec::new();
    let mut fan_in = 3 * c + 6 * POSE_JOINTS;
    let mut l = 0;
    while z.has(&format!("W{l}")) {
        let h = z.get(&format!("W{l}"), &[Dim::Any, Dim::Exactly(fan_in)])?.shape[0];
        anyhow::ensure!(h > 0, "{file}: W{l}: a layer of width 0; expected at least one output");
        layers.push((z.f64s(&format!("W{l}"), &[Dim::Exactly(h), Dim::Exactly(fan_in)])?, z.f64s(&format!("b{l}"), &[Dim::Exactly(h)])?));
        if z.has(&format!("gn_gamma{l}")) {
            norms.push((z.f64s(&format!("gn_gamma{l}"), &[Dim::Exactly(h)])?, z.f64s(&format!("gn_beta{l}"), &[Dim::Exactly(h)])?));
        }
        fan_in = h;
        l += 1;
    }
    anyhow::ensure!(l >= 2 && fan_in == 3 && norms.len() == l - 1, "{file}: expected W0..W{{L}} ending in 3 outputs with gn_gamma/gn_beta for every hidden layer");
    let net = DeformNet { triplane: z.f64s("triplane", &[Dim::Exactly(3), Dim::Exactly(c), Dim::Exactly(r), Dim::Exactly(r)])?, channels: c, res: r, layers, norms };
    let points = z.f64s("points", &[Dim::Exactly(n), Dim::Exactly(3)])?;
    let dominant_raw = z.get("dominant_joint", &[Dim::Exactly(n)])?.to_f64();
    if let Some(d) = dominant_raw.iter().find(|&&d| !(d >= 0.0 && d <= POSE_JOINTS as f64 && d.fract() == 0.0)) {
        anyhow::bail!("{file}: dominant_joint: expected integers in 0..=21, found {d}");
    }
    let dominant: Vec<usize> = dominant_raw.iter().map(|&d| d as usize).collect();
    let ring_flat = z.get("ring_mask", &[Dim::Exactly(22), Dim::Exactly(21)])?.to_f64();
    if let Some(x) = ring_flat.iter().find(|&&x| x != 0.0 && x != 1.0) {
        anyhow::bail!("{file}: ring_mask: expected 0 or 1, found {x}");
    }
    let ring: Vec<[u8; POSE_JOINTS]> = (0..22).map(|j| std::array::from_fn(|k| (ring_flat[j * 21 + k] != 0.0) as u8)).collect();
    let pose6 = pose_6d(&z.f64s("body_pose", &[Dim::Exactly(21), Dim::Exactly(3)])?);
    let g_offset = if z.has("g_offset") { Some(z.f64s("g_offset", &[Dim::Exactly(n), Dim::Exactly(3)])?) } else { None };

    let g = GpuDeformNet::upload(dev, &net, &ring)?;
    let pts: Vec<f32> = points.iter().map(|&x| x as f32).collect();
    let dom: Vec<u32> = dominant.iter().map(|&d| d as u32).collect();
    let (pb, db) = (Buffer::from_slice(dev, "points", &pts)?, Buffer::from_slice(dev, "dominant", &dom)?);
    let h_tri = Buffer::new(dev, "h_tri", n as u64 * g.hidden as u64 * 4)?;
    let offsets = Buffer::new(dev, "offsets", n as u64 * 12)?;
    g.set_pose(dev, &pose6)?;
    let mut rec = dev.recorder()?;
    g.record_triplane(&mut rec, &pb, &h_tri, n as u32)?;
    g.record_frame(&mut rec, &h_tri, &db, &offsets, n as u32)?;
    rec.submit()?;
    let mut out = Npz::new(&a.out.display().to_string());
    out.insert("offset", Array::from_f32(&[n, 3], &offsets.read_vec::<f32>(dev, 3 * n)?));
    if let Some(go) = g_offset {
        let gob = Buffer::from_slice(dev, "g_offset", &go.iter().map(|&x| x as f32).collect::<Vec<f32>>())?;
        let grads = g.gradients(dev, n as u32)?;
        let mut rec = dev.recorder()?;
        g.record_backward(&mut rec, &pb, &db, &gob, &grads, dev.info().float_atomics)?;
        rec.submit()?;
        let gr = g.read_gradients(dev, &grads)?;
        out.insert("d_triplane", Array::from_f32(&[3, c, r, r], &gr.triplane));
        for (i, (dw, dbias)) in gr.layers.iter().enumerate() {
            out.insert(&format!("d_W{i}"), Array::from_f32(&[dbias.len(), dw.len() / dbias.len()], dw));
            out.insert(&format!("d_b{i}"), Array::from_f32(&[dbias.len()], dbias));
        }
        for (i, (dg, dbeta)) in gr.norms.iter().enumerate() {
            out.insert(&format!("d_gn_gamma{i}"), Array::from_f32(&[dg.len()], dg));
            out.insert(&format!("d_gn_beta{i}"), Array::from_f32(&[dbeta.len()], dbeta));
        }
        out.insert("d_body_pose6d", Array::from_f32(&[21, 6], &gr.pose6d));
    }
    crate::splat::finite_npz(&a.case, &out)?;
    out.write(&a.out)?;
    eprintln!("{}: {n} points -> {}", a.case.display(), a.out.display());
    Ok(())
}
