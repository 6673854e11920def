//! The part renders' pieces (the release's hand and eye masks, hand TV): the TV and mask terms
//! against `../shared/fixtures/losses/hand_tv_*` and `hand_mask_*`, `mesh_mask` against its
//! twin on random triangles, `gather_rows` both ways, and a whole `PartRender` against the same
//! pieces composed by hand (the subset rendered directly, its cotangents from the CPU twins).
use persona_engine::io::npz::{Dim, Npz};
use persona_engine::kernels::cpu::mesh_mask::{gather_rows, mesh_mask, scatter_add_rows, tv_loss};
use persona_engine::passes::loss::{Channels, Loss, LossKind, LossTerm};
use persona_engine::passes::part_mask::{PartRender, PartWeights};
use persona_engine::passes::render_bwd::{Cotangents, GpuGradients};
use persona_engine::{Buffer, Camera, Device, Forward, GpuGaussians, Renderer, RenderSettings};
use persona_tests::{assert_clean, device, fixture, layouts, random_scene, rel_err_norm, Rng, SceneKind};

fn read(case: &str) -> Option<Npz> {
    Some(Npz::read(&fixture(&format!("losses/{case}.npz"))?).unwrap())
}

/// An empty frame of `w` x `h` whose colour and alpha are then overwritten (what losses read).
fn frame(dev: &Device, w: usize, h: usize, rgb: &[f32], alpha: &[f32]) -> Forward {
    let empty = persona_engine::Gaussians { channels: 3, ..Default::default() };
    let g = GpuGaussians::upload(dev, &empty).unwrap();
    let mut r = Renderer::new(dev).unwrap();
    let f = r.render(&g, &Camera::framing(w as u32, h as u32), &RenderSettings::persona(3), false).unwrap();
    f.overwrite_features(rgb).unwrap();
    f.alpha.write(dev, 0, bytemuck_f32(alpha)).unwrap();
    f
}

fn bytemuck_f32(v: &[f32]) -> &[u8] {
    persona_engine::kernels::bytemuck_cast(v)
}

/// Channel `k`'s plane of a [C,H,W] array, or three planes from `k` as [H,W,3].
fn plane(v: &[f64], k: usize, px: usize) -> Vec<f32> {
    v[k * px..(k + 1) * px].iter().map(|&x| x as f32).collect()
}

fn rgb_hwc(v: &[f64], first: usize, px: usize) -> Vec<f32> {
    (0..3 * px).map(|e| v[(first + e % 3) * px + e / 3] as f32).collect()
}

