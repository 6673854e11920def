//! The geometry losses (the release's DepthLoss, NormalLoss, SegLoss) against
//! `../shared/fixtures/losses/` (float64 references of the release's code): the CPU twins to
//! 1e-9, the GPU kernels on the fixtures' images (read from a ten-channel frame, as training
//! packs them: rgb, normal, segmentation, depth) to float32 tolerances.
use persona_engine::io::npz::{Dim, Npz};
use persona_engine::kernels::cpu::loss::{depth_silog, l1, normal_loss};
use persona_engine::passes::loss::{Channels, Loss, LossKind, LossTerm};
use persona_engine::passes::render_bwd::Cotangents;
use persona_engine::{Buffer, GpuGaussians, Renderer};
use persona_tests::{assert_clean, device, fixture, rel_err_norm};

/// [C,H,W] to [H,W,C].
fn hwc(v: &[f64], c: usize, px: usize) -> Vec<f64> {
    let mut o = vec![0.0; v.len()];
    for k in 0..c {
        for p in 0..px {
            o[p * c + k] = v[k * px + p];
        }
    }
    o
}

struct Case {
    h: usize,
    w: usize,
    depth: Npz,
    normal: Npz,
    seg: Npz,
}

fn case(size: &str) -> Option<Case> {
    let read = |kind: &str| Some(Npz::read(&fixture(&format!("losses/{kind}_{size}.npz"))?).unwrap());
    let depth = read("depth")?;
    let shape = depth.get("depth_out", &[Dim::Exactly(1), Dim::Any, Dim::Any]).unwrap().shape.clone();
    Some(Case { h: shape[1], w: shape[2], depth, normal: read("normal")?, seg: read("seg")? })
}

fn get(z: &Npz, key: &str, c: usize, px: usize) -> Vec<f64> {
    hwc(&z.f64s(key, &[Dim::Exactly(c), Dim::Any, Dim::Any]).unwrap(), c, px)
}

#[test]
fn cpu_geometry_losses_match_the_fixtures() {
    for size in ["24x32", "64x48"] {
        let Some(c) = case(size) else { return };
        let px = c.h * c.w;
        let (d, want) = (&c.depth, c.depth.scalar_f64("loss").unwrap());
        let (loss, grad) = depth_silog(&get(d, "depth_out_f64", 1, px), &get(d, "depth_tgt_f64", 1, px));
        assert!((loss - want).abs() < 1e-9, "{size}: depth {loss} vs {want}");
        assert!(rel_err_norm(&grad, &get(d, "d_depth_out", 1, px)) < 1e-8, "{size}: depth gradient");
        // The normal loss on raw splats u = 2 normal_out - 1 (background -1).
        let n = &c.normal;
        let u: Vec<f64> = get(n, "normal_out_f64", 3, px).iter().map(|x| 2.0 * x - 1.0).collect();
        let (loss, grad) = normal_loss(&u, &get(n, "normal_tgt_f64", 3, px));
        let want = n.scalar_f64("loss").unwrap();
        assert!((loss - want).abs() < 1e-9, "{size}: normal {loss} vs {want}");
        let g: Vec<f64> = grad.iter().map(|x| 2.0 * x).collect();
        assert!(rel_err_norm(&g, &get(n, "d_normal_out", 3, px)) < 1e-8, "{size}: normal gradient");
        // SegLoss is the masked L1 with the target's foreground as the mask.
        let s = &c.seg;
        let tgt = get(s, "seg_tgt_f64", 3, px);
        let fg: Vec<f64> = (0..px).map(|p| tgt[3 * p..3 * p + 3].iter().any(|&x| x != 0.0) as u8 as f64).collect();
        let (loss, grad) = l1(&get(s, "seg_out_f64", 3, px), &tgt, None, Some(&fg), 3);
        let want = s.scalar_f64("loss").unwrap();
        assert!((loss - want).abs() < 1e-9, "{size}: seg {loss} vs {want}");
        assert!(rel_err_norm(&grad, &get(s, "d_seg_out", 3, px)) < 1e-8, "{size}: seg gradient");
    }
}

