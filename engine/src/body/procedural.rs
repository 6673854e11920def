//! A built-in humanoid made in code: SMPL-X's 55 joints in SMPL-X order and tree, a mesh of
//! about 10,000 vertices built from closed lofted tubes (torso, limbs, feet, head, hands with
//! five three-segment fingers, eyes), part labels (body, hands, face), smooth skinning weights,
//! a joint regressor, and two shape parameters (height, build) as linear blend shapes. It is
//! deterministic and exported in the SMPL-X npz layout, so it stands in for a licensed model.
use super::smplx::BodyModel;
use super::{smplx_parents, NUM_JOINTS};
use crate::math::DVec3;

/// Part labels of vertices (and of the Gaussians made from them).
pub const PART_BODY: u8 = 0;
pub const PART_HANDS: u8 = 1;
pub const PART_FACE: u8 = 2;

/// The procedural body with what SMPL-X files do not carry.
#[derive(Clone, Debug)]
pub struct ProceduralBody {
    pub model: BodyModel,
    /// [V] PART_* per vertex
    pub parts: Vec<u8>,
}

/// Rest joint positions (metres, y up, the body faces +z, its left side is +x), T-pose.
pub fn rest_joints() -> [[f64; 3]; NUM_JOINTS] {
    let mut j = [[0.0; 3]; NUM_JOINTS];
    let body: [[f64; 3]; 25] = [
        [0.0, 0.95, 0.0],
        [0.09, 0.88, 0.0],
        [-0.09, 0.88, 0.0],
        [0.0, 1.06, -0.01],
        [0.10, 0.50, 0.01],
        [-0.10, 0.50, 0.01],
        [0.0, 1.18, -0.01],
        [0.10, 0.09, -0.02],
        [-0.10, 0.09, -0.02],
        [0.0, 1.30, 0.0],
        [0.11, 0.025, 0.10],
        [-0.11, 0.025, 0.10],
        [0.0, 1.46, -0.01],
        [0.07, 1.40, 0.0],
        [-0.07, 1.40, 0.0],
        [0.0, 1.56, 0.01],
        [0.18, 1.41, 0.0],
        [-0.18, 1.41, 0.0],
        [0.44, 1.41, -0.01],
        [-0.44, 1.41, -0.01],
        [0.68, 1.41, 0.0],
        [-0.68, 1.41, 0.0],
        [0.0, 1.535, 0.04],
        [0.032, 1.60, 0.082],
        [-0.032, 1.60, 0.082],
    ];
    j[..25].copy_from_slice(&body);
    // Fingers: index, middle, pinky, ring, thumb (SMPL-X order), three joints each.
    let lens = [0.034, 0.024, 0.020];
    for (first, side) in [(25usize, 1.0f64), (40, -1.0)] {
        for (f, (z, start_x, dir)) in [(0.028, 0.775, [1.0, 0.0, 0.0]), (0.009, 0.78, [1.0, 0.0, 0.0]), (-0.03, 0.765, [1.0, 0.0, 0.0]), (-0.011, 0.775, [1.0, 0.0, 0.0]), (0.04, 0.71, [0.6, -0.25, 0.76])].iter().enumerate() {
            let mut p = [side * start_x, 1.405, *z];
            if f == 4 {
                p = [side * 0.71, 1.395, 0.035];
            }
            for (s, len) in lens.iter().enumerate() {
                j[first + 3 * f + s] = p;
                p = [p[0] + side * dir[0] * len, p[1] + dir[1] * len, p[2] + dir[2] * len];
            }
        }
    }
    j
}

/// One cross-section of a loft: centre, two radii, and the joints its vertices follow.
#[derive(Clone, Copy)]
struct Station {
    c: [f64; 3],
    ru: f64,
    rw: f64,
    /// (joint, weight) pairs, weights summing to 1.
    joints: [(usize, f64); 2],
}

fn st(c: [f64; 3], ru: f64, rw: f64, j: usize) -> Station {
    Station { c, ru, rw, joints: [(j, 1.0), (j, 0.0)] }
}

/// Blend of two joints at a station (a soft joint).
fn st2(c: [f64; 3], ru: f64, rw: f64, a: usize, b: usize, wb: f64) -> Station {
    Station { c, ru, rw, joints: [(a, 1.0 - wb), (b, wb)] }
}

fn lerp3(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
}


