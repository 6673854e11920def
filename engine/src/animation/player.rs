//! Plays a motion on an avatar: per frame, forward kinematics on the CPU (55 joints), then
//! skinning and the render in one command buffer on the GPU.
use super::{CameraPath, MotionFrame};
use crate::avatar::file::Learnables;
use crate::avatar::network::triplane_points;
use crate::avatar::Avatar;
use crate::body::procedural::PART_BODY;
use crate::device::{Buffer, InFlight, Recorder};
use ash::vk;
use persona_kernels::WriteImagePush;
use crate::passes::deform::GpuDeformNet;
use crate::math::pose_6d;
use crate::passes::render::{Forward, Renderer};
use crate::passes::skin::GpuAvatar;
use crate::scene::{Camera, RenderSettings};
use crate::{Device, Result};

pub struct Player {
    dev: Device,
    pub avatar: Avatar,
    pub gpu: GpuAvatar,
    pub renderer: Renderer,
    pub settings: RenderSettings,
    /// Also compute the posed surface's normals each frame (training renders them).
    pub with_normals: bool,
    /// The deformation network and what it keeps per avatar (h_tri [N,H], dominant joints).
    deform: Option<(GpuDeformNet, Buffer, Buffer)>,
}

impl Player {
    /// The device the player renders on.
    pub fn device(&self) -> &Device {
        &self.dev
    }

    pub fn new(dev: &Device, avatar: Avatar, background: [f32; 3]) -> Result<Player> {
        Self::with_learnables(dev, avatar, None, background)
    }

    /// A player for an avatar with learnt parameters: static offsets, scales and colours, and
    /// the deformation network, whose offsets are applied before skinning every frame.
    pub fn with_learnables(dev: &Device, mut avatar: Avatar, learn: Option<&Learnables>, background: [f32; 3]) -> Result<Player> {
        if let Some(l) = learn {
            // The body's weights follow the moved means (the paper's rule; none move for an
            // untrained avatar), or are the file's (the release's field rule).
            match &l.skinning {
                Some(sk) => sk.apply(&mut avatar),
                None => {
                    avatar.reskin(&l.mean_offsets);
                }
            }
            for (m, o) in avatar.canonical_means.iter_mut().zip(&l.mean_offsets) {
                *m += o;
            }
            avatar.log_scales = l.log_scales.clone();
            avatar.colors = l.color_logits.iter().map(|&x| crate::math::sigmoid(x)).collect();
        }
        let gpu = GpuAvatar::upload(dev, &avatar)?;
        // A network whose output layer is all zero gives zero offsets exactly (a new avatar's):
        // then it is not run at all.
        let live = |l: &&Learnables| l.net.layers.last().is_some_and(|(w, b)| w.iter().chain(b).any(|&x| x != 0.0));
        let deform = match learn.filter(live) {
            Some(l) => {
                let ring = avatar.ring_mask.clone();
                let net = GpuDeformNet::upload(dev, &l.net.to_net(), &ring)?.with_half_precision(dev, crate::passes::deform::frame_half_precision(dev))?;
                let n = avatar.n as u32;
                let points = Buffer::from_slice(dev, "triplane_points", &triplane_points(&avatar.template_positions))?;
                let h_tri = Buffer::new(dev, "deform.h_tri", n as u64 * net.hidden as u64 * 4)?;
                // Hands and face get no offset: their dominant joint reads as 0 for the network.
                let dom: Vec<u32> = avatar.dominant_joint.iter().zip(&avatar.parts).map(|(&d, &p)| if p == PART_BODY { d as u32 } else { 0 }).collect();
                let dominant = Buffer::from_slice(dev, "deform.dominant", &dom)?;
                let mut rec = dev.recorder()?;
                net.record_triplane(&mut rec, &points, &h_tri, n)?;
                rec.submit()?;
                Some((net, h_tri, dominant))
            }
            None => None,
        };
        let mut settings = RenderSettings::persona(3);
        settings.background = background.to_vec();
        Ok(Player { dev: dev.clone(), avatar, gpu, renderer: Renderer::new(dev)?, settings, with_normals: false, deform })
    }

    /// The deformation network, when this avatar has one.
    pub fn network(&self) -> Option<&GpuDeformNet> {
        self.deform.as_ref().map(|d| &d.0)
    }

