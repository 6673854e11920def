//! Random scenes, GPU against the f64 CPU reference: every channel count, the three filter
//! settings, rotated cameras, and the edge cases (behind the camera, near plane, huge, off
//! screen, sub-pixel, depth ties).
use persona_engine::kernels::cpu::project::project_splat;
use persona_engine::kernels::cpu::render::render_reference;
use persona_engine::{Device, DeviceOptions, GpuGaussians, Renderer};
use persona_tests::{assert_clean, device, max_abs_diff, random_scene, settings, Rng, SceneKind};

#[test]
fn random_scenes_match_the_cpu_reference() {
    // Both layouts of rasterize_fwd: a CPU device's (texels read per list entry) and the
    // GPU's (the splats staged in shared memory).
    random_scenes_match(&device());
    let gpu_layout = Device::new(&DeviceOptions { validation: true, gpu_layouts: true, ..Default::default() }).unwrap();
    assert!(!gpu_layout.info().cpu_layouts);
    random_scenes_match(&gpu_layout);
}

fn random_scenes_match(dev: &Device) {
    let mut renderer = Renderer::new(dev).unwrap();
    let mut rng = Rng::new(2024);
    let mut case = 0;
    for channels in [1usize, 3, 4, 7, 16] {
        for (width, height) in [(64u32, 48u32), (97, 61)] {
            for rotated in [false, true] {
                let kind = SceneKind { n: 400, channels, width, height, edge_cases: true, rotated };
                let (g, cam) = random_scene(&mut rng, kind);
                let s = settings(case, channels, &mut rng);
                case += 1;
                let gpu = GpuGaussians::upload(dev, &g).unwrap();
                let fwd = renderer.render(&gpu, &cam, &s, false).unwrap();
                let img = fwd.images().unwrap();
                let r = render_reference(&cam.view(&s), &g.means, &g.sigmas, &g.opacities, &g.features, channels, &s.background);
                let what = format!("case {case}: C={channels} {width}x{height} rotated={rotated} filter={:?}", (s.filter2d, s.compensation, s.filter3d));
                assert_eq!(fwd.stats.n_isects as u64, r.n_isects, "{what}: intersections");
                let e = [max_abs_diff(&img.features, &r.features), max_abs_diff(&img.alpha, &r.alpha), max_abs_diff(&img.depth, &r.depth)];
                assert!(e[0] <= 1e-4 && e[1] <= 1e-4 && e[2] <= 4e-4, "{what}: |GPU - CPU| = {e:?}");
                let (_, last) = fwd.saved_state().unwrap();
                assert!(last == r.last, "{what}: consumed-list counts differ");
            }
        }
    }
    assert_clean(dev);
}

#[test]
fn projection_matches_its_cpu_twin() {
    let dev = device();
    let mut renderer = Renderer::new(&dev).unwrap();
    let mut rng = Rng::new(77);
    for variant in 0..3 {
        let kind = SceneKind { n: 3000, channels: 3, width: 160, height: 120, edge_cases: true, rotated: variant == 1 };
        let (g, cam) = random_scene(&mut rng, kind);
        let s = settings(variant, 3, &mut rng);
        let gpu = GpuGaussians::upload(&dev, &g).unwrap();
        let (splat, counts) = renderer.render(&gpu, &cam, &s, false).unwrap().projection().unwrap();
        let view = cam.view(&s);
        for i in 0..g.len() {
            let m = [g.means[3 * i] as f64, g.means[3 * i + 1] as f64, g.means[3 * i + 2] as f64];
            let c = project_splat(&view, m, g.sigmas[i] as f64, g.opacities[i] as f64);
            assert_eq!(counts[i], if c.visible { c.tile_count() } else { 0 }, "Gaussian {i}: tile count");
            if !c.visible {
                continue;
            }
            let want = [c.uv[0], c.uv[1], c.conic[0], c.conic[1], c.conic[2], c.opacity, c.z, c.cull_q];
            let got = &splat[8 * i..8 * i + 8];
            for (k, (a, b)) in got.iter().zip(want).enumerate() {
                // Pixel positions to a thousandth of a pixel; the rest relative (xy against the conic's diagonal).
                let scale = match k { 0 | 1 => 10.0, 3 => want[2].abs().max(want[4].abs()), _ => b.abs() };
                assert!(((*a as f64) - b).abs() <= 1e-4 * scale.max(1e-3), "Gaussian {i} value {k}: GPU {a} CPU {b}");
            }
        }
    }
    assert_clean(&dev);
}

