//! The f64 CPU backward: against finite differences of the CPU forward, and against the
//! gradients of `../shared/fixtures/splat/` (gsplat, float64).
use persona_engine::io::npz::Dim;
use persona_engine::io::scene::SceneFile;
use persona_engine::kernels::cpu::render::{render_backward_reference, render_reference};
use persona_engine::kernels::cpu::View;
use persona_tests::{fixture, merge_ties, rel_err_norm, tie_groups, Rng};

const CASES: &[&str] = &["tiny_64x48.npz", "classic_filter_96x80.npz", "edges_80x64.npz", "rotated_offcentre_120x90.npz", "dense_body_256x192.npz"];

#[test]
fn cpu_backward_matches_the_fixtures() {
    for case in CASES {
        let Some(path) = fixture(&format!("splat/{case}")) else { return };
        let s = SceneFile::read(&path).unwrap();
        let (h, w, n) = (s.camera.height as usize, s.camera.width as usize, s.gaussians.len());
        let z = &s.npz;
        let g_rgb = z.f32s("g_rgb", &[Dim::Exactly(h), Dim::Exactly(w), Dim::Exactly(3)]).unwrap();
        let g_alpha = z.f32s("g_alpha", &[Dim::Exactly(h), Dim::Exactly(w)]).unwrap();
        let g_depth = z.f32s("g_depth", &[Dim::Exactly(h), Dim::Exactly(w)]).unwrap();
        let g = &s.gaussians;
        let r = render_backward_reference(&s.camera.view(&s.settings), &g.means, &g.sigmas, &g.opacities, &g.features, 3, &s.settings.background, &g_rgb, &g_alpha, &g_depth);
        let groups = tie_groups(g);
        for (key, got, width) in [("d_means", &r.means, 3), ("d_sigmas", &r.sigmas, 1), ("d_colors", &r.features, 3), ("d_opacities", &r.opacities, 1)] {
            let shape = if width == 1 { vec![Dim::Exactly(n)] } else { vec![Dim::Exactly(n), Dim::Exactly(width)] };
            let want = z.f64s(key, &shape).unwrap();
            let e = rel_err_norm(&merge_ties(got, width, &groups), &merge_ties(&want, width, &groups));
            println!("{case} {key}: relative error norm {e:.2e}");
            assert!(e <= 1e-3, "{case} {key}: relative error norm {e:.3e}");
        }
    }
}

/// Large, semi-transparent Gaussians over a small image: no pixel sits near the 1/255 alpha
/// threshold, no transmittance reaches 1e-4, no two depths are close; one Gaussian is beyond
/// the 1.3-FOV clamp. Finite differences are then exact up to truncation.
fn smooth_scene(rng: &mut Rng, filter3d: f64, compensation: bool) -> (View, Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = 10;
    let view = View {
        rot: [[0.98, -0.1, 0.17], [0.1196, 0.9893, -0.0839], [-0.1598, 0.1025, 0.9818]],
        trans: [0.05, -0.02, 3.0],
        fx: 40.0,
        fy: 42.0,
        cx: 11.0,
        cy: 10.5,
        width: 24,
        height: 20,
        filter2d: 0.3,
        compensation,
        filter3d,
        near: 0.01,
    };
    // Re-orthonormalise the rotation rows (Gram-Schmidt).
    let mut view = view;
    let mut r = view.rot;
    let norm = |v: [f64; 3]| { let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt(); [v[0] / l, v[1] / l, v[2] / l] };
    r[0] = norm(r[0]);
    let d = r[1][0] * r[0][0] + r[1][1] * r[0][1] + r[1][2] * r[0][2];
    r[1] = norm([r[1][0] - d * r[0][0], r[1][1] - d * r[0][1], r[1][2] - d * r[0][2]]);
    r[2] = [r[0][1] * r[1][2] - r[0][2] * r[1][1], r[0][2] * r[1][0] - r[0][0] * r[1][2], r[0][0] * r[1][1] - r[0][1] * r[1][0]];
    view.rot = r;
    let (mut m, mut s, mut o, mut f) = (vec![], vec![], vec![], vec![]);
    for i in 0..n {
        m.extend([rng.range(-0.4, 0.4), rng.range(-0.4, 0.4), -0.5 + 0.1 * i as f64 + rng.range(0.0, 0.03)]);
        s.push(rng.range(1.2, 1.8));
        o.push(rng.range(0.05, 0.3));
        f.extend([rng.f64(), rng.f64(), rng.f64()]);
    }
    // Far beyond the clamp, big enough to reach every pixel.
    m.extend([6.0, 0.3, 0.0]);
    s.push(4.0);
    o.push(0.2);
    f.extend([0.3, 0.6, 0.9]);
    (view, m, s, o, f)
}

#[test]
fn cpu_backward_matches_finite_differences() {
    let mut rng = Rng::new(42);
    for (filter3d, compensation) in [(0.0, true), (0.0, false), (0.05, true)] {
        let (view, m, s, o, f) = smooth_scene(&mut rng, filter3d, compensation);
        let px = (view.width * view.height) as usize;
        let bg = [0.2f32, 0.4, 0.6];
        let gf: Vec<f32> = (0..px * 3).map(|_| rng.range(-1.0, 1.0) as f32).collect();
        let ga: Vec<f32> = (0..px).map(|_| rng.range(-1.0, 1.0) as f32).collect();
        let gd: Vec<f32> = (0..px).map(|_| rng.range(-1.0, 1.0) as f32).collect();
        let loss = |m: &[f64], s: &[f64], o: &[f64], f: &[f64]| {
            let r = render_reference(&view, m, s, o, f, 3, &bg);
            let mut l = 0.0;
            for i in 0..px {
                for c in 0..3 {
                    l += gf[3 * i + c] as f64 * r.features[3 * i + c];
                }
                l += ga[i] as f64 * r.alpha[i] + gd[i] as f64 * r.depth[i];
            }
            l
        };
        let fwd = render_reference(&view, &m, &s, &o, &f, 3, &bg);
        assert!(fwd.alpha.iter().all(|&a| a > 0.05), "every pixel is covered");
        let g = render_backward_reference(&view, &m, &s, &o, &f, 3, &bg, &gf, &ga, &gd);
        let eps = 1e-6;
        let fd = |which: usize, idx: usize| {
            let mut p = [m.clone(), s.clone(), o.clone(), f.clone()];
            p[which][idx] += eps;
            let up = loss(&p[0], &p[1], &p[2], &p[3]);
            p[which][idx] -= 2.0 * eps;
            let down = loss(&p[0], &p[1], &p[2], &p[3]);
            (up - down) / (2.0 * eps)
        };
        for (which, name, analytic) in [(0, "means", &g.means), (1, "sigmas", &g.sigmas), (2, "opacities", &g.opacities), (3, "features", &g.features)] {
            let numeric: Vec<f64> = (0..analytic.len()).map(|i| fd(which, i)).collect();
            let e = rel_err_norm(analytic, &numeric);
            println!("filter3d {filter3d} compensation {compensation} {name}: relative error {e:.2e}");
            assert!(e < 1e-5, "{name}: analytic vs finite differences, relative error {e:.3e}\n{analytic:?}\n{numeric:?}");
        }
    }
}
