//! Avatars: pose, camera, and frames rendered into a host's image (two in flight) or host memory.
use crate::context::PersonaContext;
use crate::error::{guard, invalid, Fail, PersonaResult};
use crate::{VkImage, VkImageView, VkSemaphore};
use ash::vk::{self, Handle};
use persona_engine::animation::builtin::builtin;
use persona_engine::animation::player::{ImageTarget, PendingFrame, Player};
use persona_engine::animation::MotionFrame;
use persona_engine::avatar::Avatar;
use persona_engine::body::procedural::procedural_body;
use persona_engine::Camera;
use std::collections::VecDeque;
use std::ffi::{c_char, CStr};

/// Frames one avatar may have in flight; an older frame is waited for (its own fence) first.
const IN_FLIGHT: usize = 2;

/// An avatar with its pose, camera and frames in flight.
pub struct PersonaAvatar {
    player: Player,
    frame: MotionFrame,
    camera: Camera,
    pending: VecDeque<PendingFrame>,
    overflowed: u64,
    /// (width, height) the buffers were last sized for by a complete, waited-for frame.
    sized_for: Option<(u32, u32)>,
}

/// A pinhole camera, OpenCV axes (x right, y down, z forward): `x_cam = R x_world + t`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct PersonaCamera {
    /// World-to-camera rotation, row-major.
    pub rotation: [f32; 9],
    pub translation: [f32; 3],
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    pub width: u32,
    pub height: u32,
}

/// A host's storage image to render into.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct PersonaImageTarget {
    pub image: VkImage,
    /// A 2D view of the image's one mip level and layer.
    pub view: VkImageView,
    /// VK_FORMAT_R8G8B8A8_UNORM or VK_FORMAT_R16G16B16A16_SFLOAT, with STORAGE usage.
    pub format: u32,
    /// Its layout before the frame (VK_IMAGE_LAYOUT_UNDEFINED: its contents do not matter).
    pub layout: u32,
    /// The layout to leave it in (UNDEFINED: `layout`, or GENERAL when that is UNDEFINED).
    pub final_layout: u32,
    pub width: u32,
    pub height: u32,
}

/// Timeline semaphores of the host's device (0: none): the frame starts once `wait_semaphore`
/// reaches `wait_value` and signals `signal_semaphore` with `signal_value` when it is written.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct PersonaSync {
    pub wait_semaphore: VkSemaphore,
    pub wait_value: u64,
    pub signal_semaphore: VkSemaphore,
    pub signal_value: u64,
}

fn to_camera(c: &PersonaCamera) -> Camera {
    let r = c.rotation.map(|v| v as f64);
    Camera {
        rot: [[r[0], r[1], r[2]], [r[3], r[4], r[5]], [r[6], r[7], r[8]]],
        trans: c.translation.map(|v| v as f64),
        fx: c.fx as f64,
        fy: c.fy as f64,
        cx: c.cx as f64,
        cy: c.cy as f64,
        width: c.width,
        height: c.height,
    }
}

fn from_camera(c: &Camera) -> PersonaCamera {
    PersonaCamera {
        rotation: c.rotation_row_major().map(|v| v as f32),
        translation: c.trans.map(|v| v as f32),
        fx: c.fx as f32,
        fy: c.fy as f32,
        cx: c.cx as f32,
        cy: c.cy as f32,
        width: c.width,
        height: c.height,
    }
}

/// `*p`, or an error naming `what` when `p` is NULL.
fn get<'a, T>(p: *const T, what: &str) -> Result<&'a T, Fail> {
    // SAFETY: a non-null pointer from the caller points to a valid value for the call.
    unsafe { p.as_ref() }.ok_or_else(|| invalid(format!("{what} must not be NULL")))
}

fn get_mut<'a, T>(p: *mut T, what: &str) -> Result<&'a mut T, Fail> {
    // SAFETY: as `get`, and the caller does not use the object from another thread meanwhile.
    unsafe { p.as_mut() }.ok_or_else(|| invalid(format!("{what} must not be NULL")))
}

