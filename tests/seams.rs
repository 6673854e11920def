//! The seam map's kernels against their twins: `seam_edges` + `seam_dilate` (Sobel on the
//! canonical positions' channels, the face left out, the dilation sized by the opaque box, the
//! photo's image weight) and `seam_images` (both images, and the cotangent back to the aux
//! channels).
use persona_engine::kernels::cpu::seam::{dilation_radius, seam_boundary, seam_images, sobel_magnitude};
use persona_engine::kernels::{SeamDilatePush, SeamEdgesPush, SeamImagesPush};
use persona_engine::device::Texels;
use persona_engine::Buffer;
use persona_tests::{assert_clean, device, Rng};

const STRIDE: usize = 16;
const OFFSET: usize = 13;

/// A blocky seam map (values on a 1/16 grid, constant over 9x7 blocks, so Sobel norms sit far
/// from any threshold), an alpha with an opaque rectangle, a face rectangle.
fn case(rng: &mut Rng, w: usize, h: usize, opaque: Option<(usize, usize, usize, usize)>) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let blocks: Vec<f64> = (0..(w / 9 + 1) * (h / 7 + 1) * 3).map(|_| (rng.f64() * 16.0).floor() / 16.0).collect();
    let mut image = vec![0.0; w * h * STRIDE];
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                image[(y * w + x) * STRIDE + OFFSET + c] = blocks[((y / 7) * (w / 9 + 1) + x / 9) * 3 + c];
            }
            for c in 0..OFFSET {
                image[(y * w + x) * STRIDE + c] = rng.f64();
            }
        }
    }
    let alpha = (0..w * h).map(|p| match opaque {
        Some((x0, y0, x1, y1)) if (x0..x1).contains(&(p % w)) && (y0..y1).contains(&(p / w)) => 0.95,
        _ => 0.5 * rng.f64(),
    }).collect();
    let face = (0..w * h).map(|p| ((w / 3..w / 2).contains(&(p % w)) && (h / 4..h / 2).contains(&(p / w))) as u8 as f64).collect();
    (image, alpha, face)
}

#[test]
fn seam_map_matches_its_twin() {
    let dev = device();
    let mut rng = Rng::new(5);
    let (thr, low) = (0.02f32, 0.1f32);
    // (size, opaque box, ratio): no opaque pixel (no dilation), a box of 400 (side 7), a wide
    // ratio (side 21), a box one pixel wide.
    let cases = [((120usize, 90usize), None, 0.015f32), ((430, 310), Some((10, 5, 410, 300)), 0.015), ((200, 150), Some((20, 10, 180, 140)), 0.12), ((64, 48), Some((30, 0, 31, 48)), 0.1)];
    // The coverage from the alpha image, and (the face patch's seams) from a feature channel.
    for (k, ((w, h), opaque, ratio)) in cases.into_iter().enumerate() {
        let (mut image, alpha, face) = case(&mut rng, w, h, opaque);
        let coverage = (k % 2 == 1).then_some(3usize);
        if let Some(c) = coverage {
            for p in 0..w * h {
                image[p * STRIDE + c] = alpha[p];
            }
        }
        let mag = sobel_magnitude(&image, STRIDE, OFFSET, w, h);
        assert!(mag.iter().all(|&m| (m - thr as f64).abs() > 1e-4), "the case sits clear of the threshold");
        let (want_b, want_w) = seam_boundary(&image, STRIDE, OFFSET, &alpha, &face, w, h, thr as f64, ratio, low as f64);
        let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        let b = |name: &str, v: &[f64]| Buffer::from_slice(&dev, name, &f32s(v)).unwrap();
        let (bi, ba, bf) = (b("image", &image), b("alpha", &alpha), b("face", &face));
        let px = (w * h) as u64;
        let [edges, tmp, boundary, weight] = ["edges", "tmp", "boundary", "weight"].map(|n| Buffer::new(&dev, n, px * 4).unwrap());
        let bbox = Buffer::new(&dev, "box", 16).unwrap();
        let mut rec = dev.recorder().unwrap();
        rec.fill(&bbox, 0);
        let push = SeamEdgesPush { image: bi.gpu(), alpha: if coverage.is_some() { bi.gpu() } else { ba.gpu() }, face: bf.gpu(), edges: edges.gpu(), bbox: bbox.gpu(), width: w as u32, height: h as u32, stride: STRIDE as u32, offset: OFFSET as u32, threshold: thr, alpha_stride: if coverage.is_some() { STRIDE as u32 } else { 1 }, alpha_offset: coverage.unwrap_or(0) as u32, _pad: 0 };
        rec.dispatch(&push, persona_engine::passes::seam::seam_edges_items(w as u32, h as u32)).unwrap();
        for (axis, src, dst) in [(0u32, &edges, &tmp), (1, &tmp, &boundary)] {
            let push = SeamDilatePush { src: src.gpu(), bbox: bbox.gpu(), dst: dst.gpu(), weight: weight.gpu(), width: w as u32, height: h as u32, axis, ratio, low, _pad: 0 };
            rec.dispatch(&push, persona_engine::passes::seam::seam_dilate_items(w as u32, h as u32, axis)).unwrap();
        }
        rec.submit().unwrap();
        let got_b: Vec<f32> = boundary.read_vec(&dev, w * h).unwrap();
        let got_w: Vec<f32> = weight.read_vec(&dev, w * h).unwrap();
        let diff = got_b.iter().zip(&want_b).filter(|(a, b)| **a as f64 != **b).count();
        assert_eq!(diff, 0, "{w}x{h}: {diff} boundary pixels differ");
        assert!(got_w.iter().zip(&want_w).all(|(a, b)| (*a as f64 - b).abs() < 1e-7), "{w}x{h}: weights");
        let on = want_b.iter().filter(|&&x| x == 1.0).count();
        assert!(on > 0 && on < w * h, "{w}x{h}: the case has seams and pixels off them ({on})");
        // The face is left out before the dilation: its inside stays clear where no edge is near.
        let edges_twin: Vec<f64> = (0..w * h).map(|p| (mag[p] > thr as f64 && face[p] == 0.0) as u8 as f64).collect();
        assert!(edges_twin.iter().zip(&face).all(|(e, f)| !(*e == 1.0 && *f == 1.0)));
    }
    // The release's kernel size: round half to even, made odd.
    assert_eq!(dilation_radius(0.015, 400), 3); // 6 -> 7
    assert_eq!(dilation_radius(0.015, 100), 1); // 1.5 -> 2 (half to even) -> 3
    assert_eq!(dilation_radius(0.025, 100), 1); // 2.5 -> 2 -> 3
    assert_eq!(dilation_radius(0.015, 10), 0); // 0.15 -> 0 -> 1: no dilation
    assert_clean(&dev);
}

