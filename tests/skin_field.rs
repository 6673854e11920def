//! The release's skinning rule (`avatar::skin_field`): the field against a literal reading of
//! the release's `make_skinning_weight.py` (dense, f64), its trilinear sampling, and the
//! weights it gives the procedural avatar against the paper's 16-nearest rule.
use persona_engine::avatar::skin_field::{SkinField, SLOTS};
use persona_engine::avatar::{Avatar, INFLUENCES};
use persona_engine::body::procedural::{procedural_body, PART_BODY};
use persona_engine::body::NUM_JOINTS;
use persona_engine::math::DVec3;

/// The procedural template posed into the canonical star pose by its own dense weights (the
/// field's input), and those weights.
fn star_template(a: &Avatar) -> (Vec<f64>, Vec<f64>) {
    let src = a.skin_source.as_ref().unwrap();
    let star = src
        .template
        .chunks(3)
        .enumerate()
        .flat_map(|(v, x)| {
            let p = (0..NUM_JOINTS).fold(DVec3::ZERO, |p, j| p + a.canonical[j].apply(DVec3::new(x[0], x[1], x[2])) * src.weights[v * NUM_JOINTS + j]);
            [p.x, p.y, p.z]
        })
        .collect();
    (star, src.weights.clone())
}

/// The release's script read literally: every voxel's distance to every vertex, a dense
/// [J, res^3] field, the 7-point Laplacian with the edge replicated, 100 steps at 0.1 with the
/// surface fixed, fingers (joints 25..55) left undiffused, clamp, divide by the sum + 1e-8.
fn reference(verts: &[f64], weights: &[f64], res: usize) -> Vec<Vec<f64>> {
    let (mut lo, mut hi) = ([f64::MAX; 3], [f64::MIN; 3]);
    for v in verts.chunks(3) {
        for a in 0..3 {
            lo[a] = lo[a].min(v[a]);
            hi[a] = hi[a].max(v[a]);
        }
    }
    let (lo, hi): (Vec<f64>, Vec<f64>) = (0..3).map(|a| (lo[a] - 0.3 * (hi[a] - lo[a]), hi[a] + 0.3 * (hi[a] - lo[a]))).unzip();
    let at = |a: usize, i: usize| lo[a] + (hi[a] - lo[a]) * i as f64 / (res - 1) as f64;
    let id = |x: usize, y: usize, z: usize| (z * res + y) * res + x;
    let cells = res * res * res;
    let mut nearest: Vec<Option<usize>> = vec![None; cells];
    for z in 0..res {
        for y in 0..res {
            for x in 0..res {
                let (mut best, mut arg) = (f64::MAX, 0);
                for (i, v) in verts.chunks(3).enumerate() {
                    let d = (at(0, x) - v[0]).powi(2) + (at(1, y) - v[1]).powi(2) + (at(2, z) - v[2]).powi(2);
                    if d < best {
                        (best, arg) = (d, i);
                    }
                }
                nearest[id(x, y, z)] = (best < 0.02 * 0.02).then_some(arg);
            }
        }
    }
    let mut field = vec![vec![0.0; cells]; NUM_JOINTS];
    for (j, f) in field.iter_mut().enumerate() {
        let fixed = |c: usize| nearest[c].map(|v| weights[v * NUM_JOINTS + j]);
        for c in 0..cells {
            f[c] = fixed(c).unwrap_or(0.0);
        }
        if j >= 25 {
            continue;
        }
        for _ in 0..100 {
            let g = f.clone();
            let cl = |i: i64| i.clamp(0, res as i64 - 1) as usize;
            for z in 0..res as i64 {
                for y in 0..res as i64 {
                    for x in 0..res as i64 {
                        let c = id(x as usize, y as usize, z as usize);
                        let s = g[id(cl(x - 1), y as usize, z as usize)] + g[id(cl(x + 1), y as usize, z as usize)] + g[id(x as usize, cl(y - 1), z as usize)] + g[id(x as usize, cl(y + 1), z as usize)] + g[id(x as usize, y as usize, cl(z - 1))] + g[id(x as usize, y as usize, cl(z + 1))];
                        f[c] = fixed(c).unwrap_or(g[c] + 0.1 * (s - 6.0 * g[c]));
                    }
                }
            }
        }
    }
    (0..cells)
        .map(|c| {
            let sum: f64 = (0..NUM_JOINTS).map(|j| field[j][c].max(0.0)).sum();
            (0..NUM_JOINTS).map(|j| field[j][c].max(0.0) / (sum + 1e-8)).collect()
        })
        .collect()
}