#[test]
fn gpu_geometry_losses_match_the_fixtures() {
    let dev = device();
    for size in ["24x32", "64x48"] {
        let Some(c) = case(size) else { return };
        let (h, w) = (c.h, c.w);
        let px = h * w;
        let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        // The frame's ten channels: rgb (unused), normal splats, segmentation, depth.
        let normal_u: Vec<f64> = get(&c.normal, "normal_out", 3, px).iter().map(|x| 2.0 * x - 1.0).collect();
        let seg = get(&c.seg, "seg_out", 3, px);
        let depth = get(&c.depth, "depth_out", 1, px);
        let mut frame = vec![0.0f32; 10 * px];
        for p in 0..px {
            for k in 0..3 {
                frame[10 * p + 3 + k] = normal_u[3 * p + k] as f32;
                frame[10 * p + 6 + k] = seg[3 * p + k] as f32;
            }
            frame[10 * p + 9] = depth[p] as f32;
        }
        let empty = persona_engine::Gaussians { channels: 10, ..Default::default() };
        let g = GpuGaussians::upload(&dev, &empty).unwrap();
        let cam = persona_engine::Camera::framing(w as u32, h as u32);
        let mut r = Renderer::new(&dev).unwrap();
        let r = r.render(&g, &cam, &persona_engine::RenderSettings::persona(10), false).unwrap();
        r.overwrite_features(&frame).unwrap();
        let seg_t = get(&c.seg, "seg_tgt", 3, px);
        let fg: Vec<f32> = (0..px).map(|p| seg_t[3 * p..3 * p + 3].iter().any(|&x| x != 0.0) as u8 as f32).collect();
        let buf = |name: &str, v: Vec<f32>| Buffer::from_slice(&dev, name, &v).unwrap();
        let terms = vec![
            LossTerm { kind: LossKind::Normal, channels: Channels::Features { first: 3, count: 3 }, target: buf("normal_t", f32s(&get(&c.normal, "normal_tgt", 3, px))), weight: 0.7 },
            LossTerm { kind: LossKind::L1 { weight: None, mask: Some(buf("fg", fg)) }, channels: Channels::Features { first: 6, count: 3 }, target: buf("seg_t", f32s(&seg_t)), weight: 0.5 },
            LossTerm { kind: LossKind::DepthSilog, channels: Channels::Features { first: 9, count: 1 }, target: buf("depth_t", f32s(&get(&c.depth, "depth_tgt", 1, px))), weight: 0.01 },
        ];
        let loss = Loss::new(&dev, w as u32, h as u32, terms).unwrap();
        let cot = Cotangents::new(&dev, w as u32, h as u32, 10).unwrap();
        let mut rec = dev.recorder().unwrap();
        loss.record(&mut rec, &r, &cot).unwrap();
        rec.submit().unwrap();
        let v = loss.values().unwrap();
        for (i, (z, name)) in [(&c.normal, "normal"), (&c.seg, "seg"), (&c.depth, "depth")].into_iter().enumerate() {
            let want = z.scalar_f64("loss").unwrap();
            assert!((v[i] as f64 - want).abs() < 1e-5 * want.abs().max(1.0), "{size}: GPU {name} {} vs {want}", v[i]);
        }
        let got: Vec<f64> = cot.features.read_vec::<f32>(&dev, 10 * px).unwrap().iter().map(|&x| x as f64).collect();
        let pick = |first: usize, k: usize, scale: f64| (0..px).flat_map(|p| (0..k).map(move |j| (p, j))).map(|(p, j)| got[10 * p + first + j] * scale).collect::<Vec<f64>>();
        // Normal: d/du = (d/d normal_out) / 2, weight 0.7.
        let e = rel_err_norm(&pick(3, 3, 2.0 / 0.7), &get(&c.normal, "d_normal_out", 3, px));
        assert!(e < 1e-4, "{size}: GPU normal gradient {e:.3e}");
        let e = rel_err_norm(&pick(6, 3, 1.0 / 0.5), &get(&c.seg, "d_seg_out", 3, px));
        assert!(e < 1e-4, "{size}: GPU seg gradient {e:.3e}");
        let e = rel_err_norm(&pick(9, 1, 1.0 / 0.01), &get(&c.depth, "d_depth_out", 1, px));
        assert!(e < 1e-3, "{size}: GPU depth gradient {e:.3e}");
        assert!(pick(0, 3, 1.0).iter().all(|&x| x == 0.0), "no term reads the colours");
    }
    assert_clean(&dev);
}