#[test]
fn seam_images_match_their_twin() {
    let dev = device();
    let mut rng = Rng::new(6);
    let (w, h) = (37usize, 23usize);
    let px = w * h;
    let image: Vec<f32> = (0..px * STRIDE).map(|_| rng.f64() as f32).collect();
    let boundary: Vec<f32> = (0..px).map(|p| (p % 5 == 0) as u8 as f32).collect();
    let v_x: Vec<f32> = (0..3 * px).map(|_| rng.range(-1.0, 1.0) as f32).collect();
    let v0: Vec<f32> = (0..px * STRIDE).map(|_| rng.range(-1.0, 1.0) as f32).collect();
    let b = |name: &str, v: &[f32]| Buffer::from_slice(&dev, name, v).unwrap();
    let f64s = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
    let (wx, wy) = seam_images(&f64s(&image), STRIDE, 10, &f64s(&boundary));
    // The storage kernel and the texel one (a CPU device's where storage loads are lane loops).
    for texels in [false, true] {
        let (bi, bb, bvx, bv) = (b("image", &image), b("boundary", &boundary), b("v_x", &v_x), b("v_image", &v0));
        let (x, y) = (Buffer::new(&dev, "x", 12 * px as u64).unwrap(), Buffer::new(&dev, "y", 12 * px as u64).unwrap());
        let mut rec = dev.recorder().unwrap();
        for mode in [0u32, 1] {
            let push = SeamImagesPush { image: bi.gpu(), boundary: bb.gpu(), v_x: bvx.gpu(), x: x.gpu(), y: y.gpu(), v_image: bv.gpu(), pixels: px as u32, stride: STRIDE as u32, aux: 10, _pad: 0 };
            let spec = persona_engine::kernels::SeamImagesSpec { mode };
            if texels {
                let t = [Texels::floats(&bi), Texels::floats(&bb), Texels::floats(&bvx)];
                rec.dispatch_texels(&persona_engine::kernels::SEAM_IMAGES_TEXELS, &push, &spec, &t, px as u64).unwrap();
            } else {
                rec.dispatch_spec(&push, &spec, px as u64).unwrap();
            }
        }
        rec.submit().unwrap();
        let gx: Vec<f32> = x.read_vec(&dev, 3 * px).unwrap();
        let gy: Vec<f32> = y.read_vec(&dev, 3 * px).unwrap();
        assert!(gx.iter().zip(&wx).all(|(a, b)| *a as f64 == *b) && gy.iter().zip(&wy).all(|(a, b)| *a as f64 == *b), "texels={texels}: x and y");
        let got: Vec<f32> = bv.read_vec(&dev, px * STRIDE).unwrap();
        for p in 0..px {
            for c in 0..STRIDE {
                let add = if (10..13).contains(&c) { boundary[p] * v_x[3 * p + c - 10] } else { 0.0 };
                assert_eq!(got[p * STRIDE + c], v0[p * STRIDE + c] + add, "texels={texels}: pixel {p} channel {c}");
            }
        }
    }
    assert_clean(&dev);
}

