//! The Laplacian regularisers against `../shared/fixtures/losses/lap_*` (the release's
//! LaplacianReg and its calls, float64): the CPU twin on the fixtures' neighbour lists to 1e-9,
//! the GPU kernels to float32 tolerances; the engine's own neighbour lists agree with the
//! fixtures' wherever no cut to 10 applies.
use persona_engine::io::npz::{Dim, Npz};
use persona_engine::kernels::cpu::laplacian::{laplacian_reg, neighbors, template_base};
use persona_engine::passes::laplacian::{self, LapTerm, MeshLaplacian, Strided};
use persona_engine::Buffer;
use persona_tests::{assert_clean, device, fixture, layouts, rel_err_norm};

fn read(case: &str) -> Option<Npz> {
    Some(Npz::read(&fixture(&format!("losses/{case}.npz"))?).unwrap())
}

fn lists(z: &Npz, suffix: &str) -> (Vec<u32>, Vec<f64>) {
    let idx = z.get(&format!("nbr_idx{suffix}"), &[Dim::Any, Dim::Exactly(10)]).unwrap().to_f64().iter().map(|&x| x as u32).collect();
    (idx, z.f64s(&format!("nbr_w{suffix}"), &[Dim::Any, Dim::Exactly(10)]).unwrap())
}

fn all(z: &Npz, key: &str) -> Vec<f64> {
    z.get(key, &[Dim::Any, Dim::Any]).or_else(|_| z.get(key, &[Dim::Any])).unwrap().to_f64()
}

#[test]
fn cpu_regularisers_match_the_fixtures_and_neighbour_lists_agree() {
    for mesh in ["ico42", "uv242"] {
        let Some(z) = read(&format!("lap_mean_{mesh}")) else { return };
        let (idx, w) = lists(&z, "");
        // The release's r = lap(t + o) - lap(t) where use_template, else lap(t + o), as the
        // engine computes it: the offsets' Laplacian plus the template's constant part.
        let o = all(&z, "mean_offset_f64");
        let use_t: Vec<bool> = all(&z, "use_template").iter().map(|&u| u != 0.0).collect();
        let t = all(&z, "template_f64");
        let vw = all(&z, "vertex_weight_f64");
        let base = template_base(&t, 3, &idx, &w, &use_t);
        let (loss, r, grad) = laplacian_reg(&o, 3, &idx, &w, Some(&base), Some(&vw));
        let want = z.scalar_f64("loss").unwrap();
        assert!((loss - want).abs() < 1e-9 * want.abs().max(1e-12) + 1e-15, "{mesh}: lap_mean {loss} vs {want}");
        assert!(rel_err_norm(&r, &all(&z, "lap")) < 1e-9);
        assert!(rel_err_norm(&grad, &all(&z, "d_mean_offset")) < 1e-9, "{mesh}: lap_mean gradient");
        // Our lists: the same neighbour sets wherever a vertex has at most 10.
        let faces: Vec<u32> = all(&z, "faces").iter().map(|&f| f as u32).collect();
        let n = o.len() / 3;
        let (ours, _) = neighbors(n, &faces);
        let valence = all(&z, "valence");
        for v in (0..n).filter(|&v| valence[v] <= 10.0) {
            let mut a: Vec<u32> = ours[10 * v..10 * v + 10].to_vec();
            let mut b: Vec<u32> = idx[10 * v..10 * v + 10].to_vec();
            a.sort_unstable();
            b.sort_unstable();
            assert_eq!(a, b, "{mesh}: vertex {v}'s neighbours");
        }

        let z = read(&format!("lap_rgb_{mesh}")).unwrap();
        let (idx, w) = lists(&z, "");
        let (loss, _, grad) = laplacian_reg(&all(&z, "rgb_f64"), 3, &idx, &w, None, None);
        assert!((loss - z.scalar_f64("loss").unwrap()).abs() < 1e-12, "{mesh}: lap_rgb");
        assert!(rel_err_norm(&grad, &all(&z, "d_rgb")) < 1e-9, "{mesh}: lap_rgb gradient");

        // lap_scale: the subdivided mesh plus the original one on the first n_lr vertices, on
        // the linear scale (one channel here: the release repeats it three times).
        let z = read(&format!("lap_scale_{mesh}")).unwrap();
        let s: Vec<f64> = all(&z, "log_scale_f64").iter().map(|x| x.exp()).collect();
        let (idx, w) = lists(&z, "");
        let (lr_idx, lr_w) = lists(&z, "_lr");
        let n_lr = lr_idx.len() / 10;
        let (hr, _, g_hr) = laplacian_reg(&s, 1, &idx, &w, None, None);
        let (lr, _, g_lr) = laplacian_reg(&s[..n_lr], 1, &lr_idx, &lr_w, None, None);
        let want = z.scalar_f64("loss").unwrap();
        assert!((hr + lr - want).abs() < 1e-9 * want, "{mesh}: lap_scale {} vs {want}", hr + lr);
        let mut d_log: Vec<f64> = g_hr.iter().zip(&s).map(|(g, s)| g * s).collect();
        (0..n_lr).for_each(|v| d_log[v] += g_lr[v] * s[v]);
        assert!(rel_err_norm(&d_log, &all(&z, "d_log_scale")) < 1e-9, "{mesh}: lap_scale gradient");
    }
}

