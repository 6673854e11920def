//! The SMPL-X loader and body forward against `../shared/fixtures/smplx/` (the official
//! `smplx` package's `lbs()`, float64), and bad model files.
use persona_engine::body::smplx::{BodyModel, BodyParams};
use persona_engine::io::npz::{Array, Dim, Npz};
use persona_tests::fixture;

#[test]
fn body_forward_matches_the_smplx_package() {
    let Some(model_path) = fixture("smplx/model/smplx/SMPLX_NEUTRAL.npz") else { return };
    let model = BodyModel::read(&model_path).unwrap();
    assert_eq!(model.num_shape, 300);
    assert_eq!(model.num_expression, 100);
    for case in ["pose0.npz", "pose1.npz"] {
        let Some(p) = fixture(&format!("smplx/{case}")) else { return };
        let z = Npz::read(&p).unwrap();
        let params = BodyParams::from_npz(&z).unwrap();
        let v = model.num_vertices();
        for (posedirs, key) in [(true, "vertices"), (false, "vertices_no_posedirs")] {
            let out = model.forward(&params, posedirs).unwrap();
            let want = z.f64s(key, &[Dim::Exactly(v), Dim::Exactly(3)]).unwrap();
            let e = out.vertices.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(e < 1e-5, "{case} {key}: max |diff| {e:.3e}");
            let wj = z.f64s("joints", &[Dim::Exactly(55), Dim::Exactly(3)]).unwrap();
            let ej = out.joints.iter().zip(&wj).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(ej < 1e-5, "{case} joints: max |diff| {ej:.3e}");
        }
    }
}

#[test]
fn bad_model_files_name_the_key() {
    let Some(model_path) = fixture("smplx/model/smplx/SMPLX_NEUTRAL.npz") else { return };
    let good = Npz::read(&model_path).unwrap();
    let mut missing = good.clone();
    missing.arrays.remove("J_regressor");
    let e = BodyModel::from_npz(&missing).unwrap_err().to_string();
    assert!(e.contains("J_regressor") && e.contains("missing"), "{e}");
    let mut shape = good.clone();
    shape.insert("weights", Array::from_f64(&[800, 54], &vec![0.0; 800 * 54]));
    let e = BodyModel::from_npz(&shape).unwrap_err().to_string();
    assert!(e.contains("weights") && e.contains("[800,55]"), "{e}");
    let mut faces = good.clone();
    faces.insert("f", Array::from_i64(&[1, 3], &[0, 1, 900]));
    let e = BodyModel::from_npz(&faces).unwrap_err().to_string();
    assert!(e.contains("f:") && e.contains("900"), "{e}");
    let model = BodyModel::from_npz(&good).unwrap();
    let e = model.forward(&BodyParams { full_pose: vec![0.0; 54 * 3], ..Default::default() }, true).unwrap_err().to_string();
    assert!(e.contains("full_pose") && e.contains("55 x 3"), "{e}");
    let mut nan = vec![0.0; 165];
    nan[7] = f64::NAN;
    let e = model.forward(&BodyParams { full_pose: nan, ..Default::default() }, true).unwrap_err().to_string();
    assert!(e.contains("non-finite"), "{e}");
}

/// The procedural body winds its triangles counter-clockwise seen from outside (as SMPL-X
/// does), so surface normals point out: its signed volume is a body's, positive.
#[test]
fn procedural_body_faces_wind_outward() {
    let b = persona_engine::body::procedural::procedural_body();
    let v = &b.model.v_template;
    let p = |i: u32| [v[3 * i as usize], v[3 * i as usize + 1], v[3 * i as usize + 2]];
    let mut vol = 0.0;
    for f in b.model.faces.chunks(3) {
        let (a, b, c) = (p(f[0]), p(f[1]), p(f[2]));
        vol += (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) + a[2] * (b[0] * c[1] - b[1] * c[0])) / 6.0;
    }
    assert!(vol > 0.03 && vol < 0.15, "signed volume {vol} m^3");
}