fn new_avatar(ctx: *mut PersonaContext, out: *mut *mut PersonaAvatar, make: impl FnOnce(&PersonaContext) -> Result<Player, Fail>) -> Result<(), Fail> {
    let ctx = get(ctx, "ctx")?;
    if out.is_null() {
        return Err(invalid("out must not be NULL"));
    }
    let mut player = make(ctx)?;
    player.set_frames_in_flight(IN_FLIGHT + 1);
    let camera = Camera::framing(512, 512);
    let frame = MotionFrame::rest();
    // SAFETY: `out` is a valid pointer to write.
    unsafe { *out = Box::into_raw(Box::new(PersonaAvatar { player, frame, camera, pending: VecDeque::new(), overflowed: 0, sized_for: None })) };
    Ok(())
}

/// The built-in procedural avatar (about 152,000 Gaussians, no licensed data), in the rest pose
/// with a 512x512 framing camera.
#[no_mangle]
pub extern "C" fn persona_avatar_create_builtin(ctx: *mut PersonaContext, out: *mut *mut PersonaAvatar) -> PersonaResult {
    guard("persona_avatar_create_builtin", || {
        new_avatar(ctx, out, |c| {
            let body = procedural_body();
            let avatar = Avatar::build(&body.model, &body.parts, &[])?;
            Ok(Player::new(&c.dev, avatar, [1.0, 1.0, 1.0])?)
        })
    })
}

/// An avatar file (`persona avatar create`, `persona train`) on the procedural body it names.
#[no_mangle]
pub extern "C" fn persona_avatar_load(ctx: *mut PersonaContext, path: *const c_char, out: *mut *mut PersonaAvatar) -> PersonaResult {
    guard("persona_avatar_load", || {
        let path = get(path, "path")?;
        // SAFETY: a non-null `path` is a NUL-terminated string.
        let path = unsafe { CStr::from_ptr(path) }.to_str().map_err(|_| invalid("path is not UTF-8"))?.to_string();
        new_avatar(ctx, out, |c| {
            let (avatar, learn, _) = persona_engine::avatar::file::load(std::path::Path::new(&path), None)?;
            Ok(Player::with_learnables(&c.dev, avatar, Some(&learn), [1.0, 1.0, 1.0])?)
        })
    })
}

/// Destroys an avatar, waiting for its frames still in flight. NULL is ignored.
#[no_mangle]
pub extern "C" fn persona_avatar_destroy(avatar: *mut PersonaAvatar) {
    if !avatar.is_null() {
        let _ = guard("persona_avatar_destroy", || {
            // SAFETY: `avatar` came from a persona_avatar_* constructor and is destroyed once.
            let mut a = unsafe { Box::from_raw(avatar) };
            while let Some(p) = a.pending.pop_front() {
                let _ = p.finish(&mut a.player);
            }
            Ok(())
        });
    }
}

/// Gaussians the avatar renders.
#[no_mangle]
pub extern "C" fn persona_avatar_gaussian_count(avatar: *const PersonaAvatar) -> u32 {
    get(avatar, "avatar").map_or(0, |a| a.player.gpu.n)
}

/// Waits for the avatar's frames in flight (their own fences, not the device).
#[no_mangle]
pub extern "C" fn persona_avatar_wait(avatar: *mut PersonaAvatar) -> PersonaResult {
    guard("persona_avatar_wait", || get_mut(avatar, "avatar")?.retire(0))
}

/// Frames whose tile intersections overflowed the buffers (rendered incomplete; the buffers
/// have grown since), among those finished (see `persona_avatar_wait`). The first frame at a
/// size is rendered and waited for inside `persona_render_to_image` to size the buffers, so
/// later ones rarely overflow.
#[no_mangle]
pub extern "C" fn persona_avatar_overflowed_frames(avatar: *const PersonaAvatar) -> u64 {
    get(avatar, "avatar").map_or(0, |a| a.overflowed)
}

