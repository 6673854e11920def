//! The trainer's part renders (the release's `mask_hand`, `hand_rgb_tv_reg` and `mask_eye`):
//! each hand and the eyes rendered alone and scored against the body mesh's own triangles of
//! that part, posed without offsets (the SMPL-X hand and eye meshes the release rasterises).
use crate::avatar::subdivide::Mesh;
use crate::avatar::{Avatar, INFLUENCES};
use crate::body::procedural::PART_HANDS;
use crate::device::Device;
use crate::passes::part_mask::PartRender;
use crate::Result;
use std::collections::HashSet;

/// SMPL-X joints: the wrists and the eyes.
const LEFT_WRIST: usize = 20;
const RIGHT_WRIST: usize = 21;
const EYES: [usize; 2] = [23, 24];

/// Which term a part's render serves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PartKind {
    Hand,
    Eyes,
}

pub(super) struct Parts {
    pub list: Vec<(PartKind, PartRender)>,
}

/// The Gaussians and triangles of the right hand, the left hand and the eyes: hand Gaussians
/// by the wrist their strongest joint hangs from, eye Gaussians by their strongest joint being
/// an eye; a part's triangles are the subdivided mesh's faces with all three corners in it.
pub fn part_sets(avatar: &Avatar) -> [(&'static str, Vec<u32>, Vec<u32>); 3] {
    let strongest = |i: usize| {
        let (j, w) = (&avatar.skin_joints[i * INFLUENCES..(i + 1) * INFLUENCES], &avatar.skin_weights[i * INFLUENCES..(i + 1) * INFLUENCES]);
        j[(0..INFLUENCES).max_by(|&a, &b| w[a].total_cmp(&w[b])).unwrap_or(0)] as usize
    };
    let wrist = |mut j: usize| {
        while j != LEFT_WRIST && j != RIGHT_WRIST {
            match avatar.parents.get(j) {
                Some(&p) if p >= 0 => j = p as usize,
                _ => return None,
            }
        }
        Some(j)
    };
    let (mut right, mut left, mut eyes) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..avatar.n {
        let j = strongest(i);
        if EYES.contains(&j) {
            eyes.push(i as u32);
        } else if avatar.parts[i] == PART_HANDS {
            match wrist(j) {
                Some(RIGHT_WRIST) => right.push(i as u32),
                Some(_) => left.push(i as u32),
                None => {}
            }
        }
    }
    let tris = |set: &[u32]| {
        let inside: HashSet<u32> = set.iter().copied().collect();
        avatar.faces.chunks(3).filter(|t| t.iter().all(|v| inside.contains(v))).flatten().copied().collect::<Vec<u32>>()
    };
    let (tr, tl, te) = (tris(&right), tris(&left), tris(&eyes));
    [("hand_right", right, tr), ("hand_left", left, tl), ("eyes", eyes, te)]
}

/// The face's triangles for the seam map (the release's `render_face_mesh`): the subdivided
/// mesh's faces with all three corners on the eyes or the expression's region.
pub fn face_triangles(avatar: &Avatar) -> Vec<u32> {
    let face: HashSet<u32> = face_set(avatar).into_iter().collect();
    avatar.faces.chunks(3).filter(|t| t.iter().all(|v| face.contains(v))).flatten().copied().collect()
}

/// The face's Gaussians (the release's `is_face_expr + is_eye`): the eyes' and the
/// expression's region, ascending.
pub fn face_set(avatar: &Avatar) -> Vec<u32> {
    let [_, _, (_, eyes, _)] = part_sets(avatar);
    let mut face: Vec<u32> = eyes.into_iter().chain(avatar.expression.index.iter().copied()).collect();
    face.sort_unstable();
    face.dedup();
    face
}

/// The inner mouth and the ring around it (the release's `get_mouth`, for `mouth_in_rgb_reg`),
/// found on the body model's own mesh (the first Gaussians, `base_faces`) at the rest
/// template: the expression's vertices (not the eyes') whose area-weighted normal points backwards (z < 0),
/// within 0.1 of the face's front (z) and more than 0.015 below its mean height (y), grown by
/// two rings of neighbours; the ring is one ring more around them. Carried through the
/// subdivisions as the release upsamples its masks: a midpoint belongs where both ends do.
/// Both empty for a body without such vertices (the procedural body's face has no inside).
pub fn mouth_sets(avatar: &Avatar) -> (Vec<u32>, Vec<u32>) {
    let [_, _, (_, eyes, _)] = part_sets(avatar);
    let (inner, ring) = mouth_sets_on(&avatar.template_positions, &avatar.base_faces, &avatar.expression.index, &eyes, avatar.subdivisions);
    debug_assert!(inner.iter().chain(&ring).all(|&v| (v as usize) < avatar.n));
    (inner, ring)
}

/// `mouth_sets` on a base mesh (`positions` [V,3] from its first vertices on, `faces` [F,3])
/// subdivided `subdivisions` times, with the expression's and the eyes' vertices.
pub fn mouth_sets_on(positions: &[f32], faces: &[u32], expression: &[u32], eyes: &[u32], subdivisions: u32) -> (Vec<u32>, Vec<u32>) {
    let v0 = faces.iter().map(|&v| v as usize + 1).max().unwrap_or(0);
    let p = |v: usize, c: usize| positions[3 * v + c] as f64;
    // Eyeballs face backwards behind the face's front too; they are never the mouth (on
    // SMPL-X they sit above the face's mean height anyway).
    let eyes: HashSet<usize> = eyes.iter().map(|&v| v as usize).collect();
    let expr: Vec<usize> = expression.iter().map(|&v| v as usize).filter(|&v| v < v0).collect();
    if expr.is_empty() {
        return (Vec::new(), Vec::new());
    }
    // Area-weighted normals (only their z's sign is read).
    let mut nz = vec![0.0f64; v0];
    for t in faces.chunks(3) {
        let [a, b, c] = [t[0] as usize, t[1] as usize, t[2] as usize];
        let (e1, e2) = ([0, 1, 2].map(|k| p(b, k) - p(a, k)), [0, 1, 2].map(|k| p(c, k) - p(a, k)));
        let z = e1[0] * e2[1] - e1[1] * e2[0];
        for v in [a, b, c] {
            nz[v] += z;
        }
    }
    let front = expr.iter().map(|&v| p(v, 2)).fold(f64::MIN, f64::max);
    let mid_y = expr.iter().map(|&v| p(v, 1)).sum::<f64>() / expr.len() as f64;
    let mut inner = vec![false; v0];
    for &v in expr.iter().filter(|v| !eyes.contains(v)) {
        inner[v] = nz[v] < 0.0 && p(v, 2) > front - 0.1 && p(v, 1) < mid_y - 0.015;
    }
    for _ in 0..2 {
        inner = grow(faces, &inner);
    }
    let grown = grow(faces, &inner);
    let ring: Vec<bool> = grown.iter().zip(&inner).map(|(&g, &i)| g && !i).collect();
    // The subdivisions again, for their midpoints (the same faces, the same order).
    let mut mesh = Mesh { positions: vec![0.0; 3 * v0], faces: faces.to_vec(), weights: Vec::new(), joints: 0, parts: vec![0; v0], midpoints: Vec::new() };
    for _ in 0..subdivisions {
        mesh = mesh.subdivide();
    }
    let carry = |mut f: Vec<bool>| {
        for &(a, b) in &mesh.midpoints {
            f.push(f[a as usize] && f[b as usize]);
        }
        (0..f.len() as u32).filter(|&v| f[v as usize]).collect::<Vec<u32>>()
    };
    (carry(inner), carry(ring))
}

/// `set` grown by one ring of mesh neighbours (the release's neighbour-list dilation).
pub fn grow(faces: &[u32], set: &[bool]) -> Vec<bool> {
    let mut out = set.to_vec();
    for t in faces.chunks(3) {
        if t.iter().any(|&v| set[v as usize]) {
            for &v in t {
                out[v as usize] = true;
            }
        }
    }
    out
}

impl Parts {
    /// The hands (with their colours' TV) and the eyes; parts the body lacks are left out.
    pub fn new(dev: &Device, avatar: &Avatar, hands: bool, eyes: bool) -> Result<Option<Parts>> {
        let mut list = Vec::new();
        for (name, idx, tris) in part_sets(avatar) {
            let kind = if name == "eyes" { PartKind::Eyes } else { PartKind::Hand };
            if (kind == PartKind::Hand && !hands) || (kind == PartKind::Eyes && !eyes) {
                continue;
            }
            if let Some(p) = PartRender::new(dev, &format!("part.{name}"), &idx, &tris, kind == PartKind::Hand)? {
                list.push((kind, p));
            }
        }
        if list.is_empty() {
            return Ok(None);
        }
        Ok(Some(Parts { list }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 9x9 grid at z = 0.1 facing +z with the triangles of a patch low in the middle turned
    /// to face -z (an inside, as a mouth's): its inner vertex grown by two rings is the inner
    /// mouth, the next ring its ring; midpoints belong where both ends do.
    #[test]
    fn mouth_sets_find_a_backward_patch_below_the_middle() {
        let side = 9usize;
        let positions: Vec<f32> = (0..side * side).flat_map(|v| [(v % side) as f32 * 0.01, (v / side) as f32 * 0.01, 0.1]).collect();
        let at = |x: usize, y: usize| (y * side + x) as u32;
        let mut faces = Vec::new();
        for y in 0..side - 1 {
            for x in 0..side - 1 {
                // Counter-clockwise seen from +z faces +z; the patch around (4, 1) is flipped.
                let flip = (3..5).contains(&x) && y < 2;
                let (a, b, c, d) = (at(x, y), at(x + 1, y), at(x + 1, y + 1), at(x, y + 1));
                if flip {
                    faces.extend([a, c, b, a, d, c]);
                } else {
                    faces.extend([a, b, c, a, c, d]);
                }
            }
        }
        let all: Vec<u32> = (0..(side * side) as u32).collect();
        let (inner, ring) = mouth_sets_on(&positions, &faces, &all, &[], 0);
        // The seeds: vertices whose triangles face -z on the whole (area-weighted), which
        // includes (4, 1) (all its triangles flipped) and only vertices of the flipped patch
        // (below the middle height, 0.04 - 0.015); then two rings around them.
        let mut nz = vec![0.0f64; side * side];
        for t in faces.chunks(3) {
            let q = |v: u32, c: usize| positions[3 * v as usize + c] as f64;
            let z = (q(t[1], 0) - q(t[0], 0)) * (q(t[2], 1) - q(t[0], 1)) - (q(t[1], 1) - q(t[0], 1)) * (q(t[2], 0) - q(t[0], 0));
            t.iter().for_each(|&v| nz[v as usize] += z);
        }
        let seed: Vec<u32> = (0..(side * side) as u32).filter(|&v| nz[v as usize] < 0.0).collect();
        assert!(seed.contains(&at(4, 1)) && seed.iter().all(|&v| (3..=5).contains(&(v as usize % side)) && v as usize / side <= 2), "{seed:?}");
        let mut want = vec![false; side * side];
        seed.iter().for_each(|&v| want[v as usize] = true);
        want = grow(&faces, &grow(&faces, &want));
        let want_inner: Vec<u32> = (0..(side * side) as u32).filter(|&v| want[v as usize]).collect();
        assert_eq!(inner, want_inner);
        let g = grow(&faces, &want);
        let want_ring: Vec<u32> = (0..(side * side) as u32).filter(|&v| g[v as usize] && !want[v as usize]).collect();
        assert_eq!(ring, want_ring);
        assert!(!ring.is_empty() && inner.iter().all(|v| !ring.contains(v)));
        // The eyes are never the mouth.
        assert!(mouth_sets_on(&positions, &faces, &all, &seed, 0).0.is_empty());
        // Nothing above the middle: the same patch moved to the top finds nothing.
        let flipped: Vec<f32> = positions.chunks(3).flat_map(|p| [p[0], 0.08 - p[1], p[2]]).collect();
        let mirrored: Vec<u32> = faces.chunks(3).flat_map(|t| [t[0], t[2], t[1]]).collect();
        assert!(mouth_sets_on(&flipped, &mirrored, &all, &[], 0).0.is_empty());
        // One subdivision: a midpoint belongs where both its ends do.
        let (inner1, _) = mouth_sets_on(&positions, &faces, &all, &[], 1);
        let mut mesh = Mesh { positions: vec![0.0; positions.len()], faces: faces.clone(), weights: Vec::new(), joints: 0, parts: vec![0; side * side], midpoints: Vec::new() };
        mesh = mesh.subdivide();
        let mids = mesh.midpoints.iter().enumerate().filter(|(_, (a, b))| want[*a as usize] && want[*b as usize]).count();
        assert_eq!(inner1.len(), want_inner.len() + mids);
        assert!(inner1.starts_with(&want_inner));
    }
}
