//! Renders every map of a frame from an avatar, as the subject layout stores them: colours on
//! a background, alpha, depth, camera-space normals and part segmentation colours. The body is
//! posed by the player (skinning and surface normals on the GPU); the normals and segmentation
//! are then splatted as features of the same posed Gaussians.
use crate::animation::player::Player;
use crate::animation::MotionFrame;
use crate::avatar::file::Learnables;
use crate::avatar::Avatar;
use crate::passes::render::{Forward, GpuGaussians, Renderer};
use crate::scene::{Camera, RenderSettings};
use crate::{Device, Result};

/// One frame's maps, [H,W] or [H,W,3].
#[derive(Clone, Debug)]
pub struct FrameMaps {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<f32>,
    pub alpha: Vec<f32>,
    /// Expected depth along the camera axis where alpha > 0, else 0.
    pub depth: Vec<f32>,
    /// Unit camera-space normals (OpenCV axes) where alpha > 0, else 0.
    pub normal: Vec<f32>,
    /// Segmentation colours (alpha-normalised) where alpha > 0, else 0.
    pub seg: Vec<f32>,
}

impl FrameMaps {
    /// The frame as a subject's files would hold it (`synth` writes these): colours `rgb`,
    /// the mask alpha >= 0.5, and depth, normals (y and z negated) and segmentation inside it.
    pub fn frame_data(&self, rgb: &[f32]) -> super::subject::FrameData {
        let mask: Vec<f32> = self.alpha.iter().map(|&a| (a >= 0.5) as u8 as f32).collect();
        let inside = |k: usize| mask[k / 3] > 0.5;
        let depth = self.depth.iter().zip(&mask).map(|(&d, &m)| d * m).collect();
        let normal = self.normal.iter().enumerate().map(|(k, &v)| if !inside(k) { 0.0 } else if k % 3 == 0 { v } else { -v }).collect();
        let seg = self.seg.iter().enumerate().map(|(k, &v)| if inside(k) { v } else { 0.0 }).collect();
        super::subject::FrameData { rgb: rgb.to_vec(), depth: Some((depth, mask.clone())), normal: Some((normal, mask.clone())), seg: Some((seg, mask.clone())), mask, albedo: None, face: None }
    }
}

pub struct MapRenderer {
    dev: Device,
    pub player: Player,
    seg_colors: Vec<f32>,
    renderer: Renderer,
}

impl MapRenderer {
    /// An avatar with its learnables (None: its initial colours, no network), composited on
    /// `background`.
    pub fn new(dev: &Device, avatar: Avatar, learn: Option<&Learnables>, background: [f32; 3]) -> Result<MapRenderer> {
        let seg_colors = match learn {
            Some(l) => l.seg_colors.clone(),
            None => avatar.parts.iter().flat_map(|&p| crate::avatar::file::SEG_COLORS[p as usize]).collect(),
        };
        let mut player = Player::with_learnables(dev, avatar, learn, background)?;
        player.with_normals = true;
        Ok(MapRenderer { dev: dev.clone(), player, seg_colors, renderer: Renderer::new(dev)? })
    }

    pub fn render(&mut self, frame: &MotionFrame, cam: &Camera) -> Result<FrameMaps> {
        Ok(self.render_forward(frame, cam)?.1)
    }

    /// `render`, also handing back the colour render's forward state (its images stay valid
    /// until the next frame), for metrics recorded on the GPU.
    pub fn render_forward(&mut self, frame: &MotionFrame, cam: &Camera) -> Result<(Forward, FrameMaps)> {
        let (fwd, _) = self.player.render(frame, cam, false)?;
        let colour = fwd.images()?;
        // The posed Gaussians again, with [seg, normal] as their six features.
        let mut g = self.player.gpu.posed.download(&self.dev)?;
        let n = g.len();
        let normals: Vec<f32> = self.player.gpu.normals.read_vec(&self.dev, 3 * n)?;
        let r = cam.rot;
        let mut features = Vec::with_capacity(6 * n);
        for i in 0..n {
            features.extend_from_slice(&self.seg_colors[3 * i..3 * i + 3]);
            let w = [normals[3 * i] as f64, normals[3 * i + 1] as f64, normals[3 * i + 2] as f64];
            for row in r {
                features.push((row[0] * w[0] + row[1] * w[1] + row[2] * w[2]) as f32);
            }
        }
        g.features = features;
        g.channels = 6;
        let settings = RenderSettings { background: vec![0.0; 6], ..self.player.settings.clone() };
        let extra = self.renderer.render(&GpuGaussians::upload(&self.dev, &g)?, cam, &settings, false)?.images()?;
        let px = (cam.width * cam.height) as usize;
        let (mut depth, mut normal, mut seg) = (vec![0f32; px], vec![0f32; 3 * px], vec![0f32; 3 * px]);
        for p in 0..px {
            let a = colour.alpha[p];
            if a <= 1e-4 {
                continue;
            }
            depth[p] = colour.depth[p] / a;
            let f = &extra.features[6 * p..6 * p + 6];
            for c in 0..3 {
                seg[3 * p + c] = f[c] / a;
            }
            let len = (f[3] * f[3] + f[4] * f[4] + f[5] * f[5]).sqrt();
            if len > 1e-8 {
                for c in 0..3 {
                    normal[3 * p + c] = f[3 + c] / len;
                }
            }
        }
        Ok((fwd, FrameMaps { width: cam.width, height: cam.height, rgb: colour.features, alpha: colour.alpha, depth, normal, seg }))
    }
}

/// The camera a subject's frame is rendered with: its intrinsics, identity extrinsics. The
/// release poses the body in camera space, maps it to the world with R^-1 (x - t) and renders
/// with R, t: the identity on camera-space points, so posing in camera space and rendering with
/// identity extrinsics gives the same image.
pub fn render_camera(cam: &Camera) -> Camera {
    Camera { rot: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], trans: [0.0; 3], ..cam.clone() }
}