#[test]
fn gpu_regularisers_match_the_fixtures() {
    for dev in layouts() {
        gpu_regularisers_match_the_fixtures_on(&dev);
    }
}

fn gpu_regularisers_match_the_fixtures_on(dev: &persona_engine::Device) {
    let dev = dev.clone();
    for mesh in ["ico42", "uv242"] {
        let Some(z) = read(&format!("lap_mean_{mesh}")) else { return };
        let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        let (idx, w) = lists(&z, "");
        let n = idx.len() / 10;
        let lap = MeshLaplacian::new(&dev, &idx, &w).unwrap();
        let offset = Buffer::from_slice(&dev, "offset", &f32s(&all(&z, "mean_offset"))).unwrap();
        let use_t: Vec<bool> = all(&z, "use_template").iter().map(|&u| u != 0.0).collect();
        let base = laplacian::template_base(&dev, &idx, &w, &f32s(&all(&z, "template")), 3, &use_t).unwrap();
        let vw = Buffer::from_slice(&dev, "vw", &f32s(&all(&z, "vertex_weight"))).unwrap();
        let grad = Buffer::from_slice(&dev, "grad", &vec![0.25f32; 3 * n]).unwrap();
        let values = Buffer::new(&dev, "values", 16).unwrap();
        let z_rgb = read(&format!("lap_rgb_{mesh}")).unwrap();
        let rgb = Buffer::from_slice(&dev, "rgb", &f32s(&all(&z_rgb, "rgb"))).unwrap();
        let grad_rgb = Buffer::new(&dev, "grad_rgb", 12 * n as u64).unwrap();
        let mut rec = dev.recorder().unwrap();
        rec.fill(&grad_rgb, 0);
        let term = LapTerm { a: Strided { buf: &offset, stride: 3, offset: 0 }, b: None, base: Some(&base), vertex_weight: Some(&vw), channels: 3, weight: 2.0, grad: Strided { buf: &grad, stride: 3, offset: 0 } };
        lap.record(&mut rec, &term, &values, 0).unwrap();
        let term = LapTerm { a: Strided { buf: &rgb, stride: 3, offset: 0 }, b: None, base: None, vertex_weight: None, channels: 3, weight: 1.0, grad: Strided { buf: &grad_rgb, stride: 3, offset: 0 } };
        lap.record(&mut rec, &term, &values, 4).unwrap();
        rec.submit().unwrap();
        let v: Vec<f32> = values.read_vec(&dev, 2).unwrap();
        let want = z.scalar_f64("loss").unwrap();
        // The Laplacian of absolute positions would cancel in float32 (the fixtures' note); the
        // engine's mean term takes the offsets' alone, the template's part computed in f64
        // (1e-7 and 2e-5 measured, where the absolute positions' needed 1e-3).
        assert!((v[0] as f64 - want).abs() < 1e-5 * want, "{mesh}: GPU lap_mean {} vs {want}", v[0]);
        let got: Vec<f64> = grad.read_vec::<f32>(&dev, 3 * n).unwrap().iter().map(|&x| (x as f64 - 0.25) / 2.0).collect();
        assert!(rel_err_norm(&got, &all(&z, "d_mean_offset")) < 1e-4, "{mesh}: GPU lap_mean gradient {:.3e}", rel_err_norm(&got, &all(&z, "d_mean_offset")));
        let want = z_rgb.scalar_f64("loss").unwrap();
        assert!((v[1] as f64 - want).abs() < 1e-5 * want, "{mesh}: GPU lap_rgb {} vs {want}", v[1]);
        let got: Vec<f64> = grad_rgb.read_vec::<f32>(&dev, 3 * n).unwrap().iter().map(|&x| x as f64).collect();
        assert!(rel_err_norm(&got, &all(&z_rgb, "d_rgb")) < 1e-4, "{mesh}: GPU lap_rgb gradient");

        // The colours packed among sixteen channels as the trainer's features: from channel 0
        // (one vec4 texel a vertex in the texel layout) and from channel 5 (floats).
        let rgb_f = f32s(&all(&z_rgb, "rgb"));
        for offset in [0usize, 5] {
            let mut packed = vec![9.0f32; 16 * n];
            for i in 0..n {
                packed[16 * i + offset..16 * i + offset + 3].copy_from_slice(&rgb_f[3 * i..3 * i + 3]);
            }
            let packed = Buffer::from_slice(&dev, "packed", &packed).unwrap();
            let grad_p = Buffer::from_slice(&dev, "grad_packed", &vec![0.5f32; 16 * n]).unwrap();
            let mut rec = dev.recorder().unwrap();
            let term = LapTerm { a: Strided { buf: &packed, stride: 16, offset: offset as u32 }, b: None, base: None, vertex_weight: None, channels: 3, weight: 1.0, grad: Strided { buf: &grad_p, stride: 16, offset: offset as u32 } };
            lap.record(&mut rec, &term, &values, 8).unwrap();
            rec.submit().unwrap();
            let v: Vec<f32> = values.read_vec(&dev, 3).unwrap();
            assert!((v[2] as f64 - want).abs() < 1e-5 * want, "{mesh}: GPU lap_rgb from channel {offset}: {} vs {want}", v[2]);
            let g: Vec<f32> = grad_p.read_vec(&dev, 16 * n).unwrap();
            let got: Vec<f64> = (0..3 * n).map(|e| (g[16 * (e / 3) + offset + e % 3] - 0.5) as f64).collect();
            assert!(rel_err_norm(&got, &all(&z_rgb, "d_rgb")) < 1e-4, "{mesh}: GPU lap_rgb gradient from channel {offset}");
            assert!((0..16 * n).all(|e| (offset..offset + 3).contains(&(e % 16)) || g[e] == 0.5), "{mesh}: only the colours' channels change");
        }
    }
    assert_clean(&dev);
}

