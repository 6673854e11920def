//! Synthetic scenes made in code: a body-shaped cloud of Gaussians on the surface of a 1.7 m
//! humanoid (the benchmark's stand-in for a subdivided SMPL-X avatar) and a camera that frames
//! it. Deterministic for a given seed.
use crate::math::{DVec3, Rng};
use crate::scene::Gaussians;

/// A capsule: segment `a`-`b` with radius `r`, and its colour.
struct Capsule {
    a: DVec3,
    b: DVec3,
    r: f64,
    color: [f32; 3],
}

const SKIN: [f32; 3] = [0.87, 0.68, 0.55];
const SHIRT: [f32; 3] = [0.20, 0.45, 0.75];
const TROUSERS: [f32; 3] = [0.25, 0.25, 0.30];
const SHOES: [f32; 3] = [0.55, 0.22, 0.12];

/// World: metres, y up, feet at y = 0, facing +z.
fn humanoid() -> Vec<Capsule> {
    let c = |a: [f64; 3], b: [f64; 3], r: f64, color| Capsule { a: DVec3::from_array(a), b: DVec3::from_array(b), r, color };
    let mut parts = vec![
        c([-0.07, 0.98, 0.0], [-0.07, 1.33, 0.0], 0.13, SHIRT),
        c([0.07, 0.98, 0.0], [0.07, 1.33, 0.0], 0.13, SHIRT),
        c([0.0, 1.40, 0.0], [0.0, 1.52, 0.0], 0.05, SKIN),
        c([0.0, 1.57, 0.0], [0.0, 1.61, 0.0], 0.095, SKIN),
    ];
    for s in [-1.0, 1.0] {
        parts.extend([
            c([0.10 * s, 0.92, 0.0], [0.11 * s, 0.48, 0.0], 0.075, TROUSERS),
            c([0.11 * s, 0.48, 0.0], [0.12 * s, 0.09, 0.0], 0.055, TROUSERS),
            c([0.12 * s, 0.05, -0.02], [0.13 * s, 0.04, 0.14], 0.045, SHOES),
            c([0.21 * s, 1.38, 0.0], [0.31 * s, 1.12, 0.0], 0.047, SHIRT),
            c([0.31 * s, 1.12, 0.0], [0.38 * s, 0.88, 0.02], 0.038, SKIN),
            c([0.38 * s, 0.88, 0.02], [0.41 * s, 0.78, 0.03], 0.033, SKIN),
        ]);
    }
    parts
}


fn inside(c: &Capsule, p: DVec3) -> bool {
    let ab = c.b - c.a;
    let t = ((p - c.a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
    (p - (c.a + ab * t)).length_squared() < c.r * c.r * 0.999
}

/// Total surface area of the humanoid's parts (overlaps included), m^2.
fn area(parts: &[Capsule]) -> Vec<f64> {
    parts.iter().map(|c| 2.0 * std::f64::consts::PI * c.r * (c.b - c.a).length() + 4.0 * std::f64::consts::PI * c.r * c.r).collect()
}

/// `n` Gaussians on the humanoid's visible surface: opacity 1, sigma the sample spacing (as
/// the RMS distance to 3 neighbours gives on a subdivided SMPL-X mesh), RGB by body part with
/// stripes so that motion is visible.
pub fn body_cloud(n: usize, seed: u64) -> Gaussians {
    let parts = humanoid();
    let areas = area(&parts);
    let total: f64 = areas.iter().sum();
    let mut rng = Rng::new(seed);
    let mut g = Gaussians { channels: 3, ..Default::default() };
    // Roughly a fifth of the capsule area hides inside other parts; the spacing uses what shows.
    let spacing = (total * 0.8 / n.max(1) as f64).sqrt();
    while g.sigmas.len() < n {
        let mut pick = rng.f64() * total;
        let mut k = 0;
        while k + 1 < parts.len() && pick > areas[k] {
            pick -= areas[k];
            k += 1;
        }
        let c = &parts[k];
        let axis = c.b - c.a;
        let len = axis.length();
        let w = if len > 1e-9 { axis / len } else { DVec3::Y };
        let u = w.cross(if w.x.abs() < 0.9 { DVec3::X } else { DVec3::Y }).normalize();
        let v = w.cross(u);
        let cyl = 2.0 * std::f64::consts::PI * c.r * len;
        let p = if rng.f64() * (cyl + 4.0 * std::f64::consts::PI * c.r * c.r) < cyl {
            let (t, phi) = (rng.f64(), rng.f64() * std::f64::consts::TAU);
            let (cs, sn) = (phi.cos() * c.r, phi.sin() * c.r);
            c.a + axis * t + u * cs + v * sn
        } else {
            let zz = rng.f64() * 2.0 - 1.0;
            let phi = rng.f64() * std::f64::consts::TAU;
            let s = (1.0 - zz * zz).sqrt();
            let d = DVec3::new(s * phi.cos(), s * phi.sin(), zz);
            let end = if d.dot(w) >= 0.0 { c.b } else { c.a };
            end + d * c.r
        };
        if parts.iter().enumerate().any(|(j, o)| j != k && inside(o, p)) {
            continue;
        }
        let stripe = if ((p.y * 40.0).floor() as i64).rem_euclid(2) == 0 { 1.0 } else { 0.8 };
        g.means.extend(p.to_array().map(|x| x as f32));
        g.sigmas.push(spacing as f32);
        g.opacities.push(1.0);
        g.features.extend(c.color.map(|x| x * stripe as f32));
    }
    g
}

