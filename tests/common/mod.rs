//! Helpers shared by the integration tests: a validated device, fixtures, a seeded RNG.
pub mod host;
use persona_engine::device::ash::{self, vk};
use persona_engine::{Device, DeviceOptions};
use std::cell::RefCell;
use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard, OnceLock};

/// A device with the Khronos validation layer on. Tests end with `assert_clean`.
pub fn device() -> Device {
    vulkan_turn();
    let dev = Device::new(&DeviceOptions { validation: true, ..Default::default() }).expect("open a Vulkan device with validation");
    assert!(dev.validation_enabled());
    dev
}

/// `device()`, and on a CPU device (lavapipe) the same device again in the GPU's layouts
/// (`DeviceOptions::gpu_layouts`), so that both kernel paths run: a test loops over these.
pub fn layouts() -> Vec<Device> {
    let dev = device();
    let gpu = dev.info().cpu_layouts.then(|| Device::new(&DeviceOptions { validation: true, gpu_layouts: true, ..Default::default() }).expect("open a validated device in the GPU's layouts"));
    std::iter::once(dev).chain(gpu).collect()
}

/// Vulkan tests of one process take turns; a test calls this before its first Vulkan object
/// (`device` and `layouts` do). The Khronos validation layer before 1.4.304 (Debian 12 ships
/// 1.3.239) keeps every instance's and device's state in one global map that each call reads
/// and that creating or destroying an instance or device changes without a lock: a device
/// opened or closed by one test while another test's thread made calls crashed the layer (a
/// segfault, or a C++ exception that aborted the whole test binary in CI). The turn is held
/// from the first call until the test's thread ends; CPU-only tests still run side by side, and
/// with a newer layer (which locks that map itself) there is no turn.
pub fn vulkan_turn() {
    static TURN: Mutex<()> = Mutex::new(());
    thread_local! {
        static HELD: RefCell<Option<MutexGuard<'static, ()>>> = const { RefCell::new(None) };
    }
    if !racy_validation_layer() {
        return;
    }
    HELD.with(|held| {
        let mut held = held.borrow_mut();
        if held.is_none() {
            // A test that failed while holding the turn poisons it; the next one still runs.
            *held = Some(TURN.lock().unwrap_or_else(|e| e.into_inner()));
        }
    });
}

/// Whether the installed validation layer is one whose global state is unlocked (before 1.4.304).
fn racy_validation_layer() -> bool {
    static RACY: OnceLock<bool> = OnceLock::new();
    *RACY.get_or_init(|| {
        // SAFETY: loading the Vulkan loader and a query that needs no instance.
        let layers = match unsafe { ash::Entry::load() } {
            Ok(entry) => unsafe { entry.enumerate_instance_layer_properties() }.unwrap_or_default(),
            Err(_) => return false,
        };
        layers
            .iter()
            .find(|l| l.layer_name_as_c_str().is_ok_and(|n| n == c"VK_LAYER_KHRONOS_validation"))
            .is_some_and(|l| l.spec_version < vk::make_api_version(0, 1, 4, 304))
    })
}

/// Fails the test on any validation warning or error seen so far.
pub fn assert_clean(dev: &Device) {
    let m = dev.validation_messages();
    assert!(m.is_empty(), "{} validation messages:\n{}", m.len(), m.join("\n"));
}

/// `../shared/fixtures/<rel>` from the repository root, or None (with a note) outside CI when
/// absent. Under CI (`CI=true`) a missing fixture fails the test.
pub fn fixture(rel: &str) -> Option<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures");
    let p = root.join(rel);
    if p.exists() {
        return Some(p);
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("fixture {} is missing (CI=true requires ../shared/fixtures)", p.display());
    }
    eprintln!("note: skipping, fixture {} not found (a clone without ../shared)", p.display());
    None
}

/// A small deterministic RNG (xorshift64*), so tests need no extra crates.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }
    /// Uniform in [0, 1).
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.f64()
    }
}

/// Largest absolute difference, with NaN counting as infinite.
pub fn max_abs_diff(a: &[f32], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| { let d = (*x as f64 - y).abs(); if d.is_nan() { f64::INFINITY } else { d } }).fold(0.0, f64::max)
}

use persona_engine::{Camera, Gaussians, RenderSettings};