/// `hand_rgb_reg_*`: the hands' colours towards `rgb_aux` (detached), twin to 1e-9 and GPU to
/// float32, on colours stored with a stride (as the trainer's packed features) and a gradient
/// that is added to.
#[test]
fn hand_colour_regulariser_matches_the_fixtures() {
    use persona_engine::kernels::cpu::color_reg::color_reg;
    use persona_engine::passes::color_reg::ColorReg;
    let dev = device();
    for mesh in ["ico42", "uv242"] {
        let Some(z) = read(&format!("hand_rgb_reg_{mesh}")) else { return };
        let (rgb, aux) = (all(&z, "rgb_f64"), all(&z, "rgb_aux_f64"));
        let idx: Vec<u32> = all(&z, "is_hand").iter().enumerate().filter(|(_, &h)| h != 0.0).map(|(i, _)| i as u32).collect();
        assert!(!idx.is_empty() && idx.len() < rgb.len() / 3, "{mesh}: a proper subset of hands");
        let want = z.scalar_f64("loss").unwrap();
        let (loss, grad) = color_reg(&rgb, &aux, &idx);
        assert!((loss - want).abs() <= 1e-9 * want.abs() + 1e-15, "{mesh}: {loss} vs {want}");
        assert!(rel_err_norm(&grad, &all(&z, "d_rgb")) < 1e-9, "{mesh}: gradient");
        // The logit gradient is the colour's times sigmoid' (what activate_bwd applies after).
        let via_logit: Vec<f64> = grad.iter().zip(&rgb).map(|(g, s)| g * s * (1.0 - s)).collect();
        assert!(rel_err_norm(&via_logit, &all(&z, "d_rgb_logit")) < 1e-9, "{mesh}: logit gradient");

        let n = rgb.len() / 3;
        let stride = 4usize;
        let mut packed = vec![7.0f32; n * stride];
        for i in 0..n {
            for c in 0..3 {
                packed[i * stride + c] = rgb[3 * i + c] as f32;
            }
        }
        let aux32: Vec<f32> = aux.iter().map(|&x| x as f32).collect();
        let reg = ColorReg::new(&dev, "hand_rgb", &idx, &aux32).unwrap().unwrap();
        let rgb_buf = Buffer::from_slice(&dev, "rgb", &packed).unwrap();
        let grad_buf = Buffer::from_slice(&dev, "v_rgb", &vec![1.0f32; n * stride]).unwrap();
        let values = Buffer::from_slice(&dev, "values", &[0.0f32; 8]).unwrap();
        let mut rec = dev.recorder().unwrap();
        reg.record(&mut rec, &rgb_buf, stride as u32, &grad_buf, 2.0, &values, 16).unwrap();
        rec.submit().unwrap();
        let v: Vec<f32> = values.read_vec(&dev, 8).unwrap();
        assert!((v[4] as f64 - want).abs() < 1e-5 * want.abs() + 1e-9, "{mesh}: GPU value {} vs {want}", v[4]);
        assert!(v.iter().enumerate().all(|(k, &x)| k == 4 || x == 0.0), "other slots untouched");
        let g: Vec<f32> = grad_buf.read_vec(&dev, n * stride).unwrap();
        let got: Vec<f64> = (0..3 * n).map(|e| (g[(e / 3) * stride + e % 3] - 1.0) as f64 / 2.0).collect();
        assert!(rel_err_norm(&got, &all(&z, "d_rgb")) < 1e-5, "{mesh}: GPU gradient");
        assert!((0..n).all(|i| g[i * stride + 3] == 1.0), "the fourth channel is not touched");
        assert_clean(&dev);
    }
}

