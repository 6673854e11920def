//! Fitting: a 128x128 target rendered from a hidden random scene is fitted to 30 dB PSNR or
//! more within 300 steps (fixed seed; the test checks quality, not time). Also Adam's GPU step
//! against its CPU twin, and non-finite gradients reported by name.
use persona_engine::kernels::cpu::adam::adam_step;
use persona_engine::training::adam::{Adam, GroupConfig, Schedule};
use persona_engine::training::fit::{FitConfig, Fitter};
use persona_engine::{Buffer, Camera, Error, Gaussians, GpuGaussians, RenderSettings, Renderer};
use persona_tests::{assert_clean, device, Rng};

/// A hidden scene of 120 Gaussians of 2 to 12 pixels, seen by the fit's camera.
fn hidden_target(dev: &persona_engine::Device, w: u32, h: u32) -> Vec<f32> {
    let cam = Camera::fit(w, h);
    let mut rng = Rng::new(31);
    let mut g = Gaussians { channels: 3, ..Default::default() };
    for _ in 0..120 {
        let z = rng.range(1.5, 2.5);
        let (u, v) = (rng.range(0.0, w as f64), rng.range(0.0, h as f64));
        g.means.extend([((u - cam.cx) / cam.fx * z) as f32, ((v - cam.cy) / cam.fy * z) as f32, z as f32]);
        g.sigmas.push((rng.range(2.0, 12.0) * z / cam.fx) as f32);
        g.opacities.push(rng.range(0.5, 0.95) as f32);
        g.features.extend([rng.f64() as f32, rng.f64() as f32, rng.f64() as f32]);
    }
    let s = RenderSettings { filter2d: 0.1, compensation: true, filter3d: 0.0, background: vec![0.0; 3] };
    let mut r = Renderer::new(dev).unwrap();
    let fwd = r.render(&GpuGaussians::upload(dev, &g).unwrap(), &cam, &s, false).unwrap();
    fwd.images().unwrap().features
}

#[test]
fn fits_a_hidden_scene_to_30_db_within_300_steps() {
    let dev = device();
    let target = hidden_target(&dev, 128, 128);
    let cfg = FitConfig { gaussians: 2000, steps: 300, seed: 7, ..Default::default() };
    let mut fit = Fitter::new(&dev, &target, 128, 128, &cfg).unwrap();
    let mut best = 0.0f64;
    let mut first = None;
    for _ in 0..cfg.steps {
        let r = fit.step().unwrap();
        first.get_or_insert(r.psnr);
        best = best.max(r.psnr);
        if r.step % 50 == 0 {
            println!("step {}: loss {:.4}, PSNR {:.2} dB", r.step, r.loss, r.psnr);
        }
    }
    let (_, img) = fit.result().unwrap();
    let mse = img.iter().zip(&target).map(|(a, b)| ((a - b) as f64).powi(2)).sum::<f64>() / target.len() as f64;
    let final_psnr = -10.0 * mse.log10();
    println!("PSNR: first {:.2} dB, final {final_psnr:.2} dB", first.unwrap());
    assert!(final_psnr >= 30.0, "final PSNR {final_psnr:.2} dB < 30 dB");
    assert!(final_psnr > first.unwrap() + 3.0, "the fit improved");
    assert_clean(&dev);
}