/// Sets the pose: SMPL-X `full_pose` (55 x 3 axis-angle, joint order of SMPL-X), `transl` (3),
/// and `expression` (`n_expression` coefficients; NULL or all zero for none: the built-in body
/// has no expression directions, so a non-zero expression is `PERSONA_RESULT_UNSUPPORTED`).
#[no_mangle]
pub extern "C" fn persona_avatar_set_pose(avatar: *mut PersonaAvatar, full_pose: *const f32, expression: *const f32, n_expression: u32, transl: *const f32) -> PersonaResult {
    guard("persona_avatar_set_pose", || {
        let a = get_mut(avatar, "avatar")?;
        let pose = get(full_pose, "full_pose")?;
        let t = get(transl, "transl")?;
        // SAFETY: the caller passes 165 floats at `full_pose` and 3 at `transl`.
        let (pose, t) = unsafe { (std::slice::from_raw_parts(pose, 165), std::slice::from_raw_parts(t, 3)) };
        if !expression.is_null() && n_expression > 0 {
            // SAFETY: the caller passes `n_expression` floats at `expression`.
            let e = unsafe { std::slice::from_raw_parts(expression, n_expression as usize) };
            if e.iter().any(|&x| x != 0.0) {
                return Err(Fail(PersonaResult::Unsupported, "this avatar's body has no expression directions".into()));
            }
        }
        if let Some(x) = pose.iter().chain(t).find(|x| !x.is_finite()) {
            return Err(invalid(format!("the pose holds a non-finite value {x}")));
        }
        a.frame = MotionFrame { full_pose: pose.iter().map(|&v| v as f64).collect(), transl: [t[0] as f64, t[1] as f64, t[2] as f64], expression: Vec::new() };
        Ok(())
    })
}

/// Sets the pose to frame `frame` of a built-in motion ("turntable", "arm-raise", "punch",
/// "kick", "dance") played over `frames` frames.
#[no_mangle]
pub extern "C" fn persona_avatar_set_motion_frame(avatar: *mut PersonaAvatar, motion: *const c_char, frame: u32, frames: u32) -> PersonaResult {
    guard("persona_avatar_set_motion_frame", || {
        let a = get_mut(avatar, "avatar")?;
        let name = get(motion, "motion")?;
        // SAFETY: a non-null `motion` is a NUL-terminated string.
        let name = unsafe { CStr::from_ptr(name) }.to_string_lossy().into_owned();
        if frame >= frames {
            return Err(invalid(format!("frame {frame} of a {frames}-frame motion")));
        }
        let m = builtin(&name, frames as usize).ok_or_else(|| invalid(format!("no built-in motion {name:?}")))?;
        a.frame = m.frames[frame as usize].clone();
        Ok(())
    })
}

/// Sets the camera.
#[no_mangle]
pub extern "C" fn persona_avatar_set_camera(avatar: *mut PersonaAvatar, camera: *const PersonaCamera) -> PersonaResult {
    guard("persona_avatar_set_camera", || {
        let a = get_mut(avatar, "avatar")?;
        let cam = to_camera(get(camera, "camera")?);
        cam.validate("camera")?;
        a.camera = cam;
        Ok(())
    })
}

/// A front camera that frames a standing body of 1.7 m, `width` x `height` pixels, turned by
/// `angle` radians about the vertical axis.
#[no_mangle]
pub extern "C" fn persona_camera_orbit(width: u32, height: u32, angle: f32, out: *mut PersonaCamera) -> PersonaResult {
    guard("persona_camera_orbit", || {
        let out = get_mut(out, "out")?;
        let cam = Camera::orbit(width, height, angle as f64);
        cam.validate("camera")?;
        *out = from_camera(&cam);
        Ok(())
    })
}