/// `lap_mean_refined_*`: the Laplacian of the refined posed means, weighted
/// `(1 - use_template) * vertex_weight` (the trainer's `refined_weight`), CPU twin to 1e-9 and
/// GPU to float32 (its gradient added to a posed-means gradient that is not zero).
#[test]
fn refined_means_laplacian_matches_the_fixtures() {
    for dev in layouts() {
        refined_means_laplacian_matches_the_fixtures_on(&dev);
    }
}

fn refined_means_laplacian_matches_the_fixtures_on(dev: &persona_engine::Device) {
    let dev = dev.clone();
    for mesh in ["ico42", "uv242"] {
        let Some(z) = read(&format!("lap_mean_refined_{mesh}")) else { return };
        let (idx, w) = lists(&z, "");
        let x = all(&z, "mean_3d_refined_f64");
        let n = x.len() / 3;
        let use_t = all(&z, "use_template");
        let vw: Vec<f64> = all(&z, "vertex_weight_f64").iter().zip(&use_t).map(|(&w, &u)| if u != 0.0 { 0.0 } else { w }).collect();
        assert!(vw.iter().any(|&w| w == 0.0) && vw.iter().any(|&w| w == 10.0), "{mesh}: template and boundary vertices present");
        let want = z.scalar_f64("loss").unwrap();
        let (loss, _, grad) = laplacian_reg(&x, 3, &idx, &w, None, Some(&vw));
        assert!((loss - want).abs() < 1e-9 * want.abs(), "{mesh}: {loss} vs {want}");
        assert!(rel_err_norm(&grad, &all(&z, "d_mean_3d_refined")) < 1e-9, "{mesh}: gradient");

        let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        let lap = MeshLaplacian::new(&dev, &idx, &w).unwrap();
        let means = Buffer::from_slice(&dev, "means", &f32s(&all(&z, "mean_3d_refined"))).unwrap();
        let vw_buf = Buffer::from_slice(&dev, "refined_weight", &f32s(&vw)).unwrap();
        let grad_buf = Buffer::from_slice(&dev, "v_means", &vec![-0.5f32; 3 * n]).unwrap();
        let values = Buffer::from_slice(&dev, "values", &[0.0f32; 8]).unwrap();
        let mut rec = dev.recorder().unwrap();
        let term = LapTerm { a: Strided { buf: &means, stride: 3, offset: 0 }, b: None, base: None, vertex_weight: Some(&vw_buf), channels: 3, weight: 4.0, grad: Strided { buf: &grad_buf, stride: 3, offset: 0 } };
        lap.record(&mut rec, &term, &values, 20).unwrap();
        rec.submit().unwrap();
        let v: Vec<f32> = values.read_vec(&dev, 8).unwrap();
        assert!((v[5] as f64 - want).abs() < 1e-3 * want, "{mesh}: GPU {} vs {want}", v[5]);
        let got: Vec<f64> = grad_buf.read_vec::<f32>(&dev, 3 * n).unwrap().iter().map(|&g| (g as f64 + 0.5) / 4.0).collect();
        let e = rel_err_norm(&got, &all(&z, "d_mean_3d_refined"));
        assert!(e < 1e-3, "{mesh}: GPU gradient {e:.3e}");
    }
    assert_clean(&dev);
}

