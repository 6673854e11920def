use persona_engine::io::scene::SceneFile;
use persona_engine::kernels::cpu::render::render_reference;
use persona_engine::{GpuGaussians, Renderer};
use persona_tests::device;
#[test]
fn dbg() {
    let dev = device();
    let mut r = Renderer::new(&dev).unwrap();
    let s = SceneFile::read(std::path::Path::new("/work/shared/fixtures/splat/classic_filter_96x80.npz")).unwrap();
    let mut s = s; if let Ok(v) = std::env::var("COMP") { s.settings.compensation = v == "1"; } if let Ok(v) = std::env::var("F2") { s.settings.filter2d = v.parse().unwrap(); }
    let g = GpuGaussians::upload(&dev, &s.gaussians).unwrap();
    let st = r.render(&g, &s.camera, &s.settings, false).unwrap();
    let img = r.images().unwrap();
    let (_t, last) = r.saved_state().unwrap();
    let gg = &s.gaussians;
    let c = render_reference(&s.camera.view(&s.settings), &gg.means, &gg.sigmas, &gg.opacities, &gg.features, 3, &s.settings.background);
    println!("isects gpu {} cpu {}", st.n_isects, c.n_isects);
    let ma: f32 = img.alpha.iter().sum::<f32>() / img.alpha.len() as f32;
    let mc: f64 = c.alpha.iter().sum::<f64>() / c.alpha.len() as f64;
    println!("alpha mean gpu {ma} cpu {mc}");
    let w = 96;
    for y in (0..80).step_by(8) { let mut l = String::new(); for x in (0..96).step_by(4) { let i = y*w+x; l += &format!("{}", if (img.alpha[i] as f64 - c.alpha[i]).abs() > 1e-3 { 'X' } else { '.' }); } println!("{l}"); }
    println!("last gpu {:?} cpu {:?}", &last[..10], &c.last[..10]);
}
#[test]
fn dbg_proj() {
    use persona_engine::kernels::cpu::project::project_splat;
    let dev = device();
    let mut r = Renderer::new(&dev).unwrap();
    let s = SceneFile::read(std::path::Path::new("/work/shared/fixtures/splat/classic_filter_96x80.npz")).unwrap();
    let g = GpuGaussians::upload(&dev, &s.gaussians).unwrap();
    r.render(&g, &s.camera, &s.settings, false).unwrap();
    let (sp, tc) = r.projection().unwrap();
    let v = s.camera.view(&s.settings);
    let gg = &s.gaussians;
    let mut bad = 0;
    for i in 0..gg.len() {
        let c = project_splat(&v, [gg.means[3*i] as f64, gg.means[3*i+1] as f64, gg.means[3*i+2] as f64], gg.sigmas[i] as f64, gg.opacities[i] as f64);
        let gpu = &sp[8*i..8*i+8];
        let cpu = [c.uv[0], c.uv[1], c.conic[0], c.conic[1], c.conic[2], c.opacity, c.z, 0.0];
        let d = gpu.iter().zip(cpu).map(|(a, b)| ((*a as f64 - b) / b.abs().max(1e-3)).abs()).fold(0.0, f64::max);
        if d > 1e-3 || tc[i] != c.tile_count() { bad += 1; if bad < 5 { println!("{i}: gpu {gpu:?} {} cpu {cpu:?} {}", tc[i], c.tile_count()); } }
    }
    println!("bad {bad}");
}
#[test]
fn dbg_last() {
    let dev = device();
    let mut r = Renderer::new(&dev).unwrap();
    let s = SceneFile::read(std::path::Path::new("/work/shared/fixtures/splat/classic_filter_96x80.npz")).unwrap();
    let g = GpuGaussians::upload(&dev, &s.gaussians).unwrap();
    r.render(&g, &s.camera, &s.settings, false).unwrap();
    let (t, last) = r.saved_state().unwrap();
    let gg = &s.gaussians;
    let c = render_reference(&s.camera.view(&s.settings), &gg.means, &gg.sigmas, &gg.opacities, &gg.features, 3, &s.settings.background);
    let mut n = 0;
    for i in 0..last.len() { if last[i] != c.last[i] || (t[i] as f64 - c.transmittance[i]).abs() > 1e-3 { n += 1; if n < 10 { println!("px {} {}: gpu last {} T {} cpu last {} T {}", i % 96, i / 96, last[i], t[i], c.last[i], c.transmittance[i]); } } }
    println!("differ {n}");
}