/// `pack_features` and `unpack_features_bwd` on the GPU against their twins (the auxiliary
/// channels' gradient to `rgb_aux` and, on the photo, to the colour), and the twin's backward
/// against central differences.
#[test]
fn packed_features_match_their_twins() {
    use persona_engine::kernels::cpu::features::{pack_features, unpack_features_bwd, PackInputs, CHANNELS};
    use persona_engine::kernels::{PackFeaturesPush, PackFeaturesSpec, UnpackFeaturesBwdPush, PACK_FEATURES_TEXELS, UNPACK_FEATURES_BWD_TEXELS};
    use persona_engine::device::Texels;
    let dev = device();
    let mut rng = persona_tests::Rng::new(21);
    let n = 1000usize;
    let mut r = |k: usize, a: f64| (0..k).map(|_| rng.range(-a, a)).collect::<Vec<f64>>();
    // colour, segmentation, aux logits, normals, posed means, template points, offsets.
    let ins: Vec<Vec<f64>> = [3.0, 3.0, 3.0, 1.0, 2.0, 1.0, 0.05].iter().map(|&a| r(3 * n, a)).collect();
    let vf = r(CHANNELS * n, 1.0);
    let (centre, inv_half) = ([0.1, -0.3, 0.05], 0.5);
    let inputs = |v: &[Vec<f64>]| {
        let p = |k: usize| v[k].clone();
        (p(0), p(1), p(2), p(3), p(4), p(5), p(6))
    };
    let pack = |v: &[Vec<f64>]| {
        let (a, b, c, d, e, f, g) = inputs(v);
        pack_features(&PackInputs { color_logits: &a, seg_logits: &b, aux_logits: &c, normals: &d, means: &e, canonical: &f, offsets: &g }, centre, inv_half)
    };
    let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    let b = |name: &str, v: &[f64]| Buffer::from_slice(&dev, name, &f32s(v)).unwrap();
    let bin: Vec<Buffer> = ins.iter().enumerate().map(|(k, v)| b(&format!("in{k}"), v)).collect();
    let bvf = b("vf", &vf);
    let feats = Buffer::new(&dev, "features", 4 * (CHANNELS * n) as u64).unwrap();
    let want = pack(&ins);
    // Both kernels' paths: storage loads, and the `_texels` variants (the [N,3] inputs a vec3
    // texel each where the device has them).
    for (aux_to_color, texels) in [(false, false), (true, false), (false, true), (true, true)] {
        let out: Vec<Buffer> = (0..4).map(|k| Buffer::new(&dev, &format!("out{k}"), 12 * n as u64).unwrap()).collect();
        let vm = b("vm", &vec![0.5; 3 * n]);
        let mut rec = dev.recorder().unwrap();
        let push = PackFeaturesPush {
            color_logits: bin[0].gpu(), seg_logits: bin[1].gpu(), aux_logits: bin[2].gpu(), normals: bin[3].gpu(), means: bin[4].gpu(), canonical: bin[5].gpu(), offsets: bin[6].gpu(),
            features: feats.gpu(), centre: centre.map(|x| x as f32), inv_half_extent: inv_half as f32, n: n as u32, _pad: 0,
        };
        rec.fill(&feats, 0);
        if texels {
            let t: Vec<Texels> = bin.iter().map(|b| Texels::features(b, 3)).collect();
            let spec = PackFeaturesSpec { in_texel: t[0].floats_per_texel() };
            rec.dispatch_texels(&PACK_FEATURES_TEXELS, &push, &spec, &t, n as u64).unwrap();
        } else {
            rec.dispatch(&push, n as u64).unwrap();
        }
        let push = UnpackFeaturesBwdPush { features: feats.gpu(), v_features: bvf.gpu(), v_color: out[0].gpu(), v_seg: out[1].gpu(), v_aux: out[2].gpu(), v_normals: out[3].gpu(), v_means: vm.gpu(), n: n as u32, aux_to_color: aux_to_color as u32 };
        if texels {
            rec.dispatch_texels(&UNPACK_FEATURES_BWD_TEXELS, &push, &Default::default(), &[Texels::vec4s(&feats), Texels::vec4s(&bvf)], n as u64).unwrap();
        } else {
            rec.dispatch(&push, n as u64).unwrap();
        }
        rec.submit().unwrap();
        let read = |buf: &Buffer, k: usize| buf.read_vec::<f32>(&dev, k).unwrap().iter().map(|&x| x as f64).collect::<Vec<f64>>();
        assert!(rel_err_norm(&read(&feats, CHANNELS * n), &want) < 1e-6, "pack_features");
        let [vc, vs, va, vn, vmz] = unpack_features_bwd(&want, &vf, aux_to_color);
        assert!(rel_err_norm(&read(&out[0], 3 * n), &vc) < 1e-5, "colour logits");
        assert!(rel_err_norm(&read(&out[1], 3 * n), &vs) < 1e-5, "segmentation logits");
        let got_aux = read(&out[2], 3 * n);
        if aux_to_color {
            assert!(got_aux.iter().all(|&x| x == 0.0), "rgb_aux learns nothing on the photo");
        } else {
            assert!(rel_err_norm(&got_aux, &va) < 1e-5, "aux logits");
        }
        assert!(rel_err_norm(&read(&out[3], 3 * n), &vn) < 1e-6, "normals");
        let vm_want: Vec<f64> = vmz.iter().map(|x| x + 0.5).collect();
        assert!(rel_err_norm(&read(&vm, 3 * n), &vm_want) < 1e-6, "means (added)");
        if aux_to_color {
            // The photo's routing: the colour's gradient is its own channels' plus the aux
            // channels', each through the colour's sigmoid.
            let mut moved = vf.clone();
            for i in 0..n {
                for c in 0..3 {
                    moved[CHANNELS * i + c] += vf[CHANNELS * i + 10 + c];
                    moved[CHANNELS * i + 10 + c] = 0.0;
                }
            }
            let [vc2, ..] = unpack_features_bwd(&want, &moved, false);
            assert!(rel_err_norm(&vc, &vc2) < 1e-12, "aux_to_color moves the aux channels' gradient onto the colour");
            continue;
        }
        if texels {
            continue; // the twin's own check below runs once
        }
        // Central differences of sum(v * pack) on a few entries of each input.
        let loss = |v: &[Vec<f64>]| pack(v).iter().zip(&vf).map(|(a, b)| a * b).sum::<f64>();
        let h = 1e-6;
        for i in [0usize, 7, 2998] {
            let fd = |which: usize| {
                let mut v = ins.clone();
                v[which][i] += h;
                let up = loss(&v);
                v[which][i] -= 2.0 * h;
                (up - loss(&v)) / (2.0 * h)
            };
            for (which, an) in [(0, vc[i]), (1, vs[i]), (2, va[i]), (3, vn[i]), (4, vmz[i])] {
                assert!((fd(which) - an).abs() < 1e-6, "input {which} entry {i}: fd {} vs {an}", fd(which));
            }
            // The seam map's channels carry no gradient to the template or the offsets.
            for which in [5, 6] {
                let fd_seam: f64 = fd(which);
                let direct = vf[CHANNELS * (i / 3) + 13 + i % 3] * inv_half / 2.0;
                assert!((fd_seam - direct).abs() < 1e-6, "the seam map is linear in input {which}");
            }
        }
    }
    assert_clean(&dev);
}