/// Options for `random_scene`.
#[derive(Clone, Copy)]
pub struct SceneKind {
    pub n: usize,
    pub channels: usize,
    pub width: u32,
    pub height: u32,
    /// Add Gaussians behind the camera, inside the near plane, huge, far off screen, sub-pixel.
    pub edge_cases: bool,
    /// Rotate the camera and move the principal point off centre.
    pub rotated: bool,
}

fn rotation(rng: &mut Rng) -> [[f64; 3]; 3] {
    // A random rotation from a random unit quaternion, kept small so the scene stays in view.
    let (ax, ay, az) = (rng.range(-0.3, 0.3), rng.range(-0.3, 0.3), rng.range(-0.3, 0.3));
    let (w, x, y, z) = {
        let n = (1.0 + ax * ax + ay * ay + az * az).sqrt();
        (1.0 / n, ax / n, ay / n, az / n)
    };
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

/// A random scene in front of a camera at distance 3, opacities below 0.98.
pub fn random_scene(rng: &mut Rng, k: SceneKind) -> (Gaussians, Camera) {
    let mut g = Gaussians { channels: k.channels, ..Default::default() };
    let (w, h) = (k.width as f64, k.height as f64);
    let f = 1.2 * w;
    let cam = Camera {
        rot: if k.rotated { rotation(rng) } else { [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]] },
        trans: [0.0, 0.0, 3.0],
        fx: f,
        fy: f * 1.03,
        cx: if k.rotated { w * 0.41 } else { w / 2.0 },
        cy: if k.rotated { h * 0.57 } else { h / 2.0 },
        width: k.width,
        height: k.height,
    };
    let push = |g: &mut Gaussians, m: [f64; 3], s: f64, o: f64, rng: &mut Rng| {
        g.means.extend(m.map(|x| x as f32));
        g.sigmas.push(s as f32);
        g.opacities.push(o as f32);
        for _ in 0..g.channels {
            g.features.push(rng.f64() as f32);
        }
    };
    for _ in 0..k.n {
        let m = [rng.range(-1.4, 1.4), rng.range(-1.1, 1.1), rng.range(-1.0, 1.0)];
        let s = (rng.range(-5.0, -2.5)).exp();
        let o = rng.range(0.05, 0.97);
        push(&mut g, m, s, o, rng);
    }
    if k.edge_cases {
        push(&mut g, [0.0, 0.0, -3.5], 0.1, 0.9, rng); // behind the camera
        push(&mut g, [0.1, 0.0, -2.995], 0.05, 0.9, rng); // inside the near plane
        push(&mut g, [0.3, -0.2, 0.5], 1.5, 0.6, rng); // huge
        push(&mut g, [40.0, 0.0, 0.0], 0.05, 0.9, rng); // far off screen
        push(&mut g, [-30.0, 25.0, 1.0], 4.0, 0.9, rng); // off screen but huge: its tail reaches in
        push(&mut g, [0.2, 0.1, 0.0], 0.0005, 0.9, rng); // sub-pixel
        push(&mut g, [-0.4, 0.3, 0.2], 0.04, 0.5, rng); // an exact depth tie, identical colour
        let last = g.features.len() - g.channels;
        let c: Vec<f32> = g.features[last..].to_vec();
        g.means.extend([-0.38f32, 0.31, 0.2]);
        g.sigmas.push(0.04);
        g.opacities.push(0.5);
        g.features.extend(c);
    }
    (g, cam)
}

/// Random settings: PERSONA's filter, the classic one, or the 3D filter too.
pub fn settings(variant: usize, channels: usize, rng: &mut Rng) -> RenderSettings {
    let mut background: Vec<f32> = (0..channels).map(|_| rng.f64() as f32).collect();
    // Every fourth a grey one (every channel the same: where a CPU device's rasterizers take
    // only the tiles with splats, the others filled), the rest differing by channel.
    if variant % 4 == 3 {
        let grey = background[0];
        background.iter_mut().for_each(|b| *b = grey);
    }
    match variant % 3 {
        0 => RenderSettings { filter2d: 0.1, compensation: true, filter3d: 0.0, background },
        1 => RenderSettings { filter2d: 0.3, compensation: false, filter3d: 0.0, background },
        _ => RenderSettings { filter2d: 0.1, compensation: true, filter3d: 2e-5, background },
    }
}

