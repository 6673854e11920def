//! Every case of `../shared/fixtures/splat/` (gsplat's float64 rasterizer): rgb, alpha and depth
//! within 1e-4, on the GPU and on the CPU reference.
use persona_engine::io::npz::Dim;
use persona_engine::io::scene::SceneFile;
use persona_engine::kernels::cpu::render::render_reference;
use persona_engine::{GpuGaussians, Renderer};
use persona_tests::{assert_clean, device, fixture, max_abs_diff};

const CASES: &[&str] = &[
    "tiny_64x48.npz",
    "classic_filter_96x80.npz",
    "edges_80x64.npz",
    "rotated_offcentre_120x90.npz",
    "dense_body_256x192.npz",
];

#[test]
fn fixtures_match_on_gpu_and_cpu() {
    let dev = device();
    let mut renderer = Renderer::new(&dev).unwrap();
    for case in CASES {
        let Some(path) = fixture(&format!("splat/{case}")) else { return };
        let s = SceneFile::read(&path).unwrap();
        let (h, w) = (s.camera.height as usize, s.camera.width as usize);
        let rgb = s.npz.f64s("rgb", &[Dim::Exactly(h), Dim::Exactly(w), Dim::Exactly(3)]).unwrap();
        let alpha = s.npz.f64s("alpha", &[Dim::Exactly(h), Dim::Exactly(w)]).unwrap();
        let depth = s.npz.f64s("depth", &[Dim::Exactly(h), Dim::Exactly(w)]).unwrap();

        let g = GpuGaussians::upload(&dev, &s.gaussians).unwrap();
        if std::env::var("FRESH").is_ok() { renderer = Renderer::new(&dev).unwrap(); }
        let fwd = renderer.render(&g, &s.camera, &s.settings, false).unwrap();
        let img = fwd.images().unwrap();
        let e = [max_abs_diff(&img.features, &rgb), max_abs_diff(&img.alpha, &alpha), max_abs_diff(&img.depth, &depth)];
        println!("{case}: gpu max |diff| rgb {:.2e} alpha {:.2e} depth {:.2e}", e[0], e[1], e[2]);
        assert!(e.iter().all(|&x| x <= 1e-4), "{case}: GPU differs from the fixture: {e:?}");

        let g = &s.gaussians;
        let r = render_reference(&s.camera.view(&s.settings), &g.means, &g.sigmas, &g.opacities, &g.features, 3, &s.settings.background);
        let to32 = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<_>>();
        let e = [max_abs_diff(&to32(&r.features), &rgb), max_abs_diff(&to32(&r.alpha), &alpha), max_abs_diff(&to32(&r.depth), &depth)];
        println!("{case}: cpu max |diff| rgb {:.2e} alpha {:.2e} depth {:.2e}", e[0], e[1], e[2]);
        assert!(e.iter().all(|&x| x <= 1e-4), "{case}: CPU reference differs from the fixture: {e:?}");
    }
    assert_clean(&dev);
}
