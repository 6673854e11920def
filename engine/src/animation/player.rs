//! Plays a motion on an avatar: per frame, forward kinematics on the CPU (55 joints), then
//! skinning and the render in one command buffer on the GPU.
use super::{CameraPath, MotionFrame};
use crate::avatar::Avatar;
use crate::passes::render::{FrameStats, Images, Renderer};
use crate::passes::skin::GpuAvatar;
use crate::scene::{Camera, RenderSettings};
use crate::synth::orbit_camera;
use crate::{Device, Result};

pub struct Player {
    dev: Device,
    pub avatar: Avatar,
    pub gpu: GpuAvatar,
    pub renderer: Renderer,
    pub settings: RenderSettings,
    /// Also compute the posed surface's normals each frame (training renders them).
    pub with_normals: bool,
}

impl Player {
    pub fn new(dev: &Device, avatar: Avatar, background: [f32; 3]) -> Result<Player> {
        let gpu = GpuAvatar::upload(dev, &avatar)?;
        let mut settings = RenderSettings::persona(3);
        settings.background = background.to_vec();
        Ok(Player { dev: dev.clone(), avatar, gpu, renderer: Renderer::new(dev)?, settings, with_normals: false })
    }

    /// The camera of frame `i` of `count` on `path`.
    pub fn camera(path: CameraPath, width: u32, height: u32, i: usize, count: usize) -> Camera {
        let angle = match path {
            CameraPath::Fixed => 0.0,
            CameraPath::Orbit => i as f64 / count.max(1) as f64 * std::f64::consts::TAU,
        };
        orbit_camera(width, height, angle)
    }

    /// Poses and renders one frame. Returns the frame's stats and the CPU time of forward
    /// kinematics in ms.
    pub fn render(&mut self, frame: &MotionFrame, cam: &Camera, timed: bool) -> Result<(FrameStats, f64)> {
        if frame.full_pose.len() != crate::body::NUM_JOINTS * 3 {
            return Err(crate::Error::Invalid(format!("a pose has {} values; expected 55 x 3", frame.full_pose.len())));
        }
        if let Some(x) = frame.full_pose.iter().chain(&frame.transl).find(|x| !x.is_finite()) {
            return Err(crate::Error::Invalid(format!("a pose holds a non-finite value {x}")));
        }
        let t0 = std::time::Instant::now();
        let transforms = self.avatar.frame_transforms(&frame.full_pose, frame.transl);
        let fk_ms = t0.elapsed().as_secs_f64() * 1e3;
        self.gpu.set_transforms(&self.dev, &transforms)?;
        let gpu = &self.gpu;
        let with_normals = self.with_normals;
        let stats = self.renderer.render_after(&gpu.posed, cam, &self.settings, timed, &mut |rec| {
            gpu.record_skin(rec)?;
            if with_normals {
                gpu.record_normals(rec)?;
            }
            Ok(())
        })?;
        Ok((stats, fk_ms))
    }

    pub fn images(&self) -> Result<Images> {
        self.renderer.images()
    }
}
