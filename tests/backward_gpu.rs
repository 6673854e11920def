//! The GPU backward against the fixtures' gradients and the f64 CPU backward, with float
//! atomics, with the compare-and-swap fallback, and in deterministic mode (bitwise repeatable).
use persona_engine::io::npz::Dim;
use persona_engine::io::scene::SceneFile;
use persona_engine::kernels::cpu::render::{render_backward_reference, Gradients};
use persona_engine::passes::render_bwd::{Cotangents, GpuGradients};
use persona_engine::{Buffer, Device, DeviceOptions, GpuGaussians, Renderer};
use persona_tests::{assert_clean, device, fixture, merge_ties, random_scene, rel_err_norm, settings, tie_groups, Rng, SceneKind};

const CASES: &[&str] = &["tiny_64x48.npz", "classic_filter_96x80.npz", "edges_80x64.npz", "rotated_offcentre_120x90.npz", "dense_body_256x192.npz"];

fn to64(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

fn check_fixtures(dev: &Device, deterministic: bool) {
    let mut renderer = Renderer::new(dev).unwrap();
    for case in CASES {
        let Some(path) = fixture(&format!("splat/{case}")) else { return };
        let s = SceneFile::read(&path).unwrap();
        let (h, w, n) = (s.camera.height, s.camera.width, s.gaussians.len());
        let z = &s.npz;
        let (hu, wu) = (h as usize, w as usize);
        let g_rgb = z.f32s("g_rgb", &[Dim::Exactly(hu), Dim::Exactly(wu), Dim::Exactly(3)]).unwrap();
        let g_alpha = z.f32s("g_alpha", &[Dim::Exactly(hu), Dim::Exactly(wu)]).unwrap();
        let g_depth = z.f32s("g_depth", &[Dim::Exactly(hu), Dim::Exactly(wu)]).unwrap();
        let g = GpuGaussians::upload(dev, &s.gaussians).unwrap();
        let fwd = renderer.render(&g, &s.camera, &s.settings, false).unwrap();
        let cot = Cotangents::upload(dev, w, h, 3, &g_rgb, &g_alpha, &g_depth).unwrap();
        let mut grads = GpuGradients::new(dev, g.n, 3).unwrap();
        renderer.backward(&fwd, &g, &cot, &mut grads, deterministic).unwrap();
        let (dm, ds, dop, dc) = grads.read(dev).unwrap();
        let groups = tie_groups(&s.gaussians);
        for (key, got, width) in [("d_means", &dm, 3), ("d_sigmas", &ds, 1), ("d_colors", &dc, 3), ("d_opacities", &dop, 1)] {
            let shape = if width == 1 { vec![Dim::Exactly(n)] } else { vec![Dim::Exactly(n), Dim::Exactly(width)] };
            let want = z.f64s(key, &shape).unwrap();
            assert!(got.iter().all(|x| x.is_finite()), "{case} {key}: non-finite gradient");
            let e = rel_err_norm(&merge_ties(&to64(got), width, &groups), &merge_ties(&want, width, &groups));
            println!("{case} {key} (deterministic {deterministic}, float atomics {}): {e:.2e}", dev.info().float_atomics);
            assert!(e <= 1e-3, "{case} {key}: relative error norm {e:.3e}");
        }
    }
}

#[test]
fn gpu_backward_matches_the_fixtures_with_float_atomics() {
    let dev = device();
    check_fixtures(&dev, false);
    assert_clean(&dev);
}

#[test]
fn gpu_backward_matches_the_fixtures_with_the_cas_fallback() {
    persona_tests::vulkan_turn();
    let dev = Device::new(&DeviceOptions { validation: true, no_float_atomics: true, ..Default::default() }).unwrap();
    assert!(!dev.info().float_atomics);
    check_fixtures(&dev, false);
    assert_clean(&dev);
}

#[test]
fn gpu_backward_matches_the_fixtures_in_deterministic_mode() {
    let dev = device();
    check_fixtures(&dev, true);
    assert_clean(&dev);
}

/// The GPU backward of `fwd` with cotangents `cot`, with float atomics and deterministic,
/// against the twin's gradients `want` (tied Gaussians merged), each to 1e-3.
#[allow(clippy::too_many_arguments)]
fn backward_matches(dev: &Device, renderer: &Renderer, fwd: &persona_engine::Forward, gpu: &GpuGaussians, cot: &Cotangents, want: &Gradients, groups: &[usize], what: &str) {
    let channels = gpu.channels as usize;
    for deterministic in [false, true] {
        let mut grads = GpuGradients::new(dev, gpu.n, gpu.channels).unwrap();
        renderer.backward(fwd, gpu, cot, &mut grads, deterministic).unwrap();
        let (dm, ds, dop, dc) = grads.read(dev).unwrap();
        for (name, got, w, r) in [("means", &dm, 3, &want.means), ("sigmas", &ds, 1, &want.sigmas), ("opacities", &dop, 1, &want.opacities), ("features", &dc, channels, &want.features)] {
            let e = rel_err_norm(&merge_ties(&to64(got), w, groups), &merge_ties(r, w, groups));
            assert!(e <= 1e-3, "{what} deterministic={deterministic} {name}: {e:.3e}");
        }
    }
}

#[test]
fn gpu_backward_matches_the_fixtures_in_the_gpu_layout() {
    // On a CPU device the backward takes its wide layout (two rows per invocation); the
    // GPU's (one row) runs here too when asked.
    persona_tests::vulkan_turn();
    let dev = Device::new(&DeviceOptions { validation: true, gpu_layouts: true, ..Default::default() }).unwrap();
    assert!(!dev.info().cpu_layouts);
    check_fixtures(&dev, false);
    check_fixtures(&dev, true);
    assert_clean(&dev);
}

#[test]
fn gpu_backward_matches_the_cpu_on_random_scenes() {
    // The twin's gradients first, once for both layouts (the test's longest part, and other
    // tests use Vulkan meanwhile, in turns: `vulkan_turn`).
    let cases = random_scenes();
    persona_tests::vulkan_turn();
    // Both layouts of rasterize_bwd (the CPU device's wide one, and the GPU's).
    for gpu_layouts in [false, true] {
        let dev = Device::new(&DeviceOptions { validation: true, gpu_layouts, ..Default::default() }).unwrap();
        random_scenes_match(&dev, &cases);
        assert_clean(&dev);
    }
}

/// A random scene, its settings and cotangents, and the twin's gradients.
struct RandomCase {
    g: persona_engine::Gaussians,
    cam: persona_engine::Camera,
    s: persona_engine::RenderSettings,
    channels: usize,
    rotated: bool,
    gf: Vec<f32>,
    ga: Vec<f32>,
    gd: Vec<f32>,
    want: Gradients,
    groups: Vec<usize>,
}

fn random_scenes() -> Vec<RandomCase> {
    let mut rng = Rng::new(99);
    let mut cases = Vec::new();
    // Six channels: an even count whose last four are a partial vec4 (project_bwd's pairs).
    for channels in [1usize, 3, 6, 16] {
        for rotated in [false, true] {
            if channels == 6 && !rotated {
                continue;
            }
            let kind = SceneKind { n: 300, channels, width: 72, height: 56, edge_cases: true, rotated };
            let (g, cam) = random_scene(&mut rng, kind);
            let s = settings(cases.len(), channels, &mut rng);
            cases.push(random_case(g, cam, s, channels, rotated, &mut rng));
        }
    }
    // A sparse scene: the Gaussians left of x = -0.6 only, so that most tiles hold no splat,
    // over a grey background (a CPU device's rasterizers then take only the tiles with splats).
    let (g, cam) = random_scene(&mut rng, SceneKind { n: 200, channels: 3, width: 112, height: 80, edge_cases: false, rotated: false });
    let g = persona_tests::left_of(&g, -0.6);
    let s = persona_engine::RenderSettings { background: vec![0.4; 3], ..persona_engine::RenderSettings::persona(3) };
    cases.push(random_case(g, cam, s, 3, false, &mut rng));
    cases
}

/// Random cotangents for the scene, and the twin's gradients.
fn random_case(g: persona_engine::Gaussians, cam: persona_engine::Camera, s: persona_engine::RenderSettings, channels: usize, rotated: bool, rng: &mut Rng) -> RandomCase {
    let px = (cam.width * cam.height) as usize;
    let gf: Vec<f32> = (0..px * channels).map(|_| rng.range(-1.0, 1.0) as f32).collect();
    let ga: Vec<f32> = (0..px).map(|_| rng.range(-1.0, 1.0) as f32).collect();
    let gd: Vec<f32> = (0..px).map(|_| rng.range(-1.0, 1.0) as f32).collect();
    let want = render_backward_reference(&cam.view(&s), &g.means, &g.sigmas, &g.opacities, &g.features, channels, &s.background, &gf, &ga, &gd);
    let groups = tie_groups(&g);
    RandomCase { g, cam, s, channels, rotated, gf, ga, gd, want, groups }
}

fn random_scenes_match(dev: &Device, cases: &[RandomCase]) {
    let mut renderer = Renderer::new(dev).unwrap();
    for (i, c) in cases.iter().enumerate() {
        let gpu = GpuGaussians::upload(dev, &c.g).unwrap();
        let fwd = renderer.render(&gpu, &c.cam, &c.s, false).unwrap();
        let cot = Cotangents::upload(dev, c.cam.width, c.cam.height, c.channels as u32, &c.gf, &c.ga, &c.gd).unwrap();
        let layout = if dev.info().cpu_layouts { "cpu" } else { "gpu" };
        let what = format!("{layout} layout, case {} C={} rotated={} tile list {}", i + 1, c.channels, c.rotated, fwd.tile_list.is_some());
        if i + 1 == cases.len() {
            assert_eq!(fwd.tile_list.is_some(), dev.info().cpu_layouts, "{what}: the sparse case takes the tile list where the layout has one");
        }
        backward_matches(dev, &renderer, &fwd, &gpu, &cot, &c.want, &c.groups, &what);
        // With no depth cotangent (`depth_cotangent` false, as a loss without a depth term
        // sets it) the backward leaves the depth terms out: the gradients are the full
        // backward's with a zero depth cotangent.
        let zeros = vec![0.0f32; c.ga.len()];
        let cot0 = Cotangents::upload(dev, c.cam.width, c.cam.height, c.channels as u32, &c.gf, &c.ga, &zeros).unwrap();
        for deterministic in [false, true] {
            let read = |depth: bool| {
                cot0.depth_cotangent.store(depth, std::sync::atomic::Ordering::Relaxed);
                let mut grads = GpuGradients::new(dev, gpu.n, gpu.channels).unwrap();
                renderer.backward(&fwd, &gpu, &cot0, &mut grads, deterministic).unwrap();
                let (dm, ds, dop, dc) = grads.read(dev).unwrap();
                [dm, ds, dop, dc].map(|v| to64(&v))
            };
            let (full, cut) = (read(true), read(false));
            for (i, name) in ["means", "sigmas", "opacities", "features"].iter().enumerate() {
                let e = rel_err_norm(&cut[i], &full[i]);
                assert!(e <= 1e-6, "{what} deterministic={deterministic} {name} without the depth terms: {e:.3e}");
            }
        }
    }
}

/// Channels past `geometry_channels` (the training render's auxiliary colour and seam map)
/// give their features' gradient but none to the geometry, over the settings' background and
/// over a per-pixel one (`record_frame_over`, the frame behind the colours in training): the
/// GPU forward and backward against the twins, and the twin against a full backward whose
/// cotangent on those channels is zero. Channels past `cotangent_channels` (the seam map) are
/// not read: the backward equals the twin's with their cotangents zeroed. In the CPU
/// layouts and, run as well, the GPU's.
#[test]
fn detached_channels_and_per_pixel_backgrounds_match_the_twins() {
    for dev in persona_tests::layouts() {
        detached_channels_match(dev);
    }
}

fn detached_channels_match(dev: Device) {
    use persona_engine::kernels::cpu::render::{render_backward_detached, render_over};
    let mut renderer = Renderer::new(&dev).unwrap();
    let mut rng = Rng::new(41);
    let (channels, geo) = (16usize, 10usize);
    let (g, cam) = random_scene(&mut rng, SceneKind { n: 300, channels, width: 72, height: 56, edge_cases: true, rotated: true });
    let s = settings(0, channels, &mut rng);
    let px = (cam.width * cam.height) as usize;
    let gf: Vec<f32> = (0..px * channels).map(|_| rng.range(-1.0, 1.0) as f32).collect();
    let ga: Vec<f32> = (0..px).map(|_| rng.range(-1.0, 1.0) as f32).collect();
    let gd: Vec<f32> = (0..px).map(|_| rng.range(-1.0, 1.0) as f32).collect();
    let bg_image: Vec<f32> = (0..px * channels).map(|_| rng.range(-1.0, 1.0) as f32).collect();
    let view = cam.view(&s);
    let gpu = GpuGaussians::upload(&dev, &g).unwrap();
    let groups = tie_groups(&g);
    for per_pixel in [false, true] {
        let bg = per_pixel.then_some(&bg_image[..]);
        let want = render_backward_detached(&view, &g.means, &g.sigmas, &g.opacities, &g.features, channels, geo, &s.background, bg, &gf, &ga, &gd);
        let zeroed: Vec<f32> = gf.iter().enumerate().map(|(i, &x)| if i % channels >= geo { 0.0 } else { x }).collect();
        let full = render_backward_detached(&view, &g.means, &g.sigmas, &g.opacities, &g.features, channels, channels, &s.background, bg, &zeroed, &ga, &gd);
        let plain = render_backward_detached(&view, &g.means, &g.sigmas, &g.opacities, &g.features, channels, channels, &s.background, bg, &gf, &ga, &gd);
        assert!(rel_err_norm(&want.means, &full.means) < 1e-12 && rel_err_norm(&want.opacities, &full.opacities) < 1e-12, "the detached channels add no geometry gradient");
        assert!(rel_err_norm(&want.features, &plain.features) < 1e-12, "their features' gradient is unchanged");
        assert!(rel_err_norm(&want.means, &plain.means) > 1e-3, "the case has detached cotangents that would move the geometry");
        let bg_buf = Buffer::from_slice(&dev, "bg", &bg_image).unwrap();
        let fwd = persona_tests::frame_over(&dev, &mut renderer, &gpu, &cam, &s, per_pixel.then_some(&bg_buf));
        let img = fwd.images().unwrap();
        let ref_img = render_over(&view, &g.means, &g.sigmas, &g.opacities, &g.features, channels, &s.background, bg);
        let e = rel_err_norm(&to64(&img.features), &ref_img.features);
        assert!(e < 1e-4, "per_pixel={per_pixel}: forward features {e:.3e}");
        let mut cot = Cotangents::upload(&dev, cam.width, cam.height, channels as u32, &gf, &ga, &gd).unwrap();
        cot.geometry_channels = geo as u32;
        backward_matches(&dev, &renderer, &fwd, &gpu, &cot, &want, &groups, &format!("per_pixel={per_pixel}"));
        let live = 13usize;
        let cut: Vec<f32> = gf.iter().enumerate().map(|(i, &x)| if i % channels >= live { 0.0 } else { x }).collect();
        let want_cut = render_backward_detached(&view, &g.means, &g.sigmas, &g.opacities, &g.features, channels, geo, &s.background, bg, &cut, &ga, &gd);
        assert!(rel_err_norm(&want_cut.features, &want.features) > 1e-3, "the case has cotangents past channel {live}");
        cot.cotangent_channels = live as u32;
        backward_matches(&dev, &renderer, &fwd, &gpu, &cot, &want_cut, &groups, &format!("per_pixel={per_pixel} cotangent_channels={live}"));
    }
    assert_clean(&dev);
}

#[test]
fn deterministic_gradients_are_bitwise_repeatable() {
    let dev = device();
    let cloud = persona_engine::synth::body_cloud(30_000, 4);
    let cam = persona_engine::Camera::framing(96, 128);
    let s = persona_engine::RenderSettings::persona(3);
    let g = GpuGaussians::upload(&dev, &cloud).unwrap();
    let px = (cam.width * cam.height) as usize;
    let mut rng = Rng::new(1);
    let gf: Vec<f32> = (0..px * 3).map(|_| rng.range(-1.0, 1.0) as f32).collect();
    let zeros = vec![0.0f32; px];
    let cot = Cotangents::upload(&dev, cam.width, cam.height, 3, &gf, &zeros, &zeros).unwrap();
    let mut runs = Vec::new();
    for _ in 0..3 {
        let mut r = Renderer::new(&dev).unwrap();
        let fwd = r.render(&g, &cam, &s, false).unwrap();
        let mut grads = GpuGradients::new(&dev, g.n, 3).unwrap();
        r.backward(&fwd, &g, &cot, &mut grads, true).unwrap();
        let (a, b, c, d) = grads.read(&dev).unwrap();
        runs.push([a, b, c, d].concat().iter().map(|x| x.to_bits()).collect::<Vec<u32>>());
    }
    assert!(runs[0].iter().any(|&b| b != 0), "gradients are not all zero");
    assert!(runs[1] == runs[0] && runs[2] == runs[0], "deterministic gradients differ between runs");
    assert_clean(&dev);
}
