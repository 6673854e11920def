//! LPIPS on the GPU against its CPU twin (random weights, sizes off the tile grid), the twin
//! against finite differences, and both against `../shared/fixtures/lpips/` (float64 PyTorch)
//! with the real weights (`tools/lpips-weights.sh`; required under CI).
use persona_engine::io::image::read_rgb;
use persona_engine::io::npz::{Dim, Npz};
use persona_engine::kernels::cpu::lpips::{lpips, Weights};
use persona_engine::kernels::lpips::LpipsNet;
use persona_engine::kernels::ImageView;
use persona_engine::passes::lpips::{Lpips, LpipsWeights};
use persona_engine::{Buffer, Device};
use persona_tests::{assert_clean, device, fixture, rel_err_norm, Rng};

/// The real weights, or None with a note outside CI.
fn real_weights(net: LpipsNet) -> Option<LpipsWeights> {
    let path = LpipsWeights::default_path();
    if !path.exists() {
        if std::env::var("CI").is_ok_and(|v| v == "true") {
            panic!("LPIPS weights {} missing (CI=true: .ci/run fetches them with tools/lpips-weights.sh)", path.display());
        }
        eprintln!("note: skipping, LPIPS weights {} not found (run tools/lpips-weights.sh)", path.display());
        return None;
    }
    Some(LpipsWeights::load(None, net).unwrap())
}

fn chw_to_hwc(v: &[f64], h: usize, w: usize) -> Vec<f32> {
    let mut o = vec![0f32; v.len()];
    for c in 0..3 {
        for p in 0..h * w {
            o[p * 3 + c] = v[c * h * w + p] as f32;
        }
    }
    o
}

fn hwc_to_chw(v: &[f32], h: usize, w: usize) -> Vec<f64> {
    let mut o = vec![0f64; v.len()];
    for c in 0..3 {
        for p in 0..h * w {
            o[c * h * w + p] = v[p * 3 + c] as f64;
        }
    }
    o
}

/// LPIPS(a, b) and d/da on the GPU, images [3,H,W]; the gradient with the term weight 1.
fn gpu(dev: &Device, wt: &LpipsWeights, a: &[f64], b: &[f64], h: u32, w: u32) -> (f64, Vec<f64>) {
    gpu_with(Lpips::new(dev, wt, w, h).unwrap(), dev, a, b, h, w)
}

fn gpu_with(lp: Lpips, dev: &Device, a: &[f64], b: &[f64], h: u32, w: u32) -> (f64, Vec<f64>) {
    let (hu, wu) = (h as usize, w as usize);
    let img = Buffer::from_slice(dev, "a", &chw_to_hwc(a, hu, wu)).unwrap();
    let target = Buffer::from_slice(dev, "b", &chw_to_hwc(b, hu, wu)).unwrap();
    let v = Buffer::from_slice(dev, "v", &vec![0f32; 3 * hu * wu]).unwrap();
    let mut rec = dev.recorder().unwrap();
    let view = ImageView { stride: 3, offset: 0, channels: 3, pixels: h * w };
    lp.record(&mut rec, &img, view, &target, Some((&v, 1.0))).unwrap();
    rec.submit().unwrap();
    (lp.value().unwrap() as f64, hwc_to_chw(&v.read_vec::<f32>(dev, 3 * hu * wu).unwrap(), hu, wu))
}

fn random_pair(rng: &mut Rng, h: u32, w: u32) -> (Vec<f64>, Vec<f64>) {
    let n = 3 * (h * w) as usize;
    let a: Vec<f64> = (0..n).map(|_| rng.f64()).collect();
    let b = a.iter().map(|&x| (x + 0.3 * rng.range(-1.0, 1.0)).clamp(0.0, 1.0)).collect();
    (a, b)
}