struct Builder {
    verts: Vec<[f64; 3]>,
    /// Centre of each vertex's station (for the build blend shape).
    centres: Vec<[f64; 3]>,
    weights: Vec<[(usize, f64); 2]>,
    parts: Vec<u8>,
    faces: Vec<[u32; 3]>,
    /// Per station added: (first vertex, ring size) for joint regression.
    rings: Vec<(usize, usize, [f64; 3])>,
    /// Texture coordinates inside each tube's own chart ([0,1]^2), the chart, and the
    /// triangles' corners in them (parallel to `faces`).
    vt: Vec<[f64; 2]>,
    vt_chart: Vec<u32>,
    ft: Vec<[u32; 3]>,
    charts: u32,
}

impl Builder {
    /// A closed tube through `stations`, `m` vertices a ring, `up` a hint for the ring frame.
    fn loft(&mut self, stations: &[Station], m: usize, up: [f64; 3], part: u8) -> Vec<usize> {
        let mut ring_starts = Vec::new();
        let n = stations.len();
        for (i, s) in stations.iter().enumerate() {
            let a = stations[i.saturating_sub(1)].c;
            let b = stations[(i + 1).min(n - 1)].c;
            let t = (DVec3::from_array(b) - DVec3::from_array(a)).normalize();
            let u = DVec3::from_array(up).cross(t).normalize();
            let w = t.cross(u);
            ring_starts.push(self.verts.len());
            self.rings.push((self.verts.len(), m, s.c));
            for k in 0..m {
                let phi = k as f64 / m as f64 * std::f64::consts::TAU;
                let (cs, sn) = (phi.cos() * s.ru, phi.sin() * s.rw);
                self.verts.push((DVec3::from_array(s.c) + u * cs + w * sn).to_array());
                self.centres.push(s.c);
                self.weights.push(s.joints);
                self.parts.push(part);
            }
        }
        // The tube's chart: ring i at v = (i + 1) / (n + 1) (the caps take the edges), column
        // k at u = k / m, the seam column doubled so that no triangle wraps.
        let chart = self.charts;
        self.charts += 1;
        let vt0 = self.vt.len();
        for i in 0..n {
            for k in 0..=m {
                self.vt.push([k as f64 / m as f64, (i + 1) as f64 / (n + 1) as f64]);
                self.vt_chart.push(chart);
            }
        }
        let uv = |i: usize, k: usize| (vt0 + i * (m + 1) + k) as u32;
        for i in 0..n - 1 {
            let (r0, r1) = (ring_starts[i], ring_starts[i + 1]);
            for k in 0..m {
                let k1 = (k + 1) % m;
                let (a, b, c, d) = ((r0 + k) as u32, (r0 + k1) as u32, (r1 + k) as u32, (r1 + k1) as u32);
                // Counter-clockwise seen from outside (SMPL-X's winding): normals point out.
                self.faces.push([a, b, c]);
                self.faces.push([b, d, c]);
                self.ft.push([uv(i, k), uv(i, k + 1), uv(i + 1, k)]);
                self.ft.push([uv(i, k + 1), uv(i + 1, k + 1), uv(i + 1, k)]);
            }
        }
        // Caps: a centre vertex at each end.
        for (end, ring, flip) in [(0usize, ring_starts[0], true), (n - 1, ring_starts[n - 1], false)] {
            let s = &stations[end];
            let centre = self.verts.len() as u32;
            self.verts.push(s.c);
            self.centres.push(s.c);
            self.weights.push(s.joints);
            self.parts.push(part);
            for k in 0..m {
                let (a, b) = ((ring + k) as u32, (ring + (k + 1) % m) as u32);
                self.faces.push(if flip { [centre, b, a] } else { [centre, a, b] });
                // Each cap triangle has its own centre texel on the chart's edge row.
                let c = self.vt.len() as u32;
                self.vt.push([(k as f64 + 0.5) / m as f64, if flip { 0.0 } else { 1.0 }]);
                self.vt_chart.push(chart);
                let (ua, ub) = (uv(end, k), uv(end, k + 1));
                self.ft.push(if flip { [c, ub, ua] } else { [c, ua, ub] });
            }
        }
        ring_starts
    }
}

/// Stations along a straight bone `a`-`b` (joints ja then jb), radii tapering, blending into
/// the next joint over the last quarter.
fn limb(a: [f64; 3], b: [f64; 3], r0: (f64, f64), r1: (f64, f64), ja: usize, jb: usize, count: usize, out: &mut Vec<Station>) {
    for i in 0..count {
        let t = i as f64 / count as f64;
        let blend = ((t - 0.75) / 0.25).clamp(0.0, 1.0) * 0.5;
        let ru = r0.0 + (r1.0 - r0.0) * t;
        let rw = r0.1 + (r1.1 - r0.1) * t;
        out.push(st2(lerp3(a, b, t), ru, rw, ja, jb, blend));
    }
}