#[test]
fn skin_field_matches_a_literal_reading_of_the_release() {
    let b = procedural_body();
    let a = Avatar::build_with(&b.model, &b.parts, &[], 0).unwrap();
    let (star, weights) = star_template(&a);
    let res = 40;
    let field = SkinField::build(&star, &weights, res).unwrap();
    let want = reference(&star, &weights, res);
    // The voxels the Gaussians sample: those nearest a template vertex.
    let r = res;
    let mut touched = vec![false; r * r * r];
    for v in star.chunks(3) {
        let i: Vec<usize> = (0..3).map(|k| (((v[k] - field.lo[k]) / (field.hi[k] - field.lo[k]) * (r - 1) as f64).round() as usize).min(r - 1)).collect();
        touched[(i[2] * r + i[1]) * r + i[0]] = true;
    }
    let is_near = |c: usize| touched[c];
    let (mut worst, mut dropped, mut near, mut fingers) = (0.0f64, 0.0f64, 0.0f64, 0);
    for (c, row) in want.iter().enumerate() {
        let slots: Vec<(usize, f64)> = (0..SLOTS).map(|k| (field.joints[c * SLOTS + k] as usize, field.weights[c * SLOTS + k] as f64)).filter(|s| s.1 > 0.0).collect();
        for &(j, w) in &slots {
            worst = worst.max((w - row[j]).abs());
        }
        // What the slots leave out is the weakest of the voxel's joints.
        let kept: f64 = slots.iter().map(|s| row[s.0]).sum();
        dropped = dropped.max(1.0 - kept - if row.iter().all(|&w| w == 0.0) { 1.0 } else { 0.0 });
        let weakest = slots.last().map_or(0.0, |s| s.1);
        for (j, &w) in row.iter().enumerate() {
            assert!(slots.iter().any(|s| s.0 == j) || w <= weakest + 1e-5, "voxel {c}: joint {j} ({w}) left out while {weakest} kept");
        }
        // Finger joints only where the surface is (they are not diffused).
        fingers += row[25..].iter().any(|&w| w > 0.0) as usize;
        near = near.max(if is_near(c) { 1.0 - kept } else { 0.0 });
    }
    eprintln!("field {res}^3 vs the dense f64 reading: worst weight error {worst:.2e}; most weight left out of {SLOTS} slots {dropped:.2e}, at the template's voxels {near:.2e}; {fingers} voxels with finger weights");
    assert!(worst < 2e-5, "{worst}");
    // Far from the body the few diffused traces of many joints are all a voxel has; at the
    // body, where the Gaussians sample, few joints matter.
    assert!(near < 1e-3, "{near}");
    assert!(fingers > 0, "no voxel near a finger: the test's grid is too coarse");
}

