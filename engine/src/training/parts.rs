//! The trainer's part renders (the release's `mask_hand`, `hand_rgb_tv_reg` and `mask_eye`):
//! each hand and the eyes rendered alone and scored against the body mesh's own triangles of
//! that part, posed without offsets (the SMPL-X hand and eye meshes the release rasterises).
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
    let [_, _, (_, eyes, _)] = part_sets(avatar);
    let face: HashSet<u32> = eyes.into_iter().chain(avatar.expression.index.iter().copied()).collect();
    avatar.faces.chunks(3).filter(|t| t.iter().all(|v| face.contains(v))).flatten().copied().collect()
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
