//! Losses on the GPU against their CPU twins and `../shared/fixtures/ssim/` (PyTorch, float64):
//! SSIM value, map and gradient; weighted, masked L1; a weighted sum on several channels.
use persona_engine::io::npz::{Dim, Npz};
use persona_engine::kernels::cpu::loss::{l1, l2, ssim, ssim_weighted};
use persona_engine::passes::loss::{image_terms, record_sum, Channels, Loss, LossKind, LossTerm};
use persona_engine::passes::render_bwd::Cotangents;
use persona_engine::{Buffer, Device, Forward, GpuGaussians, Renderer};
use persona_tests::{assert_clean, device, fixture, layouts, random_scene, rel_err_norm, settings, Rng, SceneKind};

/// [C,H,W] to [H,W,C].
fn hwc(v: &[f64], c: usize, h: usize, w: usize) -> Vec<f64> {
    let mut o = vec![0.0; v.len()];
    for k in 0..c {
        for p in 0..h * w {
            o[p * c + k] = v[k * h * w + p];
        }
    }
    o
}

/// One SSIM fixture with its images as [H,W,C].
struct SsimCase {
    z: Npz,
    c: usize,
    h: usize,
    w: usize,
    x: Vec<f64>,
    y: Vec<f64>,
}

fn ssim_case(case: &str) -> Option<SsimCase> {
    let z = Npz::read(&fixture(&format!("ssim/{case}"))?).unwrap();
    let shape = z.get("rendered", &[Dim::Exactly(3), Dim::Any, Dim::Any]).unwrap().shape.clone();
    let (c, h, w) = (shape[0], shape[1], shape[2]);
    let dims = [Dim::Exactly(c), Dim::Exactly(h), Dim::Exactly(w)];
    let x = hwc(&z.f64s("rendered", &dims).unwrap(), c, h, w);
    let y = hwc(&z.f64s("target", &dims).unwrap(), c, h, w);
    Some(SsimCase { z, c, h, w, x, y })
}

#[test]
fn cpu_ssim_matches_the_fixtures() {
    for case in ["ssim_3x32x48.npz", "ssim_3x100x70.npz"] {
        let Some(SsimCase { z, c, h, w, x, y }) = ssim_case(case) else { return };
        let dims = [Dim::Exactly(c), Dim::Exactly(h), Dim::Exactly(w)];
        let (s, grad, map) = ssim(&x, &y, h, w, c);
        let want = z.scalar_f64("ssim").unwrap();
        assert!((s - want).abs() < 1e-9, "{case}: ssim {s} vs {want}");
        let em = rel_err_norm(&map, &hwc(&z.f64s("ssim_map", &dims).unwrap(), c, h, w));
        assert!(em < 1e-6, "{case}: map {em:.3e}");
        let e = rel_err_norm(&grad, &hwc(&z.f64s("d_rendered", &dims).unwrap(), c, h, w));
        assert!(e < 1e-6, "{case}: gradient {e:.3e}");
    }
}

/// The GPU SSIM on the fixtures' images, read from a frame whose features were overwritten.
#[test]
fn gpu_ssim_matches_the_fixtures() {
    let dev = device();
    for case in ["ssim_3x32x48.npz", "ssim_3x100x70.npz"] {
        let Some(SsimCase { z, c, h, w, x, y }) = ssim_case(case) else { return };
        let dims = [Dim::Exactly(c), Dim::Exactly(h), Dim::Exactly(w)];
        let x: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        let y: Vec<f32> = y.iter().map(|&v| v as f32).collect();
        // An empty scene renders exactly its background; a frame of it is then overwritten with
        // the fixture's image, which is what the loss reads.
        let empty = persona_engine::Gaussians { channels: 3, ..Default::default() };
        let g = GpuGaussians::upload(&dev, &empty).unwrap();
        let cam = persona_engine::Camera::framing(w as u32, h as u32);
        let mut r = Renderer::new(&dev).unwrap();
        let r = r.render(&g, &cam, &persona_engine::RenderSettings::persona(3), false).unwrap();
        r.overwrite_features(&x).unwrap();
        let loss = Loss::new(&dev, w as u32, h as u32, vec![LossTerm {
            kind: LossKind::Ssim { weight: None },
            channels: Channels::Features { first: 0, count: 3 },
            target: Buffer::from_slice(&dev, "t", &y).unwrap(),
            weight: 1.0,
        }]).unwrap();
        let cot = Cotangents::new(&dev, w as u32, h as u32, 3).unwrap();
        let mut rec = dev.recorder().unwrap();
        loss.record(&mut rec, &r, &cot).unwrap();
        rec.submit().unwrap();
        let got = loss.values().unwrap()[0] as f64;
        let want = z.scalar_f64("ssim").unwrap();
        assert!((got - want).abs() < 1e-5, "{case}: GPU ssim {got} vs {want}");
        // The cotangent of 1 - SSIM is minus the SSIM gradient.
        let g: Vec<f64> = cot.features.read_vec::<f32>(&dev, h * w * c).unwrap().iter().map(|&v| -(v as f64)).collect();
        let e = rel_err_norm(&g, &hwc(&z.f64s("d_rendered", &dims).unwrap(), c, h, w));
        assert!(e < 1e-4, "{case}: GPU gradient {e:.3e}");
    }
    assert_clean(&dev);
}