/// Trilinear sampling reads a grid point's own weights there, the mean of two neighbours half
/// way between them, and nothing outside the box.
#[test]
fn skin_field_samples_trilinearly_and_is_zero_outside() {
    let b = procedural_body();
    let a = Avatar::build_with(&b.model, &b.parts, &[], 0).unwrap();
    let field = a.skin_field(24).unwrap().unwrap();
    let r = field.res;
    let point = |x: usize, y: usize, z: usize| [x, y, z].iter().enumerate().map(|(k, &i)| field.lo[k] + (field.hi[k] - field.lo[k]) * i as f64 / (r - 1) as f64).collect::<Vec<f64>>();
    let dense = |c: usize| {
        let mut row = vec![0.0; NUM_JOINTS];
        for k in 0..SLOTS {
            row[field.joints[c * SLOTS + k] as usize] += field.weights[c * SLOTS + k] as f64;
        }
        row
    };
    // A voxel inside the body's box with weight on several joints.
    let (x, y, z) = (r / 2, r / 2, r / 2);
    let c = (z * r + y) * r + x;
    assert!(dense(c).iter().sum::<f64>() > 0.95);
    let p = point(x, y, z);
    let mut row = vec![0.0; NUM_JOINTS];
    field.accumulate([p[0], p[1], p[2]], 1.0, &mut row);
    row.iter().zip(dense(c)).for_each(|(a, b)| assert!((a - b).abs() < 1e-12, "{a} vs {b}"));
    let q = point(x + 1, y, z);
    let mut half = vec![0.0; NUM_JOINTS];
    field.accumulate([(p[0] + q[0]) / 2.0, p[1], p[2]], 1.0, &mut half);
    let (d0, d1) = (dense(c), dense(c + 1));
    for j in 0..NUM_JOINTS {
        assert!((half[j] - (d0[j] + d1[j]) / 2.0).abs() < 1e-9, "joint {j}");
    }
    let mut out = vec![0.0; NUM_JOINTS];
    field.accumulate([field.hi[0] + 0.5, p[1], p[2]], 1.0, &mut out);
    assert!(out.iter().all(|&w| w == 0.0));
    assert!(field.influences([field.hi[0] + 1.0, p[1], p[2]], 0.01, &a.parents).is_none());
}

/// The procedural avatar by the field: body Gaussians mostly keep the dominant joint the paper's
/// rule gives (the two rules differ where limbs meet), every row sums to one, hands and face
/// keep the model's weights, and a thigh Gaussian moved onto the chest hangs from the chest.
#[test]
fn field_skinning_agrees_with_the_nearest_rule_and_follows_the_means() {
    let b = procedural_body();
    let built = Avatar::build_with(&b.model, &b.parts, &[], 1).unwrap();
    let t0 = std::time::Instant::now();
    let field = built.skin_field(64).unwrap().unwrap();
    eprintln!("skinning field 64^3: {:.2} s", t0.elapsed().as_secs_f64());
    let mut a = built.clone();
    let zero = vec![0.0f32; 3 * a.n];
    let changed = a.reskin_field(&field, &zero, &a.log_scales.clone());
    let body: Vec<usize> = (0..a.n).filter(|&i| a.parts[i] == PART_BODY).collect();
    let same = body.iter().filter(|&&i| a.skin_joints[i * INFLUENCES] == built.skin_joints[i * INFLUENCES]).count();
    eprintln!("{changed} of {} body Gaussians reweighted; {same} keep their strongest joint", body.len());
    assert!(same as f64 > 0.85 * body.len() as f64, "{same} of {}", body.len());
    for i in 0..a.n {
        let w = &a.skin_weights[i * INFLUENCES..(i + 1) * INFLUENCES];
        assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-5 && w.iter().all(|&x| x >= 0.0), "Gaussian {i}: {w:?}");
        if a.parts[i] != PART_BODY {
            assert_eq!(w, &built.skin_weights[i * INFLUENCES..(i + 1) * INFLUENCES], "Gaussian {i} (not body) changed");
        }
    }
    let strongest = |a: &Avatar, i: usize| a.skin_joints[i * INFLUENCES];
    let thigh = *body.iter().find(|&&i| strongest(&a, i) == 4).expect("a left-knee Gaussian");
    let chest = *body.iter().filter(|&&i| strongest(&a, i) == 9).max_by(|&&x, &&y| a.skin_weights[x * INFLUENCES].total_cmp(&a.skin_weights[y * INFLUENCES])).expect("a spine3 Gaussian");
    let mut offsets = zero.clone();
    for k in 0..3 {
        offsets[3 * thigh + k] = a.canonical_means[3 * chest + k] - a.canonical_means[3 * thigh + k];
    }
    assert_eq!(a.reskin_field(&field, &offsets, &a.log_scales.clone()), 1, "only the moved Gaussian's weights change");
    assert_eq!(strongest(&a, thigh), 9);
    assert_eq!(a.dominant_joint[thigh], a.dominant_joint[chest]);
    // Built twice, the field is the same bit for bit (joints merge in order, not as threads finish).
    let again = built.skin_field(64).unwrap().unwrap();
    assert!(again.weights == field.weights && again.joints == field.joints);
}