/// The humanoid with `height` (1.0: 1.7 m) and `build` (girth factor) applied through its blend
/// shapes (betas = [(height - 1) / 0.1, (build - 1) / 0.1]).
pub fn procedural_body() -> ProceduralBody {
    let j = rest_joints();
    let mut b = Builder { verts: vec![], centres: vec![], weights: vec![], parts: vec![], faces: vec![], rings: vec![], vt: vec![], vt_chart: vec![], ft: vec![], charts: 0 };
    let up_y = [0.0, 1.0, 0.0];
    let fwd = [0.0, 0.0, 1.0];

    // Torso: from below the hips to the neck, elliptical.
    let mut torso = Vec::new();
    let profile = [(0.80, 0.150, 0.105, 0usize, 0usize, 0.0), (0.88, 0.165, 0.11, 0, 0, 0.0), (0.95, 0.160, 0.108, 0, 3, 0.3), (1.06, 0.140, 0.098, 3, 6, 0.2),
        (1.18, 0.150, 0.102, 6, 9, 0.3), (1.30, 0.170, 0.110, 9, 9, 0.0), (1.38, 0.165, 0.100, 9, 12, 0.2), (1.43, 0.110, 0.080, 9, 12, 0.6), (1.46, 0.060, 0.055, 12, 12, 0.0)];
    for w in profile.windows(2) {
        let (y0, u0, w0, ja, jb, bl) = w[0];
        let (y1, u1, w1, _, _, _) = w[1];
        for s in 0..5 {
            let t = s as f64 / 5.0;
            torso.push(st2([0.0, y0 + (y1 - y0) * t, -0.005], u0 + (u1 - u0) * t, w0 + (w1 - w0) * t, ja, jb, bl * (1.0 - t)));
        }
    }
    let (yl, ul, wl, jl, _, _) = profile[profile.len() - 1];
    torso.push(st([0.0, yl, -0.005], ul, wl, jl));
    // Stations run bottom to top: the frame's "up" must not be the axis; use forward.
    b.loft(&torso, 48, fwd, super::procedural::PART_BODY);

    // Neck and head (the face is the front half of the head).
    let mut head = Vec::new();
    limb(j[12], [0.0, 1.50, 0.0], (0.055, 0.052), (0.058, 0.055), 12, 15, 4, &mut head);
    for i in 0..=16 {
        let t = i as f64 / 16.0;
        let y = 1.50 + 0.22 * t;
        let r = (1.0 - (2.0 * t - 1.0).powi(2)).max(0.0).sqrt();
        let (a, bb) = if y < 1.55 { (22usize, 15usize) } else { (15, 15) };
        head.push(st2([0.0, y, 0.01], 0.02 + 0.068 * r, 0.02 + 0.085 * r, a, bb, if y < 1.55 { 0.5 } else { 0.0 }));
    }
    let first = b.verts.len();
    b.loft(&head, 40, fwd, PART_BODY);
    for v in first..b.verts.len() {
        if b.verts[v][2] > 0.03 && b.verts[v][1] > 1.5 {
            b.parts[v] = PART_FACE;
        }
    }
    // Eyes.
    for e in [23usize, 24] {
        let c = j[e];
        let mut eye = Vec::new();
        for i in 0..=8 {
            let t = i as f64 / 8.0;
            let r = (1.0 - (2.0 * t - 1.0).powi(2)).max(0.0).sqrt() * 0.012 + 1e-4;
            eye.push(st([c[0], c[1], c[2] - 0.012 + 0.024 * t], r, r, e));
        }
        b.loft(&eye, 12, up_y, PART_FACE);
    }
    for side in [1.0f64, -1.0] {
        let (hip, knee, ankle, foot, sh, el, wr) = if side > 0.0 { (1, 4, 7, 10, 16, 18, 20) } else { (2, 5, 8, 11, 17, 19, 21) };
        // Leg: hip, knee, ankle.
        let mut leg = Vec::new();
        limb(lerp3(j[hip], [0.0, 1.0, 0.0], -0.05), j[knee], (0.085, 0.09), (0.055, 0.058), hip, knee, 20, &mut leg);
        limb(j[knee], j[ankle], (0.055, 0.058), (0.038, 0.040), knee, ankle, 18, &mut leg);
        leg.push(st(j[ankle], 0.038, 0.04, ankle));
        b.loft(&leg, 28, fwd, PART_BODY);
        // Foot: heel to toes.
        let mut ft = Vec::new();
        limb([j[ankle][0], 0.05, -0.05], [j[foot][0], 0.03, 0.17], (0.035, 0.045), (0.025, 0.04), ankle, foot, 13, &mut ft);
        ft.push(st([j[foot][0], 0.03, 0.17], 0.02, 0.035, foot));
        b.loft(&ft, 20, up_y, PART_BODY);
        // Arm: shoulder, elbow, wrist (T-pose, along x).
        let mut arm = Vec::new();
        limb(lerp3(j[sh], j[13 + (side < 0.0) as usize], 0.4), j[el], (0.05, 0.048), (0.038, 0.036), sh, el, 18, &mut arm);
        limb(j[el], j[wr], (0.038, 0.036), (0.028, 0.022), el, wr, 17, &mut arm);
        arm.push(st(j[wr], 0.028, 0.022, wr));
        b.loft(&arm, 24, up_y, PART_BODY);
        // Palm: wrist to knuckles, flat.
        let mut palm = Vec::new();
        limb(j[wr], [side * 0.77, 1.405, 0.0], (0.035, 0.016), (0.045, 0.013), wr, wr, 9, &mut palm);
        palm.push(st([side * 0.77, 1.405, 0.0], 0.043, 0.012, wr));
        b.loft(&palm, 20, up_y, PART_HANDS);
        // Fingers: three segments and a tip.
        let base = if side > 0.0 { 25 } else { 40 };
        for f in 0..5 {
            let js = [base + 3 * f, base + 3 * f + 1, base + 3 * f + 2];
            let tip = lerp3(j[js[1]], j[js[2]], 2.0);
            let r = if f == 4 { 0.0105 } else { 0.0085 };
            let mut fing = Vec::new();
            limb(j[js[0]], j[js[1]], (r, r), (r * 0.9, r * 0.9), js[0], js[1], 5, &mut fing);
            limb(j[js[1]], j[js[2]], (r * 0.9, r * 0.9), (r * 0.8, r * 0.8), js[1], js[2], 5, &mut fing);
            limb(j[js[2]], tip, (r * 0.8, r * 0.8), (r * 0.6, r * 0.6), js[2], js[2], 5, &mut fing);
            fing.push(st(tip, r * 0.4, r * 0.4, js[2]));
            b.loft(&fing, 10, up_y, PART_HANDS);
        }
    }
    into_model(b, &j)
}