/// The depth term over many workgroups (its chunks' records reduced in a tree, the minimum
/// and maximum in different chunks, an uneven last chunk, and the most workgroups it takes)
/// against the twin on random depths with invalid pixels in both; with no pixel valid in both
/// it is 0 with no gradient.
#[test]
fn gpu_depth_loss_matches_its_twin_over_many_workgroups() {
    let dev = device();
    let mut rng = persona_tests::Rng::new(17);
    for (w, h) in [(203usize, 151usize), (1100, 999)] {
        let px = w * h;
        let depth: Vec<f32> = (0..px).map(|_| if rng.f64() < 0.2 { 0.0 } else { rng.range(0.5, 3.0) as f32 }).collect();
        let target: Vec<f32> = depth.iter().map(|&d| if rng.f64() < 0.1 { 0.0 } else { (1.3 * d as f64 + rng.range(0.01, 0.4)) as f32 }).collect();
        let empty = persona_engine::Gaussians { channels: 1, ..Default::default() };
        let g = GpuGaussians::upload(&dev, &empty).unwrap();
        let cam = persona_engine::Camera::framing(w as u32, h as u32);
        let mut r = Renderer::new(&dev).unwrap();
        let r = r.render(&g, &cam, &persona_engine::RenderSettings::persona(1), false).unwrap();
        r.overwrite_features(&depth).unwrap();
        for none_valid in [false, true] {
            let t: Vec<f32> = if none_valid { vec![0.0; px] } else { target.clone() };
            let weight = 0.25;
            let terms = vec![LossTerm { kind: LossKind::DepthSilog, channels: Channels::Features { first: 0, count: 1 }, target: Buffer::from_slice(&dev, "depth_t", &t).unwrap(), weight }];
            let loss = Loss::new(&dev, w as u32, h as u32, terms).unwrap();
            let cot = Cotangents::new(&dev, w as u32, h as u32, 1).unwrap();
            let mut rec = dev.recorder().unwrap();
            loss.record(&mut rec, &r, &cot).unwrap();
            rec.submit().unwrap();
            let got = loss.values().unwrap()[0] as f64;
            let grad: Vec<f64> = cot.features.read_vec::<f32>(&dev, px).unwrap().iter().map(|&x| x as f64 / weight as f64).collect();
            let f64s = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
            let (want, want_grad) = depth_silog(&f64s(&depth), &f64s(&t));
            if none_valid {
                assert_eq!(got, 0.0, "{w}x{h}: no valid pixel");
                assert!(grad.iter().all(|&x| x == 0.0), "{w}x{h}: no valid pixel, no gradient");
                continue;
            }
            assert!(want > 0.01, "{w}x{h}: a loss to compare ({want})");
            assert!((got - want).abs() < 1e-4 * want, "{w}x{h}: GPU depth {got} vs twin {want}");
            let e = rel_err_norm(&grad, &want_grad);
            assert!(e < 1e-3, "{w}x{h}: GPU depth gradient {e:.3e}");
        }
    }
    assert_clean(&dev);
}