/// Training by the field (`skin_field`): the trainer skins by it from the first step and after
/// each re-sampling (here every step, as the release does), the avatar file carries those
/// weights, a player of the file skins by them (not by the paper's rule, which it uses for a
/// file without them), and a file whose weights are not finite and non-negative is refused.
#[test]
fn training_with_the_field_skins_by_it_and_the_file_carries_the_weights() {
    use persona_engine::animation::player::Player;
    use persona_engine::avatar::file::{load, save_avatar, BodyIdentity, Skinning};
    use persona_engine::data::subject::Subject;
    use persona_engine::data::synth::{write_subject, SynthSize};
    use persona_engine::training::avatar::{schedule, AvatarTrainer, TrainConfig};
    let dev = persona_tests::device();
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("skin-field-subject");
    let _ = std::fs::remove_dir_all(&dir);
    write_subject(&dev, &dir, SynthSize::Tiny, 5, &mut |_, _, _| {}).unwrap();
    let s = Subject::open(&dir).unwrap();
    let b = procedural_body();
    let a = Avatar::build_with(&b.model, &b.parts, &[], 0).unwrap();
    let cfg = TrainConfig { steps: Some(3), deform: false, skin_field: true, skin_field_res: 48, reskin_every: 1, ..Default::default() };
    let order = schedule(&s, &cfg);
    let mut t = AvatarTrainer::new(&dev, a.clone(), a.initial_learnables(Default::default(), 1), &cfg, order.len() as u32, None).unwrap();
    for &(si, fi) in &order {
        let split = &s.splits[si];
        t.step(&split.name, &split.frames[fi], &split.load(fi).unwrap(), false).unwrap();
    }
    let l = t.learnables().unwrap();
    let sk = l.skinning.clone().expect("the learnables carry the field's weights");
    let field = a.skin_field(48).unwrap().unwrap();
    let mut want = a.clone();
    want.reskin_field(&field, &l.mean_offsets, &l.log_scales);
    assert!(l.mean_offsets.iter().any(|&o| o != 0.0));
    assert_eq!(sk, Skinning::of(&want), "the trainer's weights are the field's at the trained means");
    assert_ne!(sk.weights, a.skin_weights, "the field's weights are the paper's rule's");
    let path = dir.join("field.avatar.safetensors");
    save_avatar(&path, &BodyIdentity::Procedural { betas: vec![] }, &l, &a).unwrap();
    let (a2, l2, _) = load(&path, None).unwrap();
    assert_eq!(l2.skinning.as_ref(), Some(&sk));
    let gpu_weights = |learn: &persona_engine::avatar::file::Learnables| {
        let p = Player::with_learnables(&dev, a2.clone(), Some(learn), [1.0; 3]).unwrap();
        p.gpu.weights.read_vec::<f32>(&dev, a2.n * INFLUENCES).unwrap()
    };
    assert_eq!(gpu_weights(&l2), sk.weights, "the player skins by the file's weights");
    let mut by_rule = a2.clone();
    by_rule.reskin(&l2.mean_offsets);
    assert_eq!(gpu_weights(&persona_engine::avatar::file::Learnables { skinning: None, ..l2.clone() }), by_rule.skin_weights);
    // A negative weight in the file is named.
    let mut bad = l2.clone();
    bad.skinning.as_mut().unwrap().weights[5] = -0.5;
    save_avatar(&path, &BodyIdentity::Procedural { betas: vec![] }, &bad, &a).unwrap();
    let e = load(&path, None).unwrap_err().to_string();
    assert!(e.contains("skin_weights") && e.contains("non-negative"), "{e}");
    persona_tests::assert_clean(&dev);
}
