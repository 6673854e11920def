//! The deformation network's CPU twin against `../shared/fixtures/mlp/` (PyTorch, float64),
//! forward and every gradient, and its 6D-pose gradient against finite differences.
use persona_engine::io::npz::{Dim, Npz};
use persona_engine::kernels::cpu::deform::{pose_6d, DeformNet, POSE_JOINTS};
use persona_tests::{fixture, rel_err_norm};

pub struct Case {
    pub net: DeformNet,
    pub points: Vec<f64>,
    pub dominant: Vec<usize>,
    pub ring: Vec<[u8; POSE_JOINTS]>,
    pub body_pose: Vec<f64>,
    pub z: Npz,
}

pub fn load(name: &str) -> Option<Case> {
    let z = Npz::read(&fixture(&format!("mlp/{name}"))?).unwrap();
    let tp = z.get("triplane", &[Dim::Exactly(3), Dim::Any, Dim::Any, Dim::Any]).unwrap().shape.clone();
    let (c, r) = (tp[1], tp[2]);
    let mut layers = Vec::new();
    let mut norms = Vec::new();
    let mut l = 0;
    while z.has(&format!("W{l}")) {
        let w = z.get(&format!("W{l}"), &[Dim::Any, Dim::Any]).unwrap();
        let (o, i) = (w.shape[0], w.shape[1]);
        layers.push((z.f64s(&format!("W{l}"), &[Dim::Exactly(o), Dim::Exactly(i)]).unwrap(), z.f64s(&format!("b{l}"), &[Dim::Exactly(o)]).unwrap()));
        if z.has(&format!("gn_gamma{l}")) {
            norms.push((z.f64s(&format!("gn_gamma{l}"), &[Dim::Exactly(o)]).unwrap(), z.f64s(&format!("gn_beta{l}"), &[Dim::Exactly(o)]).unwrap()));
        }
        l += 1;
    }
    let n = z.get("points", &[Dim::Any, Dim::Exactly(3)]).unwrap().shape[0];
    let ring_flat = z.get("ring_mask", &[Dim::Exactly(22), Dim::Exactly(21)]).unwrap().to_f64();
    let ring = (0..22).map(|j| std::array::from_fn(|k| ring_flat[j * 21 + k] as u8)).collect();
    Some(Case {
        net: DeformNet { triplane: z.f64s("triplane", &[Dim::Exactly(3), Dim::Exactly(c), Dim::Exactly(r), Dim::Exactly(r)]).unwrap(), channels: c, res: r, layers, norms },
        points: z.f64s("points", &[Dim::Exactly(n), Dim::Exactly(3)]).unwrap(),
        dominant: z.get("dominant_joint", &[Dim::Exactly(n)]).unwrap().to_f64().iter().map(|&d| d as usize).collect(),
        ring,
        body_pose: z.f64s("body_pose", &[Dim::Exactly(21), Dim::Exactly(3)]).unwrap(),
        z,
    })
}

#[test]
fn cpu_twin_matches_the_fixtures() {
    for name in ["small_n64_res8_c4.npz", "persona_n2000.npz"] {
        let Some(c) = load(name) else { return };
        let pose6 = pose_6d(&c.body_pose);
        let off = c.net.forward(&c.points, &c.dominant, &pose6, &c.ring);
        let want = c.z.arrays["offset"].to_f64();
        let e = rel_err_norm(&off, &want);
        // The fixture stores its parameters as float32 but (by its numbers) computed with the
        // float64 values before rounding: agreement is at float32 level, not float64.
        assert!(e < 1e-4, "{name}: offset {e:.3e}");
        let g = c.z.arrays["g_offset"].to_f64();
        let gr = c.net.backward(&c.points, &c.dominant, &pose6, &c.ring, &g);
        let check = |key: &str, got: &[f64]| {
            let e = rel_err_norm(got, &c.z.arrays[key].to_f64());
            println!("{name} {key}: {e:.2e}");
            // Same float32-level reference; the early layers' gradients also pass ReLU kinks
            // that the unrounded weights put on the other side for a few units.
            assert!(e < 1e-3, "{name}: {key} {e:.3e}");
        };
        check("d_triplane", &gr.triplane);
        for (l, (dw, db)) in gr.layers.iter().enumerate() {
            check(&format!("d_W{l}"), dw);
            check(&format!("d_b{l}"), db);
        }
        for (l, (dg, dbeta)) in gr.norms.iter().enumerate() {
            check(&format!("d_gn_gamma{l}"), dg);
            check(&format!("d_gn_beta{l}"), dbeta);
        }
    }
}