/// Renders a random 3-channel scene and returns the renderer (frame kept on the GPU).
fn rendered(dev: &Device, rng: &mut Rng, w: u32, h: u32) -> (Forward, persona_engine::Images) {
    let (g, cam) = random_scene(rng, SceneKind { n: 500, channels: 3, width: w, height: h, edge_cases: false, rotated: false });
    let s = settings(0, 3, rng);
    let gpu = GpuGaussians::upload(dev, &g).unwrap();
    let mut r = Renderer::new(dev).unwrap();
    let fwd = r.render(&gpu, &cam, &s, false).unwrap();
    let img = fwd.images().unwrap();
    (fwd, img)
}

/// In both kernel layouts on a CPU device (texel loads and storage loads).
#[test]
fn gpu_losses_match_their_cpu_twins() {
    for dev in layouts() {
        losses_match_their_cpu_twins(&dev);
    }
}

fn losses_match_their_cpu_twins(dev: &Device) {
    let mut rng = Rng::new(8);
    for (w, h) in [(48u32, 32u32), (131, 77)] {
        let (r, img) = rendered(dev, &mut rng, w, h);
        let px = (w * h) as usize;
        let target: Vec<f32> = (0..px * 3).map(|_| rng.f64() as f32).collect();
        let target_a: Vec<f32> = (0..px).map(|_| rng.f64() as f32).collect();
        let weight: Vec<f32> = (0..px).map(|_| rng.range(0.0, 2.0) as f32).collect();
        let mask: Vec<f32> = (0..px).map(|i| (i % 3 != 0) as u32 as f32).collect();
        let buf = |name: &str, v: &[f32]| Buffer::from_slice(dev, name, v).unwrap();
        let terms = vec![
            LossTerm { kind: LossKind::L1 { weight: Some(buf("w", &weight)), mask: Some(buf("m", &mask)) }, channels: Channels::Features { first: 0, count: 3 }, target: buf("t", &target), weight: 0.8 },
            LossTerm { kind: LossKind::Ssim { weight: None }, channels: Channels::Features { first: 0, count: 3 }, target: buf("t", &target), weight: 0.2 },
            LossTerm { kind: LossKind::L1 { weight: None, mask: None }, channels: Channels::Alpha, target: buf("ta", &target_a), weight: 1.5 },
            LossTerm { kind: LossKind::Ssim { weight: None }, channels: Channels::Features { first: 1, count: 1 }, target: buf("t1", &target[..px]), weight: 0.5 },
            LossTerm { kind: LossKind::L2 { weight: Some(buf("w", &weight)), mask: None }, channels: Channels::Features { first: 0, count: 3 }, target: buf("t", &target), weight: 0.3 },
            LossTerm { kind: LossKind::Ssim { weight: Some(buf("w", &weight)) }, channels: Channels::Features { first: 0, count: 3 }, target: buf("t", &target), weight: 0.4 },
        ];
        // The release's ImgLoss pairs (an L1 term, then SSIM on the same channels, target and
        // pixel weight), which SSIM's gradient pass takes in one: weighted on three channels,
        // and unweighted on one channel at an odd offset.
        let (tb, t1b, wb) = (buf("t", &target), buf("t1", &target[..px]), buf("w", &weight));
        let mut terms = terms;
        terms.extend(image_terms(Channels::Features { first: 0, count: 3 }, &tb, 1.25, Some(&wb)));
        terms.extend(image_terms(Channels::Features { first: 1, count: 1 }, &t1b, 0.75, None));
        let loss = Loss::new(dev, w, h, terms).unwrap();
        assert_eq!(loss.fused_l1_terms(), [6, 8], "the ImgLoss pairs, and only they, are fused");
        let cot = Cotangents::new(dev, w, h, 3).unwrap();
        let mut rec = dev.recorder().unwrap();
        loss.record(&mut rec, &r, &cot).unwrap();
        rec.submit().unwrap();
        let values = loss.values().unwrap();

        let x: Vec<f64> = img.features.iter().map(|&v| v as f64).collect();
        let t64: Vec<f64> = target.iter().map(|&v| v as f64).collect();
        let a64: Vec<f64> = img.alpha.iter().map(|&v| v as f64).collect();
        let ta64: Vec<f64> = target_a.iter().map(|&v| v as f64).collect();
        let w64: Vec<f64> = weight.iter().map(|&v| v as f64).collect();
        let m64: Vec<f64> = mask.iter().map(|&v| v as f64).collect();
        let (l1v, l1g) = l1(&x, &t64, Some(&w64), Some(&m64), 3);
        let (sv, sg, _) = ssim(&x, &t64, h as usize, w as usize, 3);
        let (lav, lag) = l1(&a64, &ta64, None, None, 1);
        let x1: Vec<f64> = (0..px).map(|p| x[3 * p + 1]).collect();
        let (s1v, s1g, _) = ssim(&x1, &t64[..px], h as usize, w as usize, 1);
        let (l2v, l2g) = l2(&x, &t64, Some(&w64), None, 3);
        let (swv, swg, _) = ssim_weighted(&x, &t64, Some(&w64), h as usize, w as usize, 3);
        let (l1wv, l1wg) = l1(&x, &t64, Some(&w64), None, 3);
        let (l11v, l11g) = l1(&x1, &t64[..px], None, None, 1);
        for (i, want) in [l1v, sv, lav, s1v, l2v, swv, l1wv, swv, l11v, s1v].into_iter().enumerate() {
            assert!((values[i] as f64 - want).abs() < 2e-5 * want.abs().max(1.0), "term {i}: GPU {} CPU {want}", values[i]);
        }
        let mut want_f = vec![0.0; px * 3];
        for i in 0..px * 3 {
            want_f[i] = 0.8 * l1g[i] - 0.2 * sg[i] + 0.3 * l2g[i] - 0.4 * swg[i] + 1.25 * (0.8 * l1wg[i] - 0.2 * swg[i]);
        }
        for p in 0..px {
            want_f[3 * p + 1] += -0.5 * s1g[p] + 0.75 * (0.8 * l11g[p] - 0.2 * s1g[p]);
        }
        let want_a: Vec<f64> = lag.iter().map(|g| 1.5 * g).collect();
        let got_f: Vec<f64> = cot.features.read_vec::<f32>(dev, px * 3).unwrap().iter().map(|&v| v as f64).collect();
        let got_a: Vec<f64> = cot.alpha.read_vec::<f32>(dev, px).unwrap().iter().map(|&v| v as f64).collect();
        let got_d: Vec<f32> = cot.depth.read_vec(dev, px).unwrap();
        assert!(rel_err_norm(&got_f, &want_f) < 1e-4, "feature cotangent {:.3e}", rel_err_norm(&got_f, &want_f));
        assert!(rel_err_norm(&got_a, &want_a) < 1e-5, "alpha cotangent");
        assert!(got_d.iter().all(|&v| v == 0.0), "no term reads depth");
        let total = loss.total().unwrap();
        let want_total = 0.8 * l1v + 0.2 * (1.0 - sv) + 1.5 * lav + 0.5 * (1.0 - s1v) + 0.3 * l2v + 0.4 * (1.0 - swv)
            + 1.25 * (0.8 * l1wv + 0.2 * (1.0 - swv))
            + 0.75 * (0.8 * l11v + 0.2 * (1.0 - s1v));
        assert!((total - want_total).abs() < 1e-4, "total {total} vs {want_total}");
    }
    assert_clean(dev);
}