#[test]
fn adam_matches_its_cpu_twin_with_a_schedule() {
    let dev = device();
    // An odd count: the kernel takes two parameters an invocation, the last one alone; a
    // multiple of 4: four an invocation on a CPU device (QUADS, vec4 texels).
    for n in [5001usize, 5000] {
        let mut rng = Rng::new(4);
        let init: Vec<f32> = (0..n).map(|_| rng.range(-1.0, 1.0) as f32).collect();
        let cfg = GroupConfig { name: "p".into(), lr: 0.01, beta1: 0.8, beta2: 0.99, eps: 1e-8 };
        let mut adam = Adam::new(&dev, vec![(cfg.clone(), init.clone())]).unwrap();
        adam.schedule = Some(Schedule { total_steps: 4, at_fraction: 0.5, factor: 0.1 });
        let (mut p, mut m, mut v) = (init.iter().map(|&x| x as f64).collect::<Vec<_>>(), vec![0.0; n], vec![0.0; n]);
        for t in 1..=4u32 {
            let grad: Vec<f32> = (0..n).map(|_| rng.range(-2.0, 2.0) as f32).collect();
            adam.group("p").grad.write(&dev, 0, persona_engine::kernels::bytemuck_cast(&grad)).unwrap();
            let mut rec = dev.recorder().unwrap();
            adam.record_step(&mut rec, None).unwrap();
            rec.submit().unwrap();
            adam.finish_step();
            adam.check().unwrap();
            let lr = if t - 1 >= 2 { 0.001 } else { 0.01 };
            let g64: Vec<f64> = grad.iter().map(|&x| x as f64).collect();
            adam_step(&mut p, &g64, &mut m, &mut v, t, lr, 0.8, 0.99, 1e-8);
        }
        let got: Vec<f32> = adam.group("p").param.read_vec(&dev, n).unwrap();
        let e = got.iter().zip(&p).map(|(a, b)| (*a as f64 - b).abs()).fold(0.0, f64::max);
        assert!(e < 1e-5, "Adam GPU vs CPU at {n} parameters: {e:.3e}");
    }
    assert_clean(&dev);
}

#[test]
fn add_vectors_sums_every_element_in_place_and_out_of_place() {
    use persona_engine::passes::record_add_vectors;
    let dev = device();
    // Four elements an invocation: a multiple of 4, a partial last four, one element, and a
    // count short of its buffers (the floats past it stay as they were).
    for (n, len) in [(4096usize, 4096usize), (4099, 4099), (1, 1), (1030, 1033)] {
        let mut rng = Rng::new(n as u64);
        let a: Vec<f32> = (0..len).map(|_| rng.range(-1.0, 1.0) as f32).collect();
        let b: Vec<f32> = (0..len).map(|_| rng.range(-1.0, 1.0) as f32).collect();
        let (ga, gb) = (Buffer::from_slice(&dev, "a", &a).unwrap(), Buffer::from_slice(&dev, "b", &b).unwrap());
        let out = Buffer::from_slice(&dev, "out", &vec![7.0f32; len]).unwrap();
        let mut rec = dev.recorder().unwrap();
        record_add_vectors(&mut rec, &ga, &gb, &out, n as u64).unwrap();
        rec.submit().unwrap();
        let mut rec = dev.recorder().unwrap();
        record_add_vectors(&mut rec, &ga, &gb, &ga, n as u64).unwrap();
        rec.submit().unwrap();
        let want: Vec<f32> = (0..len).map(|i| if i < n { a[i] + b[i] } else { 7.0 }).collect();
        assert_eq!(out.read_vec::<f32>(&dev, len).unwrap(), want, "out = a + b, {n} of {len}");
        let want: Vec<f32> = (0..len).map(|i| if i < n { a[i] + b[i] } else { a[i] }).collect();
        assert_eq!(ga.read_vec::<f32>(&dev, len).unwrap(), want, "a += b, {n} of {len}");
    }
    assert_clean(&dev);
}

