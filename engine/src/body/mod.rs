//! Body models: SMPL-X files (loaded and checked), the body forward (blend shapes, joint
//! regression, forward kinematics, linear blend skinning), the joint tree.
pub mod kinematics;
pub mod pose;
pub mod procedural;
pub mod smplx;

/// SMPL-X's 55 joints.
pub const NUM_JOINTS: usize = 55;
/// Body joints 1..=21 drive the deformation network.
pub const NUM_BODY_JOINTS: usize = 21;

/// Expression coefficients a frame carries (the release fits 50 of SMPL-X's 100).
pub const EXPRESSIONS: usize = 50;

/// SMPL-X joint names, in order.
pub const JOINT_NAMES: [&str; NUM_JOINTS] = [
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle", "right_ankle", "spine3",
    "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow",
    "right_elbow", "left_wrist", "right_wrist", "jaw", "left_eye", "right_eye",
    "left_index1", "left_index2", "left_index3", "left_middle1", "left_middle2", "left_middle3", "left_pinky1", "left_pinky2",
    "left_pinky3", "left_ring1", "left_ring2", "left_ring3", "left_thumb1", "left_thumb2", "left_thumb3",
    "right_index1", "right_index2", "right_index3", "right_middle1", "right_middle2", "right_middle3", "right_pinky1",
    "right_pinky2", "right_pinky3", "right_ring1", "right_ring2", "right_ring3", "right_thumb1", "right_thumb2", "right_thumb3",
];

/// SMPL-X's kinematic tree: the parent of each joint (-1 for the pelvis).
pub fn smplx_parents() -> [i32; NUM_JOINTS] {
    let mut p = [0i32; NUM_JOINTS];
    let body = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 15, 15, 15];
    p[..25].copy_from_slice(&body);
    // Hands: index, middle, pinky, ring, thumb, three segments each, chained from the wrist.
    for (hand, wrist) in [(25usize, 20i32), (40, 21)] {
        for finger in 0..5 {
            let first = hand + 3 * finger;
            p[first] = wrist;
            p[first + 1] = first as i32;
            p[first + 2] = first as i32 + 1;
        }
    }
    p
}