/// Both convolution paths (the shared-memory tile, a GPU's, and `conv_rows`, a CPU device's):
/// widths that leave partial row segments and tiles, layers narrower than a workgroup's lanes,
/// widths that are multiples of 4 (`conv_rows` reads blocks of four columns) and others.
#[test]
fn gpu_matches_the_cpu_twin_at_sizes_off_the_tile_grid() {
    // The twin's cases first (f64 convolutions, the test's longest part): other tests use
    // Vulkan meanwhile, which they do in turns (`vulkan_turn`).
    let mut rng = Rng::new(11);
    let cases: Vec<_> = [(LpipsNet::Vgg, 37, 53), (LpipsNet::Alex, 47, 63), (LpipsNet::Vgg, 16, 36), (LpipsNet::Vgg, 21, 70)]
        .into_iter()
        .map(|(net, h, w)| {
            let wt = LpipsWeights::random(net, 5);
            let (a, b) = random_pair(&mut rng, h, w);
            let (v_cpu, g_cpu) = lpips(&wt.to_cpu(), &a, &b, h, w);
            (net, h, w, wt, a, b, v_cpu, g_cpu)
        })
        .collect();
    let dev = device();
    for (net, h, w, wt, a, b, v_cpu, g_cpu) in cases {
        assert!(v_cpu > 1e-3, "{net:?}: a distance of {v_cpu} tests nothing");
        for rows in [false, true] {
            let (v_gpu, g_gpu) = gpu_with(Lpips::new(&dev, &wt, w, h).unwrap().with_row_kernel(rows), &dev, &a, &b, h, w);
            assert!(((v_gpu - v_cpu) / v_cpu).abs() < 1e-4, "{net:?} {h}x{w} rows {rows}: {v_gpu} vs {v_cpu}");
            let e = rel_err_norm(&g_gpu, &g_cpu);
            assert!(e < 1e-3, "{net:?} {h}x{w} rows {rows}: gradient error {e:.3e}");
        }
    }
    assert_clean(&dev);
}

/// A factor on the GPU (`record_scaled`: the photo's seam weights' mean in training) scales
/// the gradient with the weight and leaves the distance alone.
#[test]
fn a_gpu_factor_scales_the_gradient() {
    let dev = device();
    let mut rng = Rng::new(12);
    let (h, w) = (37u32, 45u32);
    let wt = LpipsWeights::random(LpipsNet::Alex, 6);
    let (a, b) = random_pair(&mut rng, h, w);
    let (v1, g1) = gpu(&dev, &wt, &a, &b, h, w);
    let lp = Lpips::new(&dev, &wt, w, h).unwrap();
    let (hu, wu) = (h as usize, w as usize);
    let img = Buffer::from_slice(&dev, "a", &chw_to_hwc(&a, hu, wu)).unwrap();
    let target = Buffer::from_slice(&dev, "b", &chw_to_hwc(&b, hu, wu)).unwrap();
    let v = Buffer::from_slice(&dev, "v", &vec![0f32; 3 * hu * wu]).unwrap();
    let factor = Buffer::from_slice(&dev, "factor", &[0.25f32]).unwrap();
    let mut rec = dev.recorder().unwrap();
    let view = ImageView { stride: 3, offset: 0, channels: 3, pixels: h * w };
    lp.record_scaled(&mut rec, &img, view, &target, Some((&v, 2.0)), Some(&factor)).unwrap();
    rec.submit().unwrap();
    let g: Vec<f64> = hwc_to_chw(&v.read_vec::<f32>(&dev, 3 * hu * wu).unwrap(), hu, wu);
    let half: Vec<f64> = g1.iter().map(|x| 0.5 * x).collect();
    assert!((lp.value().unwrap() as f64 - v1).abs() < 1e-7 * v1.abs().max(1.0), "the distance is not scaled");
    assert!(rel_err_norm(&g, &half) < 1e-6, "weight 2 x factor 0.25 halves the gradient ({:.3e})", rel_err_norm(&g, &half));
    assert_clean(&dev);
}

/// The twin's gradient along random directions against central differences (f64).
#[test]
fn cpu_twin_gradient_matches_finite_differences() {
    let mut rng = Rng::new(12);
    for (net, h, w) in [(LpipsNet::Vgg, 18, 20), (LpipsNet::Alex, 35, 31)] {
        let wt: Weights = LpipsWeights::random(net, 6).to_cpu();
        let (a, b) = random_pair(&mut rng, h, w);
        let (_, g) = lpips(&wt, &a, &b, h, w);
        for _ in 0..3 {
            let dir: Vec<f64> = (0..a.len()).map(|_| rng.range(-1.0, 1.0)).collect();
            let eps = 1e-6;
            let at = |t: f64| lpips(&wt, &a.iter().zip(&dir).map(|(x, d)| x + t * d).collect::<Vec<_>>(), &b, h, w).0;
            let fd = (at(eps) - at(-eps)) / (2.0 * eps);
            let an: f64 = g.iter().zip(&dir).map(|(x, d)| x * d).sum();
            assert!((fd - an).abs() <= 1e-5 * an.abs().max(1e-3), "{net:?}: finite difference {fd} vs gradient {an}");
        }
    }
}