#[test]
fn composite_over_matches_its_twin() {
    use persona_engine::kernels::cpu::seam::composite_over;
    use persona_engine::kernels::{CompositeOverPush, CompositeOverSpec};
    let dev = device();
    let mut rng = Rng::new(7);
    let px = 29 * 31;
    let mut r = |k: usize, lo: f64, hi: f64| (0..k).map(|_| rng.range(lo, hi) as f32).collect::<Vec<f32>>();
    let (image, alpha, old, new, v_x) = (r(px * STRIDE, 0.0, 1.0), r(px, 0.0, 1.0), r(3 * px, 0.0, 1.0), r(3 * px, 0.0, 1.0), r(3 * px, -1.0, 1.0));
    let (v_img0, v_a0) = (r(px * STRIDE, -1.0, 1.0), r(px, -1.0, 1.0));
    let b = |name: &str, v: &[f32]| Buffer::from_slice(&dev, name, v).unwrap();
    let f64s = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
    let (wx, wvi, wva) = composite_over(&f64s(&image), STRIDE, &f64s(&alpha), &f64s(&old), &f64s(&new), &f64s(&v_x));
    let close = |a: &[f32], b: &[f64]| a.iter().zip(b).all(|(a, b)| (*a as f64 - b).abs() < 1e-6);
    // The storage kernel and the texel one (a CPU device's where storage loads are lane loops).
    for texels in [false, true] {
        let (bi, ba, bo, bn, bvx, bvi, bva) = (b("image", &image), b("alpha", &alpha), b("old", &old), b("new", &new), b("v_x", &v_x), b("v_image", &v_img0), b("v_alpha", &v_a0));
        let x = Buffer::new(&dev, "x", 12 * px as u64).unwrap();
        let mut rec = dev.recorder().unwrap();
        for mode in [0u32, 1] {
            let push = CompositeOverPush { image: bi.gpu(), alpha: ba.gpu(), old_bg: bo.gpu(), new_bg: bn.gpu(), v_x: bvx.gpu(), x: x.gpu(), v_image: bvi.gpu(), v_alpha: bva.gpu(), pixels: px as u32, stride: STRIDE as u32, _pad0: 0, _pad1: 0 };
            let spec = CompositeOverSpec { mode };
            if texels {
                let t = [Texels::floats(&bi), Texels::floats(&ba), Texels::floats(&bo), Texels::floats(&bn), Texels::floats(&bvx)];
                rec.dispatch_texels(&persona_engine::kernels::COMPOSITE_OVER_TEXELS, &push, &spec, &t, px as u64).unwrap();
            } else {
                rec.dispatch_spec(&push, &spec, px as u64).unwrap();
            }
        }
        rec.submit().unwrap();
        assert!(close(&x.read_vec::<f32>(&dev, 3 * px).unwrap(), &wx), "texels={texels}: x");
        let got_i: Vec<f32> = bvi.read_vec(&dev, px * STRIDE).unwrap();
        for p in 0..px {
            for c in 0..STRIDE {
                let add = if c < 3 { wvi[3 * p + c] } else { 0.0 };
                assert!((got_i[p * STRIDE + c] as f64 - (v_img0[p * STRIDE + c] as f64 + add)).abs() < 1e-6, "texels={texels}: pixel {p} channel {c}");
            }
        }
        let want_a: Vec<f64> = wva.iter().zip(&v_a0).map(|(a, b)| a + *b as f64).collect();
        assert!(close(&bva.read_vec::<f32>(&dev, px).unwrap(), &want_a), "texels={texels}: alpha");
    }
    // The twin's cotangents against central differences of sum(v_x * x).
    let (im, al, o, n) = (f64s(&image), f64s(&alpha), f64s(&old), f64s(&new));
    let loss = |im: &[f64], al: &[f64]| composite_over(im, STRIDE, al, &o, &n, &f64s(&v_x)).0.iter().zip(&v_x).map(|(a, b)| a * *b as f64).sum::<f64>();
    let h = 1e-6;
    for p in [0usize, 100, px - 1] {
        let mut a2 = al.clone();
        a2[p] += h;
        let up = loss(&im, &a2);
        a2[p] -= 2.0 * h;
        let fd = (up - loss(&im, &a2)) / (2.0 * h);
        assert!((fd - wva[p]).abs() < 1e-6, "alpha {p}: fd {fd} vs {}", wva[p]);
        let mut i2 = im.clone();
        i2[p * STRIDE + 1] += h;
        let up = loss(&i2, &al);
        i2[p * STRIDE + 1] -= 2.0 * h;
        let fd = (up - loss(&i2, &al)) / (2.0 * h);
        assert!((fd - wvi[3 * p + 1]).abs() < 1e-6, "colour {p}: fd {fd}");
    }
    assert_clean(&dev);
}