#[test]
fn hand_tv_and_mask_match_the_fixtures() {
    let dev = device();
    for size in ["24x32", "64x48"] {
        let Some(z) = read(&format!("hand_tv_{size}")) else { return };
        let img = z.f64s("img_hand_f64", &[Dim::Exactly(6), Dim::Any, Dim::Any]).unwrap();
        let shape = z.get("img_hand", &[Dim::Exactly(6), Dim::Any, Dim::Any]).unwrap().shape.clone();
        let (h, w) = (shape[1], shape[2]);
        let px = h * w;
        let alpha = z.f64s("mask_hand_f64", &[Dim::Exactly(2), Dim::Exactly(h), Dim::Exactly(w)]).unwrap();
        let m: Vec<f64> = (0..6 * px).map(|e| (alpha[(e / (3 * px)) * px + e % px] > 0.9) as u8 as f64).collect();
        let tv_mask = z.get("tv_mask", &[Dim::Exactly(6), Dim::Exactly(h), Dim::Exactly(w)]).unwrap().to_f64();
        assert_eq!(m, tv_mask, "{size}: the mask is alpha > 0.9");
        let want = z.scalar_f64("loss").unwrap();
        let d_want = z.f64s("d_img_hand", &[Dim::Exactly(6), Dim::Exactly(h), Dim::Exactly(w)]).unwrap();
        let (loss, grad) = tv_loss(&img, &m, 6, h, w);
        assert!((loss - want).abs() <= 1e-9 * want.abs(), "{size}: twin {loss} vs {want}");
        assert!(rel_err_norm(&grad, &d_want) < 1e-9, "{size}: twin gradient");

        // On the GPU one hand per render: each term is the mean over its 3 channels, the
        // release's over 6 is their average, and so is its gradient (halved).
        let mut total = 0.0;
        for hand in 0..2 {
            let f = frame(&dev, w, h, &rgb_hwc(&img, 3 * hand, px), &plane(&alpha, hand, px));
            let term = LossTerm { kind: LossKind::Tv { threshold: 0.9 }, channels: Channels::Features { first: 0, count: 3 }, target: f.alpha.clone(), weight: 3.0 };
            let loss = Loss::new(&dev, w as u32, h as u32, vec![term]).unwrap();
            let cot = Cotangents::new(&dev, w as u32, h as u32, 3).unwrap();
            let mut rec = dev.recorder().unwrap();
            loss.record(&mut rec, &f, &cot).unwrap();
            rec.submit().unwrap();
            total += loss.values().unwrap()[0] as f64 / 2.0;
            let g: Vec<f32> = cot.features.read_vec(&dev, 3 * px).unwrap();
            let got: Vec<f64> = (0..3 * px).map(|e| g[(e % px) * 3 + e / px] as f64 / 3.0 / 2.0).collect();
            let e = rel_err_norm(&got, &d_want[3 * hand * px..3 * (hand + 1) * px]);
            assert!(e < 1e-4, "{size}: GPU TV gradient of hand {hand}: {e:.3e}");
        }
        assert!((total - want).abs() < 1e-5 * want.abs(), "{size}: GPU TV {total} vs {want}");

        let z = read(&format!("hand_mask_{size}")).unwrap();
        let dims = [Dim::Exactly(2), Dim::Exactly(h), Dim::Exactly(w)];
        let (mask, mesh) = (z.f64s("mask_hand_f64", &dims).unwrap(), z.f64s("mask_hand_mesh_f64", &dims).unwrap());
        let d_want = z.f64s("d_mask_hand", &dims).unwrap();
        let want = z.scalar_f64("loss").unwrap();
        let mut total = 0.0;
        for hand in 0..2 {
            let f = frame(&dev, w, h, &vec![0.0; 3 * px], &plane(&mask, hand, px));
            let target = Buffer::from_slice(&dev, "mesh", &plane(&mesh, hand, px)).unwrap();
            let loss = Loss::new(&dev, w as u32, h as u32, vec![LossTerm { kind: LossKind::L1 { weight: None, mask: None }, channels: Channels::Alpha, target, weight: 1.0 }]).unwrap();
            let cot = Cotangents::new(&dev, w as u32, h as u32, 3).unwrap();
            let mut rec = dev.recorder().unwrap();
            loss.record(&mut rec, &f, &cot).unwrap();
            rec.submit().unwrap();
            total += loss.values().unwrap()[0] as f64 / 2.0;
            let got: Vec<f64> = cot.alpha.read_vec::<f32>(&dev, px).unwrap().iter().map(|&g| g as f64 / 2.0).collect();
            assert!(rel_err_norm(&got, &d_want[hand * px..(hand + 1) * px]) < 1e-5, "{size}: GPU hand-mask gradient of hand {hand}");
        }
        assert!((total - want).abs() < 1e-5 * want.abs(), "{size}: GPU hand mask {total} vs {want}");
    }
    assert_clean(&dev);
}

/// Random triangles: small and large, partly outside the image, partly behind the camera, both
/// windings, degenerate; the GPU's coverage equals the twin's except within 1e-3 px of an edge.
#[test]
fn mesh_mask_matches_its_twin() {
    for dev in layouts() {
        mesh_mask_matches_its_twin_on(&dev);
    }
}

