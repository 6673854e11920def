//! Motions and camera paths: PERSONA's per-frame SMPL-X json folders, AMASS-style npz
//! (`poses` [T,156 or 165], `trans` [T,3], optional `betas`), built-in named motions, and
//! fixed or orbiting cameras.
pub mod builtin;
pub mod files;
pub mod player;

use crate::body::NUM_JOINTS;

/// One frame of a motion.
#[derive(Clone, Debug, PartialEq)]
pub struct MotionFrame {
    /// [55 x 3] axis-angle, SMPL-X order.
    pub full_pose: Vec<f64>,
    pub transl: [f64; 3],
    /// Expression coefficients (PERSONA's `expr`, 50); empty: neutral.
    pub expression: Vec<f64>,
}

/// A sequence of poses.
#[derive(Clone, Debug)]
pub struct Motion {
    pub name: String,
    pub fps: f64,
    pub frames: Vec<MotionFrame>,
    /// Shape coefficients when the source has them.
    pub betas: Vec<f64>,
    /// One camera per frame when the source has them (a PERSONA split's `cam_params/`; its
    /// poses are then in camera space: render with `data::maps::render_camera`).
    pub cameras: Option<Vec<crate::scene::Camera>>,
}

impl Motion {
    pub fn len(&self) -> usize {
        self.frames.len()
    }
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }
}

impl MotionFrame {
    pub fn rest() -> Self {
        MotionFrame { full_pose: vec![0.0; NUM_JOINTS * 3], transl: [0.0; 3], expression: Vec::new() }
    }
}

/// How the camera moves over a motion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CameraPath {
    Fixed,
    /// One turn around the body over the motion.
    Orbit,
    /// The motion's own cameras (`cam_params/{i}.json` beside a PERSONA folder).
    Motion,
}

impl std::str::FromStr for CameraPath {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "fixed" => Ok(CameraPath::Fixed),
            "orbit" => Ok(CameraPath::Orbit),
            "motion" => Ok(CameraPath::Motion),
            _ => Err(format!("unknown camera path {s:?}; expected fixed, orbit or motion")),
        }
    }
}