#[test]
fn face_features_match_their_twin() {
    use persona_engine::kernels::cpu::features::{face_features, face_features_bwd, AUX, CANONICAL, FACE_CHANNELS};
    use persona_engine::kernels::FaceFeaturesPush;
    let dev = device();
    let mut rng = Rng::new(11);
    let n = 1000;
    let mut r = |k: usize, lo: f64, hi: f64| (0..k).map(|_| rng.range(lo, hi) as f32).collect::<Vec<f32>>();
    let (features, init, v_face, v0) = (r(n * STRIDE, 0.0, 1.0), r(3 * n, 0.0, 1.0), r(n * FACE_CHANNELS, -1.0, 1.0), r(n * STRIDE, -1.0, 1.0));
    let face: Vec<f32> = (0..n).map(|i| (i % 3 == 0) as u8 as f32).collect();
    let b = |name: &str, v: &[f32]| Buffer::from_slice(&dev, name, v).unwrap();
    let (bf, bface, binit, bv, bv0) = (b("features", &features), b("face", &face), b("init", &init), b("v_face", &v_face), b("v_features", &v0));
    let out = Buffer::new(&dev, "out", (n * FACE_CHANNELS * 4) as u64).unwrap();
    let mut rec = dev.recorder().unwrap();
    for mode in [0u32, 1] {
        let push = FaceFeaturesPush { features: bf.gpu(), face: bface.gpu(), init: binit.gpu(), v_face: bv.gpu(), out_: out.gpu(), v_features: bv0.gpu(), n: n as u32, stride: STRIDE as u32, aux: AUX as u32, canonical: CANONICAL as u32, _pad0: 0, _pad1: 0 };
        rec.dispatch_spec(&push, &persona_engine::kernels::FaceFeaturesSpec { mode }, n as u64).unwrap();
    }
    rec.submit().unwrap();
    let f64s = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
    let want = face_features(&f64s(&features), STRIDE, &f64s(&face), &f64s(&init));
    let got: Vec<f32> = out.read_vec(&dev, n * FACE_CHANNELS).unwrap();
    assert!(got.iter().zip(&want).all(|(a, b)| (*a as f64 - b).abs() < 1e-7), "features");
    let v_col = face_features_bwd(&f64s(&face), &f64s(&v_face));
    let got: Vec<f32> = bv0.read_vec(&dev, n * STRIDE).unwrap();
    for i in 0..n {
        for c in 0..STRIDE {
            let add = if c < 3 { v_col[3 * i + c] } else { 0.0 };
            assert!((got[i * STRIDE + c] as f64 - (v0[i * STRIDE + c] as f64 + add)).abs() < 1e-6, "Gaussian {i} channel {c}");
        }
    }
    // The twin's colour gradient against central differences of sum(v_face * features).
    let (fe, fa, ini, vf) = (f64s(&features), f64s(&face), f64s(&init), f64s(&v_face));
    let loss = |fe: &[f64]| face_features(fe, STRIDE, &fa, &ini).iter().zip(&vf).map(|(a, b)| a * b).sum::<f64>();
    for (i, c) in [(0usize, 0usize), (1, 2), (999, 1)] {
        let mut x = fe.clone();
        x[i * STRIDE + c] += 1e-6;
        let up = loss(&x);
        x[i * STRIDE + c] -= 2e-6;
        let fd = (up - loss(&x)) / 2e-6;
        assert!((fd - v_col[3 * i + c]).abs() < 1e-6, "Gaussian {i} colour {c}: fd {fd} vs {}", v_col[3 * i + c]);
    }
    assert_clean(&dev);
}