/// A valid scene file in the fixture schema.
pub fn good_scene() -> persona_engine::io::npz::Npz {
    let mut rng = Rng::new(1);
    let (g, cam) = random_scene(&mut rng, SceneKind { n: 50, channels: 3, width: 32, height: 24, edge_cases: false, rotated: false });
    let n = g.len();
    let mut z = persona_engine::io::npz::Npz::new("scene");
    z.insert("means", persona_engine::io::npz::Array::from_f32(&[n, 3], &g.means));
    z.insert("sigmas", persona_engine::io::npz::Array::from_f32(&[n], &g.sigmas));
    z.insert("colors", persona_engine::io::npz::Array::from_f32(&[n, 3], &g.features));
    z.insert("opacities", persona_engine::io::npz::Array::from_f32(&[n], &g.opacities));
    z.insert("R", persona_engine::io::npz::Array::from_f64(&[3, 3], &cam.rot.concat()));
    z.insert("t", persona_engine::io::npz::Array::from_f64(&[3], &cam.trans));
    for (k, v) in [("fx", cam.fx), ("fy", cam.fy), ("cx", cam.cx), ("cy", cam.cy), ("filter2d", 0.1)] {
        z.insert(k, persona_engine::io::npz::Array::from_f64(&[], &[v]));
    }
    z.insert("width", persona_engine::io::npz::Array::from_i64(&[], &[cam.width as i64]));
    z.insert("height", persona_engine::io::npz::Array::from_i64(&[], &[cam.height as i64]));
    z.insert("compensation", persona_engine::io::npz::Array::from_i64(&[], &[1]));
    z.insert("background", persona_engine::io::npz::Array::from_f32(&[3], &[0.0, 0.0, 0.0]));
    z
}


/// `|a - b| / |b|` over a whole tensor (error norm relative to the reference's norm).
pub fn rel_err_norm(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt();
    let den: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    if den == 0.0 { num } else { num / den }
}

/// The Gaussians of `g` whose mean's x is below `x` (a sparse scene: with the random scenes'
/// camera, x < -0.6 keeps the frame's left quarter, most tiles then empty).
pub fn left_of(g: &Gaussians, x: f32) -> Gaussians {
    let keep: Vec<usize> = (0..g.sigmas.len()).filter(|&i| g.means[3 * i] < x).collect();
    let pick = |v: &[f32], w: usize| keep.iter().flat_map(|&i| v[w * i..w * i + w].to_vec()).collect::<Vec<f32>>();
    Gaussians { channels: g.channels, means: pick(&g.means, 3), sigmas: pick(&g.sigmas, 1), opacities: pick(&g.opacities, 1), features: pick(&g.features, g.channels) }
}

/// A complete frame of `g` over the settings' background or a per-pixel one (recorded again
/// after an overflow, as `Renderer::render` does).
pub fn frame_over(dev: &Device, renderer: &mut persona_engine::Renderer, g: &persona_engine::GpuGaussians, cam: &Camera, s: &RenderSettings, background: Option<&persona_engine::Buffer>) -> persona_engine::Forward {
    loop {
        let mut rec = dev.recorder().unwrap();
        let mut f = renderer.record_frame_over(&mut rec, g, cam, s, background).unwrap();
        let t = rec.submit().unwrap();
        if renderer.finish(&mut f, t).unwrap() {
            return f;
        }
    }
}

/// Gaussians with identical parameters at the same depth: the renderer orders them by index
/// (conventions.md), gsplat's sort leaves their order open, so only their summed gradient is
/// comparable. Returns, per Gaussian, the first index of its group.
pub fn tie_groups(g: &persona_engine::Gaussians) -> Vec<usize> {
    let key = |i: usize| {
        let mut k: Vec<u32> = g.means[3 * i..3 * i + 3].iter().map(|x| x.to_bits()).collect();
        k.extend([g.sigmas[i].to_bits(), g.opacities[i].to_bits()]);
        k.extend(g.features[i * g.channels..(i + 1) * g.channels].iter().map(|x| x.to_bits()));
        k
    };
    (0..g.len()).map(|i| (0..=i).find(|&j| key(j) == key(i)).unwrap()).collect()
}

/// Replaces every member's gradient by its group's sum.
pub fn merge_ties(v: &[f64], width: usize, groups: &[usize]) -> Vec<f64> {
    let mut sum = vec![0.0; v.len()];
    for (i, &g) in groups.iter().enumerate() {
        for k in 0..width {
            sum[g * width + k] += v[i * width + k];
        }
    }
    groups.iter().flat_map(|&g| sum[g * width..(g + 1) * width].to_vec()).collect()
}