    /// The camera of frame `i` of `count` on `path`.
    pub fn camera(path: CameraPath, width: u32, height: u32, i: usize, count: usize) -> Camera {
        let angle = match path {
            CameraPath::Fixed => 0.0,
            CameraPath::Orbit => i as f64 / count.max(1) as f64 * std::f64::consts::TAU,
            // The motion's own cameras are the caller's (`Motion::cameras`); fixed otherwise.
            CameraPath::Motion => 0.0,
        };
        Camera::orbit(width, height, angle)
    }

    /// Poses and renders one frame and waits for it. Returns the frame and the CPU time of
    /// forward kinematics in ms.
    pub fn render(&mut self, frame: &MotionFrame, cam: &Camera, timed: bool) -> Result<(Forward, f64)> {
        self.submit(frame, cam, timed)?.wait(self)
    }

    /// Keeps `n` frames' outputs so that `n` frames can be in flight (`submit` returns before
    /// the GPU is done).
    pub fn set_frames_in_flight(&mut self, n: usize) {
        self.renderer.set_frames_in_flight(n);
    }

    /// Records one whole frame (joint transforms and pose uploaded inside the command stream,
    /// network, skinning, normals, render) and submits it without waiting: the caller may record
    /// the next frame while this one runs. `PendingFrame::wait` finishes it.
    pub fn submit(&mut self, frame: &MotionFrame, cam: &Camera, timed: bool) -> Result<PendingFrame> {
        self.submit_to(frame, cam, timed, None, &[], &[])
    }

    /// `submit`, also writing the frame into a host's storage image, after waiting for the
    /// timeline semaphores `waits` on the GPU and signalling `signals` when done.
    pub fn submit_to(&mut self, frame: &MotionFrame, cam: &Camera, timed: bool, target: Option<&ImageTarget>, waits: &[(vk::Semaphore, u64)], signals: &[(vk::Semaphore, u64)]) -> Result<PendingFrame> {
        if let Some(t) = target {
            t.check(cam)?;
        }
        let mut rec = if timed { self.dev.recorder()?.with_timestamps()? } else { self.dev.recorder()? };
        let (fwd, fk_ms) = self.record_frame(&mut rec, frame, cam)?;
        if let Some(t) = target {
            t.record_write(&mut rec, &fwd)?;
        }
        let redo = waits.is_empty() && signals.is_empty() && target.is_none();
        Ok(PendingFrame { work: rec.submit_with(waits, signals)?, fwd, frame: frame.clone(), cam: cam.clone(), timed, fk_ms, redo })
    }

    /// Records one frame into `rec` (joint transforms and pose uploaded inside the command
    /// stream, network, expression, skinning, normals, render); the caller may record more
    /// (losses, a backward) before submitting. Returns the forward and the CPU time of forward
    /// kinematics in ms.
    pub fn record_frame(&mut self, rec: &mut Recorder, frame: &MotionFrame, cam: &Camera) -> Result<(Forward, f64)> {
        if frame.full_pose.len() != crate::body::NUM_JOINTS * 3 {
            return Err(crate::Error::Invalid(format!("a pose has {} values; expected 55 x 3", frame.full_pose.len())));
        }
        if let Some(x) = frame.full_pose.iter().chain(&frame.transl).find(|x| !x.is_finite()) {
            return Err(crate::Error::Invalid(format!("a pose holds a non-finite value {x}")));
        }
        let t0 = std::time::Instant::now();
        let transforms = self.avatar.frame_transforms(&frame.full_pose, frame.transl);
        let fk_ms = t0.elapsed().as_secs_f64() * 1e3;
        let pose6d = pose_6d(&frame.full_pose[3..66]);
        let gpu = &self.gpu;
        gpu.record_transforms(rec, &transforms);
        if let Some((net, h_tri, dominant)) = &self.deform {
            net.record_pose(rec, &pose6d);
            net.record_frame(rec, h_tri, dominant, &gpu.offsets, gpu.n)?;
        } else if gpu.has_expression() {
            // Without a network nothing else writes the offsets: the expression adds onto zero.
            rec.fill(&gpu.offsets, 0);
        }
        gpu.record_expression(rec, &self.avatar.expression, &gpu.offsets, &frame.expression)?;
        gpu.record_skin(rec)?;
        if self.with_normals {
            gpu.record_normals(rec)?;
        }
        let fwd = self.renderer.record_frame(rec, &gpu.posed, cam, &self.settings)?;
        Ok((fwd, fk_ms))
    }
}