/// The weighted SSIM twin (the photo's seam weights on the SSIM map): 1 - its value is
/// mean(w (1 - SSIM)) from the unweighted map, weight 1 gives `ssim`, and its gradient
/// matches central differences.
#[test]
fn weighted_ssim_twin_is_the_release_form() {
    let mut rng = Rng::new(31);
    let (h, w, c) = (9usize, 13usize, 2usize);
    let x: Vec<f64> = (0..h * w * c).map(|_| rng.f64()).collect();
    let y: Vec<f64> = (0..h * w * c).map(|_| rng.f64()).collect();
    let wt: Vec<f64> = (0..h * w).map(|p| if p % 4 == 0 { 0.1 } else { 1.0 }).collect();
    let (v, g, _) = ssim_weighted(&x, &y, Some(&wt), h, w, c);
    let (v0, g0, map) = ssim(&x, &y, h, w, c);
    let release: f64 = map.iter().enumerate().map(|(i, m)| wt[i / c] * (1.0 - m)).sum::<f64>() / map.len() as f64;
    assert!((1.0 - v - release).abs() < 1e-12, "1 - value {} vs release {release}", 1.0 - v);
    let (v1, g1, _) = ssim_weighted(&x, &y, Some(&vec![1.0; h * w]), h, w, c);
    assert!((v1 - v0).abs() < 1e-12 && rel_err_norm(&g1, &g0) < 1e-12, "weight 1 is ssim");
    let e = 1e-6;
    for i in [0usize, 17, 100, h * w * c - 1] {
        let mut xp = x.clone();
        xp[i] += e;
        let up = ssim_weighted(&xp, &y, Some(&wt), h, w, c).0;
        xp[i] -= 2.0 * e;
        let down = ssim_weighted(&xp, &y, Some(&wt), h, w, c).0;
        let fd = (up - down) / (2.0 * e);
        assert!((fd - g[i]).abs() < 1e-7 * g[i].abs().max(1.0), "entry {i}: fd {fd} vs {}", g[i]);
    }
}