#[test]
fn face_composite_matches_its_twin() {
    use persona_engine::kernels::cpu::seam::{face_composite, face_composite_bwd};
    use persona_engine::kernels::FaceCompositePush;
    let dev = device();
    let mut rng = Rng::new(12);
    let px = 37 * 23;
    for (full, stride) in [(false, 4usize), (true, 16)] {
        let k = if full { 9 } else { 3 };
        let mut r = |n: usize, lo: f64, hi: f64| (0..n).map(|_| rng.range(lo, hi) as f32).collect::<Vec<f32>>();
        let (render, bg, v_x, v_m) = (r(px * stride, 0.0, 1.0), r(3 * px, 0.0, 1.0), r(k * px, -1.0, 1.0), r(px, -1.0, 1.0));
        let boundary: Vec<f32> = (0..px).map(|p| (p % 5 == 0) as u8 as f32).collect();
        let b = |name: &str, v: &[f32]| Buffer::from_slice(&dev, name, v).unwrap();
        let (br, bb, bbd, bvx, bvm) = (b("render", &render), b("bg", &bg), b("boundary", &boundary), b("v_x", &v_x), b("v_m", &v_m));
        let (x, y, m, v_r) = (Buffer::new(&dev, "x", (4 * k * px) as u64).unwrap(), Buffer::new(&dev, "y", 12 * px as u64).unwrap(), Buffer::new(&dev, "m", 4 * px as u64).unwrap(), Buffer::new(&dev, "v_render", (4 * stride * px) as u64).unwrap());
        let mut rec = dev.recorder().unwrap();
        for mode in [0u32, 1] {
            let push = FaceCompositePush { render: br.gpu(), bg: bb.gpu(), boundary: bbd.gpu(), v_x: bvx.gpu(), v_m: bvm.gpu(), x: x.gpu(), y: y.gpu(), m: m.gpu(), v_render: v_r.gpu(), pixels: px as u32, stride: stride as u32, full: full as u32, _pad: 0 };
            rec.dispatch_spec(&push, &persona_engine::kernels::FaceCompositeSpec { mode }, px as u64).unwrap();
        }
        rec.submit().unwrap();
        let f64s = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
        let (rd, bgd, bd, vxd, vmd) = (f64s(&render), f64s(&bg), f64s(&boundary), f64s(&v_x), f64s(&v_m));
        let (wx, wy, wm) = face_composite(&rd, stride, &bgd, &bd, full);
        let wv = face_composite_bwd(stride, &bgd, &bd, full, &vxd, &vmd);
        let close = |a: &[f32], b: &[f64], what: &str| assert!(a.iter().zip(b).all(|(a, b)| (*a as f64 - b).abs() < 1e-6), "full={full}: {what}");
        close(&x.read_vec::<f32>(&dev, k * px).unwrap(), &wx, "x");
        close(&m.read_vec::<f32>(&dev, px).unwrap(), &wm, "m");
        if full {
            close(&y.read_vec::<f32>(&dev, 3 * px).unwrap(), &wy, "y");
        }
        close(&v_r.read_vec::<f32>(&dev, stride * px).unwrap(), &wv, "v_render");
        // The twin's cotangent against central differences of sum(v_x * x) + sum(v_m * m),
        // with m held fixed inside the seam pair (detached, as the release's) and y a constant.
        let loss = |rd: &[f64]| {
            let (x, _, m) = face_composite(rd, stride, &bgd, &bd, full);
            let mut l: f64 = x.iter().zip(&vxd).map(|(a, b)| a * b).sum();
            if full {
                l += m.iter().zip(&vmd).map(|(a, b)| a * b).sum::<f64>();
                // Take back the seam pair's dependence on m: it is detached.
                let (x0, _, _) = face_composite(&rd.iter().enumerate().map(|(e, &v)| if e % stride == 3 { render[e] as f64 } else { v }).collect::<Vec<_>>(), stride, &bgd, &bd, full);
                l += (0..px).flat_map(|p| (6..9).map(move |c| (p, c))).map(|(p, c)| (x0[k * p + c] - x[k * p + c]) * vxd[k * p + c]).sum::<f64>();
            }
            l
        };
        for p in [0usize, 5, px - 1] {
            for c in 0..stride {
                let mut r2 = rd.clone();
                r2[p * stride + c] += 1e-6;
                let up = loss(&r2);
                r2[p * stride + c] -= 2e-6;
                let fd = (up - loss(&r2)) / 2e-6;
                assert!((fd - wv[p * stride + c]).abs() < 1e-5, "full={full} pixel {p} channel {c}: fd {fd} vs {}", wv[p * stride + c]);
            }
        }
    }
    assert_clean(&dev);
}