#[test]
fn pose_gradient_matches_finite_differences() {
    let Some(c) = load("small_n64_res8_c4.npz") else { return };
    let pose6 = pose_6d(&c.body_pose);
    let g = c.z.arrays["g_offset"].to_f64();
    let gr = c.net.backward(&c.points, &c.dominant, &pose6, &c.ring, &g);
    let loss = |p: &[f64]| c.net.forward(&c.points, &c.dominant, p, &c.ring).iter().zip(&g).map(|(a, b)| a * b).sum::<f64>();
    let numeric: Vec<f64> = (0..pose6.len())
        .map(|k| {
            let (mut up, mut down) = (pose6.clone(), pose6.clone());
            up[k] += 1e-6;
            down[k] -= 1e-6;
            (loss(&up) - loss(&down)) / 2e-6
        })
        .collect();
    let e = rel_err_norm(&gr.pose6d, &numeric);
    assert!(e < 1e-6, "pose gradient {e:.3e}");
}

#[test]
fn gpu_fast_path_matches_the_plain_cpu_evaluation() {
    let dev = persona_tests::device();
    for name in ["small_n64_res8_c4.npz", "persona_n2000.npz"] {
        let Some(c) = load(name) else { return };
        let want = c.net.forward(&c.points, &c.dominant, &pose_6d(&c.body_pose), &c.ring);
        let got = gpu_forward(&dev, &c, &c.net, None);
        let e = rel_err_norm(&got, &want);
        println!("{name}: GPU fast path vs CPU {e:.2e}");
        assert!(e < 1e-4, "{name}: {e:.3e}");
        let fixture = c.z.arrays["offset"].to_f64();
        assert!(rel_err_norm(&got, &fixture) < 1e-4, "{name}: GPU vs fixture");
    }
    persona_tests::assert_clean(&dev);
}

/// The half-precision frame (`deform_dense_fp16`, a GPU's path, run here on the CPU device,
/// which has 16-bit floats too) stays within half precision's rounding of the f64 twin, and is
/// not the f32 path; a device opened without 16-bit floats refuses it with a clear error.
#[test]
fn half_precision_frame_stays_within_half_rounding_of_the_twin() {
    let dev = persona_tests::device();
    if !dev.info().float16 {
        println!("note: {} has no 16-bit float arithmetic; the half-precision path is not tested here", dev.info().name);
        return;
    }
    for name in ["small_n64_res8_c4.npz", "persona_n2000.npz"] {
        let Some(c) = load(name) else { return };
        let want = c.net.forward(&c.points, &c.dominant, &pose_6d(&c.body_pose), &c.ring);
        let full = gpu_forward(&dev, &c, &c.net, None);
        let half = gpu_forward_in(&dev, &c, &c.net, None, true);
        let (e, e_full) = (rel_err_norm(&half, &want), rel_err_norm(&full, &want));
        println!("{name}: half precision vs CPU {e:.2e} (f32 {e_full:.2e})");
        // Halves carry 11 significant bits (a relative rounding of 2^-11 = 4.9e-4 a value):
        // the inputs, the weights and the partial sums are rounded, on up to 128 terms.
        assert!(e < 4e-3, "{name}: half precision {e:.3e}");
        assert!(e > 4.0 * e_full.max(1e-7), "{name}: the half-precision path rounds ({e:.3e} against f32's {e_full:.3e})");
    }
    persona_tests::assert_clean(&dev);
    let plain = persona_engine::Device::new(&persona_engine::DeviceOptions { validation: true, no_float16: true, ..Default::default() }).unwrap();
    assert!(!plain.info().float16);
    let Some(c) = load("small_n64_res8_c4.npz") else { return };
    let g = persona_engine::passes::deform::GpuDeformNet::upload(&plain, &c.net, &c.ring).unwrap();
    let e = g.with_half_precision(&plain, true).err().expect("no half precision without shaderFloat16").to_string();
    assert!(e.contains("shaderFloat16"), "{e}");
    persona_tests::assert_clean(&plain);
}

/// The GPU backward of `net` on the case's points, as host tensors: the batched path, or with
/// `plain` the first kernel (atomics per parameter).
fn gpu_backward_by(dev: &persona_engine::Device, c: &Case, net: &DeformNet, plain: bool, g_offset: &[f64]) -> persona_engine::passes::deform::DeformGradsHost {
    gpu_backward_with(dev, c, net, plain, g_offset, None)
}