fn mesh_mask_matches_its_twin_on(dev: &persona_engine::Device) {
    let dev = dev.clone();
    let mut rng = Rng::new(31);
    for (w, h, t) in [(37u32, 23u32, 40usize), (160, 90, 300), (2100, 7, 20)] {
        let cam = Camera { rot: [[0.96, -0.28, 0.0], [0.28, 0.96, 0.0], [0.0, 0.0, 1.0]], trans: [0.05, -0.1, 2.5], fx: 1.1 * w as f64, fy: 1.0 * w as f64, cx: 0.45 * w as f64, cy: 0.55 * h as f64, width: w, height: h };
        let mut verts = Vec::new();
        let mut tris = Vec::new();
        for k in 0..t {
            let c = [rng.range(-1.3, 1.3), rng.range(-1.0, 1.0), rng.range(-0.5, 0.5)];
            let r = if k % 7 == 0 { 2.0 } else { rng.range(0.01, 0.4) };
            let base = (verts.len() / 3) as u32;
            for _ in 0..3 {
                verts.extend([c[0] + rng.range(-r, r), c[1] + rng.range(-r, r), c[2] + rng.range(-r, r)]);
            }
            if k % 11 == 5 {
                let at = verts.len() - 1;
                verts[at] = -3.0; // behind the camera
            }
            if k % 13 == 6 {
                let at = verts.len() - 3;
                verts.copy_within(at - 3..at, at); // a repeated corner: no area
            }
            tris.extend([base, base + 1 + (k % 2) as u32, base + 2 - (k % 2) as u32]);
        }
        let pin = cam.view(&RenderSettings::persona(3));
        let (want, ambiguous) = mesh_mask(&verts, &tris, &pin, 1e-3);
        let covered = want.iter().filter(|&&m| m == 1.0).count();
        assert!(covered > 0 && covered < want.len(), "{w}x{h}: a mask with both values ({covered})");
        // A part with no Gaussians of its own would render nothing: give it one far away.
        let idx: Vec<u32> = vec![0];
        let mut part = PartRender::new(&dev, "test", &idx, &tris, false).unwrap().unwrap();
        let one = persona_engine::Gaussians { channels: 3, means: vec![0.0, 0.0, 50.0], sigmas: vec![0.01], opacities: vec![0.5], features: vec![0.5; 3] };
        let full = GpuGaussians::upload(&dev, &one).unwrap();
        let grads = GpuGradients::new(&dev, 1, 3).unwrap();
        let mesh = Buffer::from_slice(&dev, "verts", &verts.iter().map(|&x| x as f32).collect::<Vec<f32>>()).unwrap();
        let mut rec = dev.recorder().unwrap();
        let mut f = part.record(&mut rec, &full, &mesh, &cam, &grads, PartWeights { mask: 1.0, tv: 0.0 }, false).unwrap().unwrap();
        let times = rec.submit().unwrap();
        assert!(part.finish(&mut f, times).unwrap());
        let got = part.target(&dev, w, h).unwrap().unwrap();
        let wrong = (0..want.len()).filter(|&p| !ambiguous[p] && got[p] as f64 != want[p]).count();
        assert_eq!(wrong, 0, "{w}x{h}: {wrong} pixels differ from the twin");
    }
    assert_clean(&dev);
}

/// A whole part render: Gaussians gathered, rendered, both terms, one backward, scattered;
/// against the subset uploaded and rendered directly with cotangents from the CPU twins, each
/// term's backward apart (the mask term's geometry, the TV term's colours), and the gradients
/// of Gaussians outside the part untouched. In both backward modes.
#[test]
fn part_render_equals_its_pieces_composed() {
    for deterministic in [true, false] {
        part_render_case(deterministic);
    }
}

