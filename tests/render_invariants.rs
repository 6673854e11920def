//! Invariants of the renderer: bitwise-equal repeated renders, the overflow path (a frame whose
//! intersections pass the capacity is detected and rendered again, identical), empty scenes.
use persona_engine::synth::body_cloud;
use persona_engine::Camera;
use persona_engine::{Gaussians, GpuGaussians, RenderSettings, Renderer};
use persona_tests::{assert_clean, device, random_scene, Rng, SceneKind};

#[test]
fn two_renders_are_bitwise_equal() {
    let dev = device();
    let cloud = body_cloud(20_000, 3);
    let cam = Camera::framing(128, 160);
    let s = RenderSettings::persona(3);
    let g = GpuGaussians::upload(&dev, &cloud).unwrap();
    let mut a = Renderer::new(&dev).unwrap();
    let fwd = a.render(&g, &cam, &s, false).unwrap();
    let first = fwd.images().unwrap();
    let fwd = a.render(&g, &cam, &s, false).unwrap();
    let second = fwd.images().unwrap();
    let mut b = Renderer::new(&dev).unwrap();
    let fwd = b.render(&g, &cam, &s, false).unwrap();
    let third = fwd.images().unwrap();
    for other in [&second, &third] {
        assert!(first.features.iter().zip(&other.features).all(|(x, y)| x.to_bits() == y.to_bits()), "features differ");
        assert!(first.alpha.iter().zip(&other.alpha).all(|(x, y)| x.to_bits() == y.to_bits()), "alpha differs");
        assert!(first.depth.iter().zip(&other.depth).all(|(x, y)| x.to_bits() == y.to_bits()), "depth differs");
    }
    assert!(first.alpha.iter().any(|&a| a > 0.5), "the body is in view");
    assert_clean(&dev);
}

#[test]
fn overflow_is_detected_and_the_frame_rendered_again() {
    let dev = device();
    let mut rng = Rng::new(5);
    let (g, cam) = random_scene(&mut rng, SceneKind { n: 3000, channels: 3, width: 200, height: 150, edge_cases: true, rotated: false });
    let s = RenderSettings::persona(3);
    let gpu = GpuGaussians::upload(&dev, &g).unwrap();
    let mut roomy = Renderer::new(&dev).unwrap();
    let want = roomy.render(&gpu, &cam, &s, false).unwrap();
    assert_eq!(want.stats.rerenders, 0);
    let mut tight = Renderer::new(&dev).unwrap();
    tight.set_initial_capacity(64);
    let got = tight.render(&gpu, &cam, &s, false).unwrap();
    assert!(got.stats.rerenders >= 1, "a 64-entry capacity must overflow ({} intersections)", got.stats.n_isects);
    assert_eq!(got.stats.n_isects, want.stats.n_isects);
    assert!(tight.capacity() >= got.stats.n_isects);
    let (a, b) = (want.images().unwrap(), got.images().unwrap());
    assert!(a.features.iter().zip(&b.features).all(|(x, y)| x.to_bits() == y.to_bits()));
    assert_clean(&dev);
}

#[test]
fn empty_and_invisible_scenes_show_the_background() {
    let dev = device();
    let cam = Camera::framing(40, 30);
    let s = RenderSettings { background: vec![0.25, 0.5, 0.75], ..RenderSettings::persona(3) };
    let mut r = Renderer::new(&dev).unwrap();
    let behind = Gaussians { means: vec![0.0, 0.9, 10.0], sigmas: vec![0.1], opacities: vec![1.0], features: vec![1.0, 0.0, 0.0], channels: 3 };
    for g in [Gaussians { channels: 3, ..Default::default() }, behind] {
        let gpu = GpuGaussians::upload(&dev, &g).unwrap();
        let st = r.render(&gpu, &cam, &s, false).unwrap();
        assert_eq!(st.stats.n_isects, 0);
        let img = st.images().unwrap();
        assert!(img.alpha.iter().all(|&a| a == 0.0) && img.depth.iter().all(|&d| d == 0.0));
        assert!(img.features.chunks(3).all(|p| p == [0.25, 0.5, 0.75]));
    }
    assert_clean(&dev);
}

#[test]
fn orbit_camera_at_angle_zero_is_the_framing_camera() {
    let (a, b) = (Camera::orbit(64, 48, 0.0), Camera::framing(64, 48));
    for i in 0..3 {
        assert!((a.trans[i] - b.trans[i]).abs() < 1e-12);
        for j in 0..3 {
            assert!((a.rot[i][j] - b.rot[i][j]).abs() < 1e-12);
        }
    }
}