/// The GPU's offsets for the case's points (`record_triplane`, `record_frame`), with `items`
/// items per dense invocation (the device's default without).
fn gpu_forward(dev: &persona_engine::Device, c: &Case, net: &DeformNet, items: Option<u32>) -> Vec<f64> {
    gpu_forward_in(dev, c, net, items, false)
}

/// `gpu_forward`, the frame's hidden layers in half precision with `half`.
fn gpu_forward_in(dev: &persona_engine::Device, c: &Case, net: &DeformNet, items: Option<u32>, half: bool) -> Vec<f64> {
    use persona_engine::passes::deform::GpuDeformNet;
    use persona_engine::Buffer;
    let n = c.dominant.len();
    let mut g = GpuDeformNet::upload(dev, net, &c.ring).unwrap();
    if let Some(m) = items {
        g = g.with_items_per_invocation(m);
    }
    g = g.with_half_precision(dev, half).unwrap();
    assert_eq!(g.half_precision(), half);
    let points = Buffer::from_slice(dev, "points", &c.points.iter().map(|&x| x as f32).collect::<Vec<f32>>()).unwrap();
    let dominant = Buffer::from_slice(dev, "dominant", &c.dominant.iter().map(|&d| d as u32).collect::<Vec<u32>>()).unwrap();
    let h_tri = Buffer::new(dev, "h_tri", (n * g.hidden as usize * 4) as u64).unwrap();
    let offsets = Buffer::new(dev, "offsets", (n * 12) as u64).unwrap();
    g.set_pose(dev, &pose_6d(&c.body_pose)).unwrap();
    let mut rec = dev.recorder().unwrap();
    g.record_triplane(&mut rec, &points, &h_tri, n as u32).unwrap();
    g.record_frame(&mut rec, &h_tri, &dominant, &offsets, n as u32).unwrap();
    rec.submit().unwrap();
    offsets.read_vec::<f32>(dev, 3 * n).unwrap().iter().map(|&x| x as f64).collect()
}

fn gpu_backward_with(dev: &persona_engine::Device, c: &Case, net: &DeformNet, plain: bool, g_offset: &[f64], items: Option<u32>) -> persona_engine::passes::deform::DeformGradsHost {
    use persona_engine::passes::deform::GpuDeformNet;
    use persona_engine::Buffer;
    let n = c.dominant.len();
    let pose6 = pose_6d(&c.body_pose);
    let g_off: Vec<f32> = g_offset.iter().map(|&x| x as f32).collect();
    let g = GpuDeformNet::upload(dev, net, &c.ring).unwrap();
    let points = Buffer::from_slice(dev, "points", &c.points.iter().map(|&x| x as f32).collect::<Vec<f32>>()).unwrap();
    let dominant = Buffer::from_slice(dev, "dominant", &c.dominant.iter().map(|&d| d as u32).collect::<Vec<u32>>()).unwrap();
    let go = Buffer::from_slice(dev, "g_offset", &g_off).unwrap();
    let g = match items {
        Some(m) => g.with_items_per_invocation(m),
        None => g,
    };
    g.set_pose(dev, &pose6).unwrap();
    let grads = g.gradients(dev, n as u32).unwrap();
    let mut rec = dev.recorder().unwrap();
    if plain {
        let scratch = g.plain_scratch(dev, n as u32).unwrap();
        g.record_backward_plain(&mut rec, &points, &dominant, &go, &grads, &scratch, dev.info().float_atomics).unwrap();
    } else {
        g.record_backward(&mut rec, &points, &dominant, &go, &grads, dev.info().float_atomics).unwrap();
    }
    rec.submit().unwrap();
    g.read_gradients(dev, &grads).unwrap()
}