/// A frame submitted by `Player::submit`.
pub struct PendingFrame {
    work: InFlight,
    fwd: Forward,
    frame: MotionFrame,
    cam: Camera,
    timed: bool,
    fk_ms: f64,
    /// Whether an overflowed frame may be rendered again at `wait` (not once it signalled a
    /// host's semaphore or wrote a host's image).
    redo: bool,
}

impl PendingFrame {
    /// Waits for the frame. When its intersections overflowed, the player's buffers have grown
    /// and the frame is rendered again before this returns.
    pub fn wait(self, player: &mut Player) -> Result<(Forward, f64)> {
        let (redo, frame, cam, timed, fk_ms) = (self.redo, self.frame.clone(), self.cam.clone(), self.timed, self.fk_ms);
        let (fwd, complete) = self.finish(player)?;
        if complete || !redo {
            return Ok((fwd, fk_ms));
        }
        player.submit(&frame, &cam, timed)?.wait(player)
    }

    /// Waits for the frame; `false` when its intersections overflowed (the frame is incomplete;
    /// the player's buffers have grown for the next one).
    pub fn finish(self, player: &mut Player) -> Result<(Forward, bool)> {
        let stages = self.work.wait()?;
        let mut fwd = self.fwd;
        let complete = player.renderer.finish(&mut fwd, stages)?;
        Ok((fwd, complete))
    }
}

/// A host's storage image a frame is written into (RGBA8 unorm or RGBA16 float, usage
/// STORAGE, one mip level and layer, the frame's size). The host keeps it and its view alive
/// until the frame's semaphore is signalled. `layout` is its layout before the frame (UNDEFINED:
/// its contents do not matter) and `final_layout` the one to leave it in (UNDEFINED: `layout`,
/// or GENERAL when that is UNDEFINED too).
#[derive(Clone, Copy, Debug)]
pub struct ImageTarget {
    pub image: vk::Image,
    pub view: vk::ImageView,
    pub format: vk::Format,
    pub layout: vk::ImageLayout,
    pub final_layout: vk::ImageLayout,
    pub width: u32,
    pub height: u32,
}

impl ImageTarget {
    fn kernel(&self) -> Result<&'static persona_kernels::Kernel> {
        match self.format {
            vk::Format::R8G8B8A8_UNORM => Ok(&persona_kernels::WRITE_IMAGE),
            vk::Format::R16G16B16A16_SFLOAT => Ok(&persona_kernels::WRITE_IMAGE_RGBA16F),
            f => Err(crate::Error::Invalid(format!("image target: format {f:?}; expected R8G8B8A8_UNORM or R16G16B16A16_SFLOAT"))),
        }
    }

    fn check(&self, cam: &Camera) -> Result<()> {
        self.kernel()?;
        if (self.width, self.height) != (cam.width, cam.height) {
            return Err(crate::Error::Invalid(format!("image target is {}x{}, the camera {}x{}", self.width, self.height, cam.width, cam.height)));
        }
        if self.image == vk::Image::null() || self.view == vk::ImageView::null() {
            return Err(crate::Error::Invalid("image target: null image or view".into()));
        }
        Ok(())
    }

    /// Records the frame's RGBA into the image (its layout moved to GENERAL and back).
    fn record_write(&self, rec: &mut Recorder, fwd: &Forward) -> Result<()> {
        rec.stage("write_image");
        rec.image_layout(self.image, self.layout, vk::ImageLayout::GENERAL);
        let push = WriteImagePush { features: fwd.features.gpu(), alpha: fwd.alpha.gpu(), width: fwd.width, height: fwd.height, channels: fwd.channels, _pad: 0 };
        rec.dispatch_images(self.kernel()?, &push, &[self.view], (fwd.width, fwd.height))?;
        let back = match (self.final_layout, self.layout) {
            (vk::ImageLayout::UNDEFINED, vk::ImageLayout::UNDEFINED) => vk::ImageLayout::GENERAL,
            (vk::ImageLayout::UNDEFINED, before) => before,
            (after, _) => after,
        };
        rec.image_layout(self.image, vk::ImageLayout::GENERAL, back);
        Ok(())
    }
}