/// `record_sum` at lengths of one, two and three levels (past 4096^2 values the last level reads
/// the second half of its scratch), in both layouts: exact sums of halves and of small integers.
#[test]
fn record_sum_reduces_any_length() {
    for dev in layouts() {
        let values = Buffer::new(&dev, "sum.values", 16).unwrap();
        for n in [1u32, 4095, 4097, 70_001, (1 << 24) + 4099] {
            // Integers 0..7 scaled by 1/2: every partial sum is exact in f32 up to 2^24.
            let data: Vec<f32> = (0..n).map(|i| ((i * 7 + i / 4096) % 8) as f32 * 0.5).collect();
            let want: f64 = data.iter().map(|&x| x as f64).sum();
            let src = Buffer::from_slice(&dev, "sum.src", &data).unwrap();
            let partial = Buffer::new(&dev, "sum.partial", 2 * (n.div_ceil(4096) as u64 * 4).next_multiple_of(16)).unwrap();
            let mut rec = dev.recorder().unwrap();
            record_sum(&mut rec, &src, n, 0.25, &partial, &values, 8).unwrap();
            rec.submit().unwrap();
            let got = values.read_vec::<f32>(&dev, 4).unwrap()[2] as f64;
            assert_eq!(got, 0.25 * want, "sum of {n} (cpu layouts: {})", dev.info().cpu_layouts);
        }
        assert_clean(&dev);
    }
}

/// A loss tells the backward whether the depth image has a cotangent (`depth_cotangent`): not
/// without a depth term (the backward then leaves the depth terms out), yes with one.
#[test]
fn a_loss_says_whether_the_depth_has_a_cotangent() {
    let dev = device();
    let mut rng = Rng::new(17);
    let (w, h) = (24u32, 20u32);
    let (fwd, _) = rendered(&dev, &mut rng, w, h);
    let px = (w * h) as usize;
    let rgb = Buffer::from_slice(&dev, "t.rgb", &vec![0.5f32; px * 3]).unwrap();
    let depth = Buffer::from_slice(&dev, "t.depth", &vec![1.0f32; px]).unwrap();
    for (with_depth, want) in [(false, false), (true, true)] {
        let mut terms = image_terms(Channels::Features { first: 0, count: 3 }, &rgb, 1.0, None);
        if with_depth {
            terms.push(LossTerm { kind: LossKind::L1 { weight: None, mask: None }, channels: Channels::Depth, target: depth.clone(), weight: 1.0 });
        }
        let loss = Loss::new(&dev, w, h, terms).unwrap();
        let cot = Cotangents::new(&dev, w, h, 3).unwrap();
        let mut rec = dev.recorder().unwrap();
        loss.record(&mut rec, &fwd, &cot).unwrap();
        rec.submit().unwrap();
        assert_eq!(cot.depth_cotangent.load(std::sync::atomic::Ordering::Relaxed), want, "with a depth term: {with_depth}");
        let d = cot.depth.read_vec::<f32>(&dev, px).unwrap();
        assert_eq!(d.iter().any(|&x| x != 0.0), want, "the depth cotangent written: {with_depth}");
    }
    assert_clean(&dev);
}