fn f64s(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

#[test]
fn gpu_backward_matches_the_cpu_twin_and_the_fixtures() {
    let dev = persona_tests::device();
    for name in ["small_n64_res8_c4.npz", "persona_n2000.npz"] {
        let Some(c) = load(name) else { return };
        let pose6 = pose_6d(&c.body_pose);
        // The plain kernel against the twin and the fixture; the batched one against the twin
        // without the Gaussians within 1e-5 of a ReLU's kink (persona_n2000 has one at 3e-7,
        // where float32 may fall on either side: its summation order differs from the plain's).
        let g_all = c.z.arrays["g_offset"].to_f64();
        let kinks = c.net.kink_distance(&c.points, &c.dominant, &pose6, &c.ring);
        let g_smooth: Vec<f64> = g_all.iter().enumerate().map(|(e, &g)| if kinks[e / 3] < 1e-5 { 0.0 } else { g }).collect();
        for plain in [true, false] {
            let g_off = if plain { &g_all } else { &g_smooth };
            let want = c.net.backward(&c.points, &c.dominant, &pose6, &c.ring, g_off);
            let got = gpu_backward_by(&dev, &c, &c.net, plain, g_off);
            let name = format!("{name}{}", if plain { " (plain)" } else { "" });
            let check = |what: &str, got: &[f32], want: &[f64], fixture: Option<&str>| {
                let e = rel_err_norm(&f64s(got), want);
                assert!(e < 1e-4, "{name} {what}: GPU vs CPU {e:.3e}");
                if let (Some(key), true) = (fixture, plain) {
                    let ef = rel_err_norm(&f64s(got), &c.z.arrays[key].to_f64());
                    assert!(ef < 1e-3, "{name} {what}: GPU vs fixture {ef:.3e}");
                }
            };
            check("triplane", &got.triplane, &want.triplane, Some("d_triplane"));
            for (l, ((gw, gb), (ww, wb))) in got.layers.iter().zip(&want.layers).enumerate() {
                check(&format!("W{l}"), gw, ww, Some(&format!("d_W{l}")));
                check(&format!("b{l}"), gb, wb, Some(&format!("d_b{l}")));
            }
            for (l, ((gg, gbt), (wg, wbt))) in got.norms.iter().zip(&want.norms).enumerate() {
                check(&format!("gamma{l}"), gg, wg, Some(&format!("d_gn_gamma{l}")));
                check(&format!("beta{l}"), gbt, wbt, Some(&format!("d_gn_beta{l}")));
            }
            check("pose6d", &got.pose6d, &want.pose6d, None);
        }
    }
    persona_tests::assert_clean(&dev);
}

/// Forward and backward at every width, depth and triplane size the shaders take (the input's
/// 3C not a multiple of 4 too), with one item per dense invocation (a GPU's default) and eight
/// (a CPU device's), against the CPU twin.
#[test]
fn gpu_backward_at_every_size() {
    use persona_engine::avatar::network::{init_network, DeformConfig};
    let dev = persona_tests::device();
    let Some(c) = load("small_n64_res8_c4.npz") else { return };
    for (hidden, hidden_layers, channels) in [(16usize, 1usize, 4usize), (16, 3, 3), (32, 2, 1), (128, 2, 4), (128, 4, 32)] {
        let mut net = init_network(DeformConfig { channels, res: 8, hidden, hidden_layers }, 5);
        // A non-zero output layer, or every gradient below it is zero.
        let last = net.layers.len() - 1;
        net.layers[last].0.iter_mut().enumerate().for_each(|(i, w)| *w = ((i % 7) as f64 - 3.0) * 0.1);
        let pose6 = pose_6d(&c.body_pose);
        let want_offsets = net.forward(&c.points, &c.dominant, &pose6, &c.ring);
        let want = net.backward(&c.points, &c.dominant, &pose6, &c.ring, &c.z.arrays["g_offset"].to_f64());
        for items in [1, 8, 16] {
            let at = format!("H {hidden} L {hidden_layers} C {channels}, {items} items");
            let e = rel_err_norm(&gpu_forward(&dev, &c, &net, Some(items)), &want_offsets);
            assert!(e < 1e-4, "{at}: offsets {e:.2e}");
            let got = gpu_backward_with(&dev, &c, &net, false, &c.z.arrays["g_offset"].to_f64(), Some(items));
            for (l, ((gw, gb), (ww, wb))) in got.layers.iter().zip(&want.layers).enumerate() {
                assert!(rel_err_norm(&f64s(gw), ww) < 1e-4 && rel_err_norm(&f64s(gb), wb) < 1e-4, "{at}: layer {l}");
            }
            for (l, ((gg, gbt), (wg, wbt))) in got.norms.iter().zip(&want.norms).enumerate() {
                assert!(rel_err_norm(&f64s(gg), wg) < 1e-4 && rel_err_norm(&f64s(gbt), wbt) < 1e-4, "{at}: norm {l}");
            }
            assert!(rel_err_norm(&f64s(&got.triplane), &want.triplane) < 1e-4, "{at}: triplane");
            assert!(rel_err_norm(&f64s(&got.pose6d), &want.pose6d) < 1e-4, "{at}: pose");
        }
    }
    persona_tests::assert_clean(&dev);
}

/// The batched backward over more Gaussians than one batch holds (three batches, the last
/// partial), every dominant joint including 0, against the CPU twin, with float atomics and in
/// the deterministic mode (which must also repeat bit for bit).
#[test]
fn gpu_backward_in_several_batches() {
    use persona_engine::avatar::network::{init_network, DeformConfig};
    use persona_engine::passes::deform::{GpuDeformNet, BWD_BATCH};
    use persona_engine::Buffer;
    let dev = persona_tests::device();
    let Some(c) = load("small_n64_res8_c4.npz") else { return };
    let n = 2 * BWD_BATCH as usize + 301;
    let mut net = init_network(DeformConfig { channels: 4, res: 8, hidden: 16, hidden_layers: 2 }, 9);
    let last = net.layers.len() - 1;
    net.layers[last].0.iter_mut().enumerate().for_each(|(i, w)| *w = ((i % 5) as f64 - 2.0) * 0.2);
    // The first 3,000 Gaussians at one point: one triplane cell per plane holds them all.
    let points: Vec<f64> = (0..3 * n).map(|e| if e < 9000 { [0.31, -0.27, 0.55][e % 3] } else { ((e * 7919) % 1999) as f64 / 999.5 - 1.0 }).collect();
    let dominant: Vec<usize> = (0..n).map(|i| (i * 5) % 22).collect();
    let g_off: Vec<f64> = (0..3 * n).map(|e| ((e as f64) * 0.37).sin()).collect();
    let pose6 = pose_6d(&c.body_pose);
    let want = net.backward(&points, &dominant, &pose6, &c.ring, &g_off);
    let g = GpuDeformNet::upload(&dev, &net, &c.ring).unwrap();
    let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    let pb = Buffer::from_slice(&dev, "points", &f32s(&points)).unwrap();
    let db = Buffer::from_slice(&dev, "dominant", &dominant.iter().map(|&d| d as u32).collect::<Vec<u32>>()).unwrap();
    let gb = Buffer::from_slice(&dev, "g_offset", &f32s(&g_off)).unwrap();
    g.set_pose(&dev, &pose6).unwrap();
    // Float atomics, then the ordered triplane gradient (the deterministic mode's, and a CPU
    // device's by default; twice: bitwise the same).
    let run = |deterministic: bool| {
        let grads = g.gradients_by(&dev, n as u32, deterministic).unwrap();
        let mut rec = dev.recorder().unwrap();
        g.record_backward(&mut rec, &pb, &db, &gb, &grads, dev.info().float_atomics).unwrap();
        rec.submit().unwrap();
        g.read_gradients(&dev, &grads).unwrap()
    };
    for deterministic in [false, true] {
        let got = run(deterministic);
        let at = if deterministic { "deterministic" } else { "atomics" };
        for (l, ((gw, gbias), (ww, wb))) in got.layers.iter().zip(&want.layers).enumerate() {
            let (ew, eb) = (rel_err_norm(&f64s(gw), ww), rel_err_norm(&f64s(gbias), wb));
            assert!(ew < 1e-4 && eb < 1e-4, "{at}: layer {l}: W {ew:.2e} b {eb:.2e}");
        }
        for (l, ((gg, gbt), (wg, wbt))) in got.norms.iter().zip(&want.norms).enumerate() {
            assert!(rel_err_norm(&f64s(gg), wg) < 1e-4 && rel_err_norm(&f64s(gbt), wbt) < 1e-4, "{at}: norm {l}");
        }
        let e = rel_err_norm(&f64s(&got.triplane), &want.triplane);
        assert!(e < 1e-4, "{at}: triplane {e:.2e}");
        assert!(rel_err_norm(&f64s(&got.pose6d), &want.pose6d) < 1e-4, "{at}: pose");
        if deterministic {
            let again = run(true);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
            assert_eq!(bits(&again.triplane), bits(&got.triplane), "the ordered triplane gradient repeats bit for bit");
            for (a, b) in again.layers.iter().zip(&got.layers) {
                assert_eq!((bits(&a.0), bits(&a.1)), (bits(&b.0), bits(&b.1)), "the weight gradients repeat bit for bit");
            }
        }
    }
    // On a CPU device the ordered sum's loops would pass software Vulkan's iteration cap past
    // 240,000 Gaussians: the deterministic mode says so instead of summing part of a cell.
    if dev.info().cpu_layouts {
        let e = g.deterministic_gradients(&dev, 240_001).err().expect("refused").to_string();
        assert!(e.contains("240000") && e.contains("deterministic"), "{e}");
    }
    persona_tests::assert_clean(&dev);
}