#[test]
fn activations_and_their_backward_match_the_cpu() {
    use persona_engine::passes::{record_activate, record_activate_bwd};
    let dev = device();
    // Four values an invocation: a multiple of 4, a partial last four, one value.
    for n in [4096usize, 4099, 1] {
        let mut rng = Rng::new(n as u64 + 5);
        let raw: Vec<f32> = (0..n).map(|_| rng.range(-4.0, 4.0) as f32).collect();
        let g: Vec<f32> = (0..n).map(|_| rng.range(-1.0, 1.0) as f32).collect();
        let (raw_b, g_b) = (Buffer::from_slice(&dev, "raw", &raw).unwrap(), Buffer::from_slice(&dev, "g", &g).unwrap());
        let (act_b, v_raw) = (Buffer::new(&dev, "act", 4 * n as u64).unwrap(), Buffer::new(&dev, "v_raw", 4 * n as u64).unwrap());
        for mode in [0u32, 1] {
            let mut rec = dev.recorder().unwrap();
            record_activate(&mut rec, &raw_b, &act_b, n as u64, mode).unwrap();
            record_activate_bwd(&mut rec, &act_b, &g_b, &v_raw, n as u64, mode).unwrap();
            rec.submit().unwrap();
            let (act, v): (Vec<f32>, Vec<f32>) = (act_b.read_vec(&dev, n).unwrap(), v_raw.read_vec(&dev, n).unwrap());
            for i in 0..n {
                let x = raw[i] as f64;
                let (y, dy) = if mode == 0 { (x.exp(), x.exp()) } else { let s = 1.0 / (1.0 + (-x).exp()); (s, s * (1.0 - s)) };
                assert!((act[i] as f64 - y).abs() <= 1e-6 * y.abs().max(1.0), "mode {mode}, {n} values: value {i} {} vs {y}", act[i]);
                let want = g[i] as f64 * dy;
                assert!((v[i] as f64 - want).abs() <= 1e-5 * dy.max(1.0), "mode {mode}, {n} values: gradient {i} {} vs {want}", v[i]);
            }
        }
    }
    assert_clean(&dev);
}

#[test]
fn non_finite_gradients_are_reported_and_not_applied() {
    let dev = device();
    let init = vec![0.5f32; 1000];
    let mut adam = Adam::new(&dev, vec![(GroupConfig::new("opacity_logits", 0.1), init.clone())]).unwrap();
    let mut grad = vec![1.0f32; 1000];
    grad[3] = f32::NAN;
    grad[10] = f32::INFINITY;
    grad[11] = f32::NEG_INFINITY;
    adam.group("opacity_logits").grad.write(&dev, 0, persona_engine::kernels::bytemuck_cast(&grad)).unwrap();
    let mut rec = dev.recorder().unwrap();
    adam.record_step(&mut rec, None).unwrap();
    rec.submit().unwrap();
    let e = adam.check().unwrap_err();
    assert!(matches!(e, Error::NonFinite { count: 3, .. }), "{e}");
    assert!(e.to_string().contains("opacity_logits") && e.to_string().contains("3 non-finite"), "{e}");
    let got: Vec<f32> = adam.group("opacity_logits").param.read_vec(&dev, 1000).unwrap();
    assert!(got.iter().all(|x| x.is_finite()));
    assert_eq!(got[3], 0.5, "a NaN gradient leaves its parameter as it was");
    assert!(got[0] < 0.5, "finite gradients were applied");
    assert_clean(&dev);
}

#[test]
fn a_guarded_step_moves_nothing_when_its_sort_overflowed() {
    let dev = device();
    let init = vec![0.25f32; 300];
    let mut adam = Adam::new(&dev, vec![(GroupConfig::new("p", 0.1), init.clone())]).unwrap();
    adam.group("p").grad.write(&dev, 0, persona_engine::kernels::bytemuck_cast(&[1.0f32; 300])).unwrap();
    for (overflowed, moved) in [(1u32, false), (0, true)] {
        let guard = Buffer::from_slice(&dev, "guard", &[0u32, 0, 0, 0, 0, 0, overflowed, 0]).unwrap();
        let mut rec = dev.recorder().unwrap();
        adam.record_step(&mut rec, Some(&guard)).unwrap();
        rec.submit().unwrap();
        let got: Vec<f32> = adam.group("p").param.read_vec(&dev, 300).unwrap();
        assert_eq!(got.iter().any(|&x| x != 0.25), moved, "overflowed = {overflowed}");
    }
    assert_clean(&dev);
}