impl PersonaAvatar {
    /// Before the first frame at a size, one frame rendered and waited for here sizes the
    /// intersection buffers (growing them as often as it overflows), so that the frames in
    /// flight after it rarely overflow.
    fn size_buffers(&mut self) -> Result<(), Fail> {
        let size = (self.camera.width, self.camera.height);
        if self.sized_for != Some(size) {
            self.retire(0)?;
            let (frame, cam) = (self.frame.clone(), self.camera.clone());
            self.player.render(&frame, &cam, false)?;
            self.sized_for = Some(size);
        }
        Ok(())
    }

    /// Keeps at most `keep` earlier frames in flight (waiting for the oldest first).
    fn retire(&mut self, keep: usize) -> Result<(), Fail> {
        while self.pending.len() > keep {
            let p = self.pending.pop_front().unwrap();
            let (_, complete) = p.finish(&mut self.player)?;
            if !complete {
                self.overflowed += 1;
            }
        }
        Ok(())
    }
}

/// Renders the avatar into a host's storage image and returns once the work is submitted: the
/// host waits for `sync.signal_semaphore` to reach `sync.signal_value`. Needs a context made
/// with `persona_context_create_vulkan` (the image and semaphores belong to the host's device).
#[no_mangle]
pub extern "C" fn persona_render_to_image(avatar: *mut PersonaAvatar, target: *const PersonaImageTarget, sync: *const PersonaSync) -> PersonaResult {
    guard("persona_render_to_image", || {
        let a = get_mut(avatar, "avatar")?;
        let t = get(target, "target")?;
        let s = if sync.is_null() { PersonaSync::default() } else { *get(sync, "sync")? };
        let target = ImageTarget {
            image: vk::Image::from_raw(t.image),
            view: vk::ImageView::from_raw(t.view),
            format: vk::Format::from_raw(t.format as i32),
            layout: vk::ImageLayout::from_raw(t.layout as i32),
            final_layout: vk::ImageLayout::from_raw(t.final_layout as i32),
            width: t.width,
            height: t.height,
        };
        let waits: Vec<(vk::Semaphore, u64)> = (s.wait_semaphore != 0).then(|| (vk::Semaphore::from_raw(s.wait_semaphore), s.wait_value)).into_iter().collect();
        let signals: Vec<(vk::Semaphore, u64)> = (s.signal_semaphore != 0).then(|| (vk::Semaphore::from_raw(s.signal_semaphore), s.signal_value)).into_iter().collect();
        a.size_buffers()?;
        a.retire(IN_FLIGHT - 1)?;
        let (frame, cam) = (a.frame.clone(), a.camera.clone());
        let p = a.player.submit_to(&frame, &cam, false, Some(&target), &waits, &signals)?;
        a.pending.push_back(p);
        Ok(())
    })
}

/// Renders the avatar and waits for it, writing `width x height x 4` floats (RGBA in [0, 1],
/// rows from the top) to `rgba`, which holds `len` floats.
#[no_mangle]
pub extern "C" fn persona_render_to_buffer(avatar: *mut PersonaAvatar, rgba: *mut f32, len: usize) -> PersonaResult {
    guard("persona_render_to_buffer", || {
        let a = get_mut(avatar, "avatar")?;
        let (w, h) = (a.camera.width as usize, a.camera.height as usize);
        if rgba.is_null() || len < w * h * 4 {
            return Err(invalid(format!("rgba must hold {w} x {h} x 4 floats; it holds {len}")));
        }
        a.retire(0)?;
        let (frame, cam) = (a.frame.clone(), a.camera.clone());
        let (fwd, _) = a.player.render(&frame, &cam, false)?;
        let img = fwd.images()?;
        // SAFETY: `rgba` holds `len >= w * h * 4` floats (checked above).
        let out = unsafe { std::slice::from_raw_parts_mut(rgba, w * h * 4) };
        for p in 0..w * h {
            out[4 * p..4 * p + 3].copy_from_slice(&img.features[3 * p..3 * p + 3]);
            out[4 * p + 3] = img.alpha[p];
        }
        Ok(())
    })
}