/// A scene on one side of the frame, so that most tiles hold no splat: where the forward
/// rasterizes only the tiles with splats (a CPU device's layout) the others are the background,
/// written without the rasterizer (filled where every channel's value is the same, copied from
/// a per-pixel background); every output (features, alpha, depth, transmittance, counts)
/// against the f64 reference, and the list against its twin. Also over a background whose
/// channels differ (every tile rasterized) and in the GPU's layout.
#[test]
fn sparse_scenes_fill_their_empty_tiles() {
    use persona_engine::kernels::cpu::render::{project_all, render_over, tile_list, tile_lists};
    for gpu_layouts in [false, true] {
        let dev = Device::new(&DeviceOptions { validation: true, gpu_layouts, ..Default::default() }).unwrap();
        let mut renderer = Renderer::new(&dev).unwrap();
        let mut rng = Rng::new(77);
        let channels = 4usize;
        let (g, cam) = random_scene(&mut rng, SceneKind { n: 120, channels, width: 160, height: 112, edge_cases: false, rotated: false });
        // Only the Gaussians left of x = -0.6 (about the frame's first 40 columns).
        let g = persona_tests::left_of(&g, -0.6);
        let gpu = GpuGaussians::upload(&dev, &g).unwrap();
        let px = (cam.width * cam.height) as usize;
        let bg_image: Vec<f32> = (0..px * channels).map(|_| rng.range(-1.0, 1.0) as f32).collect();
        let bg_buf = persona_engine::Buffer::from_slice(&dev, "bg", &bg_image).unwrap();
        for (name, background, per_pixel) in [("equal", vec![0.25f32; channels], false), ("unequal", vec![0.1, 0.9, 0.3, 0.0], false), ("per-pixel", vec![0.0; channels], true)] {
            let mut s = persona_engine::RenderSettings::persona(channels);
            s.background = background;
            let view = cam.view(&s);
            let lists = tile_lists(&view, &project_all(&view, &g.means, &g.sigmas, &g.opacities));
            let empty = lists.iter().filter(|l| l.is_empty()).count();
            assert!(empty > lists.len() / 2 && empty < lists.len(), "{name}: {empty} of {} tiles empty", lists.len());
            let fwd = persona_tests::frame_over(&dev, &mut renderer, &gpu, &cam, &s, per_pixel.then_some(&bg_buf));
            let what = format!("gpu_layouts={gpu_layouts} {name}");
            let listed = dev.info().cpu_layouts && name != "unequal";
            assert_eq!(fwd.tile_list.is_some(), listed, "{what}: the tile list taken");
            if let Some((list, args)) = &fwd.tile_list {
                let n = args.read_vec::<u32>(&dev, 3).unwrap();
                assert_eq!(&n[1..], &[1, 1], "{what}: the indirect dispatch's y and z");
                let mut got = list.read_vec::<u32>(&dev, n[0] as usize).unwrap();
                got.sort();
                let ranges = fwd.tile_ranges.read_vec::<u32>(&dev, 2 * lists.len()).unwrap();
                assert_eq!(got, tile_list(&ranges), "{what}: the listed tiles");
                let want: Vec<u32> = (0..lists.len() as u32).filter(|&t| !lists[t as usize].is_empty()).collect();
                assert_eq!(got, want, "{what}: the tiles with splats");
            }
            let img = fwd.images().unwrap();
            let r = render_over(&view, &g.means, &g.sigmas, &g.opacities, &g.features, channels, &s.background, per_pixel.then_some(&bg_image[..]));
            let (t, last) = fwd.saved_state().unwrap();
            let t64: Vec<f64> = t.iter().map(|&x| x as f64).collect();
            let e = [max_abs_diff(&img.features, &r.features), max_abs_diff(&img.alpha, &r.alpha), max_abs_diff(&img.depth, &r.depth), max_abs_diff(&t, &r.transmittance)];
            assert!(e.iter().all(|&x| x <= 4e-4), "{what}: |GPU - CPU| = {e:?}");
            assert!(last == r.last, "{what}: consumed-list counts differ");
            assert!(t64.iter().zip(&r.transmittance).filter(|(_, &w)| w == 1.0).count() > px / 2, "{what}: most pixels see no splat");
        }
        assert_clean(&dev);
    }
}

/// `tile_list` alone against its twin: 1,000 tiles (several workgroups, a last partial
/// subgroup), a third of them empty, through the plain dispatch and through the texel one with
/// no texel buffers (a kernel without descriptors pushes none).
#[test]
fn tile_list_matches_its_twin() {
    use persona_engine::kernels::cpu::render::tile_list;
    use persona_engine::kernels::{TileListPush, TILE_LIST};
    let dev = device();
    let mut rng = Rng::new(3);
    let tiles = 1000u32;
    let mut ranges = Vec::new();
    let mut at = 0u32;
    for _ in 0..tiles {
        let n = if rng.f64() < 0.33 { 0 } else { 1 + (rng.f64() * 5.0) as u32 };
        ranges.extend([at, at + n]);
        at += n;
    }
    let want = tile_list(&ranges);
    assert!(want.len() > 500 && want.len() < 800);
    let bufs = persona_engine::Buffer::from_slice(&dev, "ranges", &ranges).unwrap();
    for texel_path in [false, true] {
        let list = persona_engine::Buffer::new(&dev, "list", 4 * tiles as u64).unwrap();
        let args = persona_engine::Buffer::from_slice(&dev, "args", &[0u32, 1, 1]).unwrap();
        let push = TileListPush { tile_ranges: bufs.gpu(), list: list.gpu(), args: args.gpu(), tiles, _pad: 0 };
        let mut rec = dev.recorder().unwrap();
        if texel_path {
            rec.dispatch_texels(&TILE_LIST, &push, &Default::default(), &[], tiles as u64).unwrap();
        } else {
            rec.dispatch(&push, tiles as u64).unwrap();
        }
        rec.submit().unwrap();
        let n = args.read_vec::<u32>(&dev, 3).unwrap();
        assert_eq!(n, vec![want.len() as u32, 1, 1], "texel_path={texel_path}: the dispatch's counts");
        let mut got = list.read_vec::<u32>(&dev, want.len()).unwrap();
        got.sort();
        assert_eq!(got, want, "texel_path={texel_path}: the listed tiles");
    }
    assert_clean(&dev);
}