/// `mouth_rgb_reg_*`: the inner mouth's colours towards the ring's mean colour (detached):
/// the twin to 1e-9, the GPU (`MouthReg`, the ring's mean computed in the recording) to
/// float32, and the ring as the release finds it: one ring of neighbours around the inner
/// mouth (`parts::grow` on the fixture's mesh).
#[test]
fn mouth_colour_regulariser_matches_the_fixtures() {
    use persona_engine::kernels::cpu::color_reg::color_reg;
    use persona_engine::passes::color_reg::MouthReg;
    use persona_engine::training::parts::grow;
    let dev = device();
    for mesh in ["ico42", "uv242"] {
        let Some(z) = read(&format!("mouth_rgb_reg_{mesh}")) else { return };
        let rgb = all(&z, "rgb_f64");
        let n = rgb.len() / 3;
        let list = |key: &str| all(&z, key).iter().enumerate().filter(|(_, &h)| h != 0.0).map(|(i, _)| i as u32).collect::<Vec<u32>>();
        let (inner, ring) = (list("is_mouth_in"), list("is_mouth_out"));
        assert!(!inner.is_empty() && !ring.is_empty() && inner.len() + ring.len() < n, "{mesh}: proper subsets");
        let target: Vec<f64> = (0..3).map(|c| ring.iter().map(|&i| rgb[3 * i as usize + c]).sum::<f64>() / ring.len() as f64).collect();
        assert!(rel_err_norm(&target, &all(&z, "target")) < 1e-12, "{mesh}: target");
        let want = z.scalar_f64("loss").unwrap();
        let (loss, grad) = color_reg(&rgb, &(0..3 * n).map(|k| target[k % 3]).collect::<Vec<f64>>(), &inner);
        assert!((loss - want).abs() <= 1e-9 * want.abs() + 1e-15, "{mesh}: {loss} vs {want}");
        assert!(rel_err_norm(&grad, &all(&z, "d_rgb")) < 1e-9, "{mesh}: gradient");
        // The ring: one neighbour ring around the inner mouth, less the inner mouth.
        if let Some(lap) = read(&format!("lap_mean_{mesh}")) {
            let faces: Vec<u32> = all(&lap, "faces").iter().map(|&f| f as u32).collect();
            if faces.iter().all(|&f| (f as usize) < n) {
                let mut is_in = vec![false; n];
                inner.iter().for_each(|&i| is_in[i as usize] = true);
                let g = grow(&faces, &is_in);
                let ours: Vec<u32> = (0..n as u32).filter(|&v| g[v as usize] && !is_in[v as usize]).collect();
                assert_eq!(ours, ring, "{mesh}: the ring around the inner mouth");
            }
        }
        let stride = 4usize;
        let mut packed = vec![7.0f32; n * stride];
        for i in 0..n {
            for c in 0..3 {
                packed[i * stride + c] = rgb[3 * i + c] as f32;
            }
        }
        let reg = MouthReg::new(&dev, &inner, &ring).unwrap().unwrap();
        let rgb_buf = Buffer::from_slice(&dev, "rgb", &packed).unwrap();
        let grad_buf = Buffer::from_slice(&dev, "v_rgb", &vec![1.0f32; n * stride]).unwrap();
        let values = Buffer::from_slice(&dev, "values", &[0.0f32; 8]).unwrap();
        let mut rec = dev.recorder().unwrap();
        reg.record(&mut rec, &rgb_buf, stride as u32, &grad_buf, 2.0, &values, 24).unwrap();
        rec.submit().unwrap();
        let t: Vec<f64> = reg.target(&dev).unwrap().iter().map(|&x| x as f64).collect();
        assert!(rel_err_norm(&t, &target) < 1e-6, "{mesh}: GPU target {t:?}");
        let v: Vec<f32> = values.read_vec(&dev, 8).unwrap();
        assert!((v[6] as f64 - want).abs() < 1e-5 * want.abs() + 1e-9, "{mesh}: GPU value {} vs {want}", v[6]);
        assert!(v.iter().enumerate().all(|(k, &x)| k == 6 || x == 0.0), "other slots untouched");
        let g: Vec<f32> = grad_buf.read_vec(&dev, n * stride).unwrap();
        let got: Vec<f64> = (0..3 * n).map(|e| (g[(e / 3) * stride + e % 3] - 1.0) as f64 / 2.0).collect();
        assert!(rel_err_norm(&got, &all(&z, "d_rgb")) < 1e-5, "{mesh}: GPU gradient");
        assert!((0..n).all(|i| g[i * stride + 3] == 1.0), "the fourth channel is not touched");
    }
    assert_clean(&dev);
}