fn part_render_case(deterministic: bool) {
    let dev = device();
    let mut rng = Rng::new(5);
    let (w, h) = (48u32, 40u32);
    let (mut g, mut cam) = random_scene(&mut rng, SceneKind { n: 300, channels: 4, width: w, height: h, edge_cases: false, rotated: false });
    // Camera space (as the trainer renders): the scene's camera sits at z = -3.
    g.means.chunks_mut(3).for_each(|m| m[2] += 3.0);
    g.opacities.iter_mut().for_each(|o| *o = 0.97);
    g.sigmas.iter_mut().for_each(|s| *s *= 5.0);
    cam.trans = [0.0; 3];
    let n = g.len();
    let idx: Vec<u32> = (0..n as u32).filter(|i| i % 3 == 1).collect();
    // Its "mesh": two triangles across the middle of the image, on the Gaussians' vertices.
    let verts: Vec<f32> = [[-0.6f32, -0.5, 3.0], [0.7, -0.4, 3.0], [0.6, 0.6, 3.0], [-0.5, 0.5, 3.0]].concat();
    let tris = vec![0u32, 1, 2, 0, 2, 3];
    let mut part = PartRender::new(&dev, "part", &idx, &tris, true).unwrap().unwrap();
    let full = GpuGaussians::upload(&dev, &g).unwrap();
    let mesh = Buffer::from_slice(&dev, "mesh", &verts).unwrap();
    let grads = GpuGradients::new(&dev, n as u32, 4).unwrap();
    let start = 0.125f32;
    for b in [&grads.means, &grads.sigmas, &grads.features] {
        b.write(&dev, 0, bytemuck_f32(&vec![start; (b.size() / 4) as usize])).unwrap();
    }
    let wt = PartWeights { mask: 2.0, tv: 5.0 };
    let mut rec = dev.recorder().unwrap();
    let mut f = part.record(&mut rec, &full, &mesh, &cam, &grads, wt, deterministic).unwrap().unwrap();
    let times = rec.submit().unwrap();
    assert!(part.finish(&mut f, times).unwrap());
    let (mask_value, tv_value) = part.values(w, h).unwrap();

    // The pieces: the subset alone, the target from the twin, cotangents from the twins.
    let sub = persona_engine::Gaussians {
        channels: 3,
        means: gather_rows(&g.means, 3, &idx, 3),
        sigmas: gather_rows(&g.sigmas, 1, &idx, 1),
        opacities: gather_rows(&g.opacities, 1, &idx, 1),
        features: gather_rows(&g.features, 4, &idx, 3),
    };
    let gsub = GpuGaussians::upload(&dev, &sub).unwrap();
    let mut r = Renderer::new(&dev).unwrap();
    let fs = r.render(&gsub, &cam, &RenderSettings::persona(3), true).unwrap();
    let img = fs.images().unwrap();
    let px = (w * h) as usize;
    let v64: Vec<f64> = verts.iter().map(|&x| x as f64).collect();
    let pin = cam.view(&RenderSettings::persona(3));
    let (target, ambiguous) = mesh_mask(&v64, &tris, &pin, 1e-3);
    assert!(!ambiguous.iter().any(|&a| a), "no pixel centre on the mesh's edges");
    assert_eq!(part.target(&dev, w, h).unwrap().unwrap().iter().map(|&x| x as f64).collect::<Vec<_>>(), target);
    let mask_want: f64 = img.alpha.iter().zip(&target).map(|(&a, t)| (a as f64 - t).abs()).sum::<f64>() / px as f64;
    assert!((mask_value as f64 - mask_want).abs() < 1e-5, "mask L1 {mask_value} vs {mask_want}");
    let chw: Vec<f64> = (0..3 * px).map(|e| img.features[(e % px) * 3 + e / px] as f64).collect();
    let m: Vec<f64> = (0..3 * px).map(|e| (img.alpha[e % px] > 0.9) as u8 as f64).collect();
    assert!(m.contains(&1.0), "some pixels inside alpha > 0.9");
    let (tv_want, tv_grad) = tv_loss(&chw, &m, 3, h as usize, w as usize);
    assert!((tv_value as f64 - tv_want).abs() < 1e-5 * tv_want.max(1e-3), "TV {tv_value} vs {tv_want}");
    let cot_alpha: Vec<f32> = img.alpha.iter().zip(&target).map(|(&a, t)| wt.mask * (a as f64 - t).signum() as f32 / px as f32).collect();
    let cot_rgb: Vec<f32> = (0..3 * px).map(|e| wt.tv * tv_grad[(e % 3) * px + e / 3] as f32).collect();
    let zero = vec![0.0f32; 3 * px];
    let bwd = |feat: &[f32], alpha: &[f32]| {
        let cot = Cotangents::upload(&dev, w, h, 3, feat, alpha, &zero[..px]).unwrap();
        let mut gg = GpuGradients::new(&dev, idx.len() as u32, 3).unwrap();
        let mut rec = dev.recorder().unwrap();
        r.record_backward(&mut rec, &fs, &gsub, &cot, &mut gg, true).unwrap();
        rec.submit().unwrap();
        gg.read(&dev).unwrap()
    };
    let geo = bwd(&zero, &cot_alpha);
    let col = bwd(&cot_rgb, &zero[..px]);
    let mut want_means = vec![start; 3 * n];
    let mut want_sigmas = vec![start; n];
    let mut want_features = vec![start; 4 * n];
    scatter_add_rows(&geo.0, &idx, 3, &mut want_means, 3);
    scatter_add_rows(&geo.1, &idx, 1, &mut want_sigmas, 1);
    scatter_add_rows(&col.3, &idx, 3, &mut want_features, 4);
    let (gm, gs, _, gf) = grads.read(&dev).unwrap();
    let close = |a: &[f32], b: &[f32], what: &str| {
        let e = rel_err_norm(&a.iter().map(|&x| (x - start) as f64).collect::<Vec<_>>(), &b.iter().map(|&x| (x - start) as f64).collect::<Vec<_>>());
        assert!(e < 1e-5, "{what}: {e:.3e}");
    };
    close(&gm, &want_means, "means");
    close(&gs, &want_sigmas, "sigmas");
    close(&gf, &want_features, "colours");
    assert!(want_means.iter().any(|&x| x != start) && want_features.iter().any(|&x| x != start), "both terms reach the Gaussians");
    for i in (0..n).filter(|i| i % 3 != 1) {
        assert!(gm[3 * i..3 * i + 3].iter().chain(&gf[4 * i..4 * i + 4]).chain([&gs[i]]).all(|&x| x == start), "Gaussian {i} is not in the part");
    }
    // The fourth feature channel is never touched, and the TV leaves geometry alone: the
    // means' gradient is the mask term's alone (checked above against `geo`).
    assert!((0..n).all(|i| gf[4 * i + 3] == start));
    assert_clean(&dev);
}