fn into_model(b: Builder, j: &[[f64; 3]; NUM_JOINTS]) -> ProceduralBody {
    let v = b.verts.len();
    let mut weights = vec![0.0; v * NUM_JOINTS];
    for (i, w) in b.weights.iter().enumerate() {
        for &(jt, wt) in w {
            weights[i * NUM_JOINTS + jt] += wt;
        }
    }
    // Each joint is regressed from the ring whose centre is nearest to it (a ring's centroid
    // is its centre exactly).
    let mut j_regressor = vec![0.0; NUM_JOINTS * v];
    for (jt, p) in j.iter().enumerate() {
        let d = |c: [f64; 3]| (0..3).map(|k| (c[k] - p[k]).powi(2)).sum::<f64>();
        let &(start, m, _) = b.rings.iter().min_by(|x, y| d(x.2).total_cmp(&d(y.2))).unwrap();
        for k in 0..m {
            j_regressor[jt * v + start + k] = 1.0 / m as f64;
        }
    }
    // Blend shapes: 10 shape components (height, build, then zeros) and 10 expression ones
    // on the face (smooth bumps at the mouth, cheeks and brows; see `expression_field`).
    let s = 20;
    let mut shapedirs = vec![0.0; v * 3 * s];
    for i in 0..v {
        for k in 0..3 {
            shapedirs[(i * 3 + k) * s] = 0.1 * b.verts[i][k];
            shapedirs[(i * 3 + k) * s + 1] = 0.1 * (b.verts[i][k] - b.centres[i][k]);
        }
        if b.parts[i] == PART_FACE {
            for e in 0..10 {
                let d = expression_field(e, b.verts[i]);
                (0..3).for_each(|k| shapedirs[(i * 3 + k) * s + 10 + e] = d[k]);
            }
        }
    }
    // The atlas: tube charts in a square grid, each inset by 2% of its cell.
    let grid = (b.charts as f64).sqrt().ceil() as u32;
    let cell = 1.0 / grid as f64;
    let vt: Vec<f64> = b
        .vt
        .iter()
        .zip(&b.vt_chart)
        .flat_map(|(t, &c)| {
            let (cx, cy) = ((c % grid) as f64, (c / grid) as f64);
            [(cx + 0.02 + 0.96 * t[0]) * cell, (cy + 0.02 + 0.96 * t[1]) * cell]
        })
        .collect();
    let model = BodyModel {
        name: "procedural".into(),
        vt,
        ft: b.ft.iter().flatten().copied().collect(),
        v_template: b.verts.iter().flatten().copied().collect(),
        faces: b.faces.iter().flatten().copied().collect(),
        weights,
        j_regressor,
        parents: smplx_parents().to_vec(),
        shapedirs,
        num_shape: 10,
        num_expression: 10,
        posedirs: Vec::new(),
        hands_mean_left: vec![0.0; 45],
        hands_mean_right: vec![0.0; 45],
    };
    ProceduralBody { model, parts: b.parts }
}