/// The GPU gradient along a direction against f32 central differences of the GPU distance.
#[test]
fn gpu_gradient_matches_finite_differences() {
    let dev = device();
    let mut rng = Rng::new(13);
    let (h, w) = (24, 20);
    let wt = LpipsWeights::random(LpipsNet::Vgg, 7);
    let (a, b) = random_pair(&mut rng, h, w);
    let (_, g) = gpu(&dev, &wt, &a, &b, h, w);
    let dir: Vec<f64> = (0..a.len()).map(|_| rng.range(-1.0, 1.0)).collect();
    let eps = 2.5e-4;
    let at = |t: f64| gpu(&dev, &wt, &a.iter().zip(&dir).map(|(x, d)| x + t * d).collect::<Vec<_>>(), &b, h, w).0;
    let fd = (at(eps) - at(-eps)) / (2.0 * eps);
    let an: f64 = g.iter().zip(&dir).map(|(x, d)| x * d).sum();
    assert!((fd - an).abs() <= 0.02 * an.abs(), "finite difference {fd} vs gradient {an}");
    assert_clean(&dev);
}

struct Case {
    net: LpipsNet,
    h: u32,
    w: u32,
    a: Vec<f64>,
    b: Vec<f64>,
    value: f64,
    grad: Vec<f64>,
}

fn case(name: &str) -> Option<Case> {
    let z = Npz::read(&fixture(&format!("lpips/{name}"))?).unwrap();
    let net = LpipsNet::parse(z.string("net").unwrap()).unwrap();
    let s = z.get("rendered", &[Dim::Exactly(3), Dim::Any, Dim::Any]).unwrap().shape.clone();
    let dims = [Dim::Exactly(3), Dim::Exactly(s[1]), Dim::Exactly(s[2])];
    Some(Case {
        net,
        h: s[1] as u32,
        w: s[2] as u32,
        a: z.f64s("rendered", &dims).unwrap(),
        b: z.f64s("target", &dims).unwrap(),
        value: z.scalar_f64("lpips").unwrap(),
        grad: z.f64s("d_rendered", &dims).unwrap(),
    })
}

const CASES: [&str; 4] = ["alex_32x48.npz", "alex_64x64.npz", "vgg_32x48.npz", "vgg_64x64.npz"];

#[test]
fn cpu_twin_matches_the_fixtures() {
    for name in CASES {
        let Some(c) = case(name) else { return };
        let Some(wt) = real_weights(c.net) else { return };
        let (v, g) = lpips(&wt.to_cpu(), &c.a, &c.b, c.h, c.w);
        assert!((v - c.value).abs() < 1e-6, "{name}: {v} vs {}", c.value);
        let e = rel_err_norm(&g, &c.grad);
        assert!(e < 1e-5, "{name}: gradient error {e:.3e}");
    }
}

#[test]
fn gpu_matches_the_fixtures() {
    let dev = device();
    for name in CASES {
        let Some(c) = case(name) else { return };
        let Some(wt) = real_weights(c.net) else { return };
        let (v, g) = gpu(&dev, &wt, &c.a, &c.b, c.h, c.w);
        assert!((v - c.value).abs() < 1e-4, "{name}: {v} vs {}", c.value);
        let e = rel_err_norm(&g, &c.grad);
        assert!(e < 1e-3, "{name}: gradient error {e:.3e}");
    }
    assert_clean(&dev);
}

/// The LPIPS authors' example images: the published distances on the GPU (the twin matches
/// the fixtures above).
#[test]
fn reference_pair_gives_the_published_distances() {
    let dev = device();
    let Some(dir) = fixture("lpips/reference") else { return };
    let load = |n: &str| {
        let (w, h, rgb) = read_rgb(&dir.join(n)).unwrap();
        (w, h, hwc_to_chw(&rgb, h as usize, w as usize))
    };
    let (w, h, r) = load("ex_ref.png");
    let (_, _, p0) = load("ex_p0.png");
    let (_, _, p1) = load("ex_p1.png");
    for (net, want) in [(LpipsNet::Alex, [0.7219, 0.1376]), (LpipsNet::Vgg, [0.5686, 0.4217])] {
        let Some(wt) = real_weights(net) else { return };
        for (p, want) in [(&p0, want[0]), (&p1, want[1])] {
            let (v, _) = gpu(&dev, &wt, &r, p, h, w);
            assert!((v - want).abs() < 1e-4, "{net:?} GPU: {v} vs {want}");
        }
    }
    assert_clean(&dev);
}