#[test]
fn long_tile_lists_render_or_fail_clearly() {
    use persona_engine::kernels::cpu::render::{render_backward_reference, render_reference};
    use persona_engine::passes::render_bwd::{Cotangents, GpuGradients};
    use persona_tests::{max_abs_diff, rel_err_norm};
    let dev = device();
    let cam = persona_engine::Camera { rot: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], trans: [0.0, 0.0, 2.0], fx: 16.0, fy: 16.0, cx: 8.0, cy: 8.0, width: 16, height: 16 };
    let s = RenderSettings::persona(3);
    let mut rng = Rng::new(21);
    let scene = |n: usize, rng: &mut Rng| {
        let mut g = Gaussians { channels: 3, ..Default::default() };
        for _ in 0..n {
            // About a pixel wide and faint (just above the 1/255 cut): all in the one tile, none
            // saturates a pixel, so every pixel walks the whole list.
            g.means.extend([rng.range(-0.8, 0.8) as f32, rng.range(-0.8, 0.8) as f32, rng.range(-0.05, 0.05) as f32]);
            g.sigmas.push(0.125);
            g.opacities.push(0.01);
            g.features.extend([0.9f32, 0.5, 0.1]);
        }
        g
    };
    let g = scene(30_000, &mut rng);
    let mut r = Renderer::new(&dev).unwrap();
    let st = r.render(&GpuGaussians::upload(&dev, &g).unwrap(), &cam, &s, false).unwrap();
    assert!(st.stats.n_isects > 29_000, "the list is long: {}", st.stats.n_isects);
    let img = st.images().unwrap();
    let want = render_reference(&cam.view(&s), &g.means, &g.sigmas, &g.opacities, &g.features, 3, &s.background);
    assert!(max_abs_diff(&img.features, &want.features) < 1e-4, "a 30,000-entry list renders exactly");
    if dev.info().kind == "CPU" {
        let g = scene(70_000, &mut rng);
        let e = r.render(&GpuGaussians::upload(&dev, &g).unwrap(), &cam, &s, false).unwrap_err();
        assert!(e.to_string().contains("65,535"), "{e}");
    }
    // All in the tile's top-left 8x8 block (pixels 2-5), which never fills: the CPU layout's
    // culled walk then spends a loop round on every entry (its blend) and two on each
    // subgroup's worth of tests, so it takes lists up to 29,999 (here 25,000: about 31,000
    // rounds with 8 lanes) and a longer one the plain walk (56,000 would be about 70,000
    // rounds culled, past lavapipe's 65,535: a truncated image). The backward
    // (`rasterize_bwd_blocks` on a CPU device) culls and falls back the same way, checked
    // against the f64 twin.
    let corner = |n: usize, rng: &mut Rng| {
        let mut g = scene(n, rng);
        for i in 0..n {
            g.means[3 * i] = rng.range(-0.6, -0.52) as f32;
            g.means[3 * i + 1] = rng.range(-0.6, -0.52) as f32;
        }
        g
    };
    for n in [25_000, 56_000] {
        let g = corner(n, &mut rng);
        let gpu = GpuGaussians::upload(&dev, &g).unwrap();
        let fwd = r.render(&gpu, &cam, &s, false).unwrap();
        let img = fwd.images().unwrap();
        let want = render_reference(&cam.view(&s), &g.means, &g.sigmas, &g.opacities, &g.features, 3, &s.background);
        assert!(max_abs_diff(&img.features, &want.features) < 1e-4, "a {n}-entry list in one block renders exactly");
        assert!(img.alpha[16 * 7 + 7] == 0.0 && img.alpha[16 * 3 + 3] > 0.5, "the block's far corner stays empty");
        let gf: Vec<f32> = (0..256 * 3).map(|_| rng.range(-1.0, 1.0) as f32).collect();
        let ga: Vec<f32> = (0..256).map(|_| rng.range(-1.0, 1.0) as f32).collect();
        let gd: Vec<f32> = (0..256).map(|_| rng.range(-1.0, 1.0) as f32).collect();
        let cot = Cotangents::upload(&dev, 16, 16, 3, &gf, &ga, &gd).unwrap();
        let want = render_backward_reference(&cam.view(&s), &g.means, &g.sigmas, &g.opacities, &g.features, 3, &s.background, &gf, &ga, &gd);
        // f32 over tens of thousands of entries (the transmittance rebuilt by as many
        // divisions) against f64: the twin loosely, and the atomic build (on a CPU device the
        // blocks layout) tightly against the deterministic one (the wide layout, no culling).
        let read = |deterministic: bool| {
            let mut grads = GpuGradients::new(&dev, gpu.n, 3).unwrap();
            r.backward(&fwd, &gpu, &cot, &mut grads, deterministic).unwrap();
            let (dm, _, dop, dc) = grads.read(&dev).unwrap();
            [dm, dop, dc].map(|v| v.iter().map(|&x| x as f64).collect::<Vec<f64>>())
        };
        let (atomic, det) = (read(false), read(true));
        let loose = if n < 30_000 { 3e-3 } else { 5e-2 };
        for (k, (name, w)) in [("means", &want.means), ("opacities", &want.opacities), ("features", &want.features)].into_iter().enumerate() {
            let e = rel_err_norm(&atomic[k], w);
            assert!(e <= loose, "the backward of a {n}-entry list in one block against the twin: {name} {e:.3e}");
            let e = rel_err_norm(&atomic[k], &det[k]);
            assert!(e <= 1e-5, "the backward of a {n}-entry list in one block, atomic against deterministic: {name} {e:.3e}");
        }
    }
    assert_clean(&dev);
}