/// Expression direction `e` (0..10) at a face point `p`, in metres per unit coefficient: jaw
/// open, smile, brow raise, cheek puff, pucker, then one-sided smiles and brows and a nose
/// wrinkle. Each is a sum of Gaussian bumps on the front of the head.
fn expression_field(e: usize, p: [f64; 3]) -> [f64; 3] {
    let bump = |c: [f64; 3], r: f64, dir: [f64; 3]| {
        let d2: f64 = (0..3).map(|k| (p[k] - c[k]).powi(2)).sum();
        let w = 0.008 * (-d2 / (2.0 * r * r)).exp();
        dir.map(|x| w * x)
    };
    let add = |a: [f64; 3], b: [f64; 3]| [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
    let smile = |s: f64| bump([0.028 * s, 1.525, 0.085], 0.012, [0.5 * s, 0.8, 0.0]);
    let brow = |s: f64| bump([0.032 * s, 1.63, 0.085], 0.015, [0.0, 1.0, 0.0]);
    match e {
        0 => bump([0.0, 1.505, 0.09], 0.025, [0.0, -1.0, 0.0]),
        1 => add(smile(1.0), smile(-1.0)),
        2 => add(brow(1.0), brow(-1.0)),
        3 => add(bump([0.045, 1.55, 0.07], 0.02, [0.5, 0.0, 0.8]), bump([-0.045, 1.55, 0.07], 0.02, [-0.5, 0.0, 0.8])),
        4 => bump([0.0, 1.525, 0.095], 0.012, [0.0, 0.0, 1.0]),
        5 => smile(1.0),
        6 => smile(-1.0),
        7 => brow(1.0),
        8 => brow(-1.0),
        _ => bump([0.0, 1.57, 0.095], 0.01, [0.0, 1.0, 0.3]),
    }
}

/// The model in the SMPL-X npz layout (`persona body export`).
pub fn to_npz(body: &ProceduralBody, file: &str) -> crate::io::npz::Npz {
    use crate::io::npz::{Array, Npz};
    let m = &body.model;
    let v = m.num_vertices();
    let mut z = Npz::new(file);
    z.insert("v_template", Array::from_f64(&[v, 3], &m.v_template));
    z.insert("f", Array::from_i64(&[m.faces.len() / 3, 3], &m.faces.iter().map(|&i| i as i64).collect::<Vec<_>>()));
    z.insert("weights", Array::from_f64(&[v, NUM_JOINTS], &m.weights));
    z.insert("J_regressor", Array::from_f64(&[NUM_JOINTS, v], &m.j_regressor));
    let mut kt: Vec<i64> = m.parents.iter().map(|&p| if p < 0 { 4294967295 } else { p as i64 }).collect();
    kt.extend(0..NUM_JOINTS as i64);
    z.insert("kintree_table", Array::from_i64(&[2, NUM_JOINTS], &kt));
    z.insert("shapedirs", Array::from_f32(&[v, 3, 20], &m.shapedirs.iter().map(|&x| x as f32).collect::<Vec<_>>()));
    z.insert("posedirs", Array::from_f32(&[v, 3, (NUM_JOINTS - 1) * 9], &vec![0.0; v * 3 * (NUM_JOINTS - 1) * 9]));
    for side in ["l", "r"] {
        z.insert(&format!("hands_mean{side}"), Array::from_f64(&[45], &[0.0; 45]));
        let eye: Vec<f64> = (0..45 * 45).map(|i| if i / 45 == i % 45 { 1.0 } else { 0.0 }).collect();
        z.insert(&format!("hands_components{side}"), Array::from_f64(&[45, 45], &eye));
    }
    z.insert("vt", Array::from_f64(&[m.vt.len() / 2, 2], &m.vt));
    z.insert("ft", Array::from_i64(&[m.ft.len() / 3, 3], &m.ft.iter().map(|&i| i as i64).collect::<Vec<_>>()));
    z.insert("part_labels", Array { dtype: crate::io::npz::Dtype::U8, shape: vec![v], data: body.parts.clone() });
    z
}
