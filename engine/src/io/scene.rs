//! Scene files in the fixture schema (`../shared/fixtures/splat/README.md`): Gaussians, camera,
//! filter and background in one `.npz`.
use super::npz::{Dim, Npz};
use crate::scene::{Camera, Gaussians, RenderSettings};
use crate::{Error, Result};
use std::path::Path;

/// A scene as read from a file.
#[derive(Clone, Debug)]
pub struct SceneFile {
    pub gaussians: Gaussians,
    pub camera: Camera,
    pub settings: RenderSettings,
    /// Every array of the file (for optional extras such as cotangents).
    pub npz: Npz,
}

fn size_key(npz: &Npz, key: &str) -> Result<u32> {
    let v = npz.scalar_i64(key)?;
    if v <= 0 || v > crate::scene::MAX_IMAGE_EDGE as i64 {
        return Err(Error::input(&npz.file, key, format!("expected 1..={} pixels, found {v}", crate::scene::MAX_IMAGE_EDGE)));
    }
    Ok(v as u32)
}

/// A scene in the fixture schema, ready to write.
pub fn scene_npz(file: &str, g: &Gaussians, cam: &Camera, s: &RenderSettings) -> Npz {
    use super::npz::Array;
    let n = g.len();
    let mut z = Npz::new(file);
    z.insert("means", Array::from_f32(&[n, 3], &g.means));
    z.insert("sigmas", Array::from_f32(&[n], &g.sigmas));
    z.insert("colors", Array::from_f32(&[n, g.channels], &g.features));
    z.insert("opacities", Array::from_f32(&[n], &g.opacities));
    z.insert("R", Array::from_f64(&[3, 3], &cam.rot.concat()));
    z.insert("t", Array::from_f64(&[3], &cam.trans));
    for (k, v) in [("fx", cam.fx), ("fy", cam.fy), ("cx", cam.cx), ("cy", cam.cy), ("filter2d", s.filter2d), ("filter3d", s.filter3d)] {
        z.insert(k, Array::from_f64(&[], &[v]));
    }
    z.insert("width", Array::from_i64(&[], &[cam.width as i64]));
    z.insert("height", Array::from_i64(&[], &[cam.height as i64]));
    z.insert("compensation", Array::from_i64(&[], &[s.compensation as i64]));
    z.insert("background", Array::from_f32(&[s.background.len()], &s.background));
    z
}

impl SceneFile {
    pub fn read(path: &Path) -> Result<SceneFile> {
        let npz = Npz::read(path)?;
        let f = &npz.file;
        let n = npz.get("sigmas", &[Dim::Any])?.shape[0];
        let colors = npz.get("colors", &[Dim::Exactly(n), Dim::Any])?;
        let channels = colors.shape[1];
        let gaussians = Gaussians {
            means: npz.f32s("means", &[Dim::Exactly(n), Dim::Exactly(3)])?,
            sigmas: npz.f32s("sigmas", &[Dim::Exactly(n)])?,
            opacities: npz.f32s("opacities", &[Dim::Exactly(n)])?,
            features: npz.f32s("colors", &[Dim::Exactly(n), Dim::Exactly(channels)])?,
            channels,
        };
        gaussians.validate(f, "colors")?;
        let r = npz.f64s("R", &[Dim::Exactly(3), Dim::Exactly(3)])?;
        let t = npz.f64s("t", &[Dim::Exactly(3)])?;
        let camera = Camera {
            rot: [[r[0], r[1], r[2]], [r[3], r[4], r[5]], [r[6], r[7], r[8]]],
            trans: [t[0], t[1], t[2]],
            fx: npz.scalar_f64("fx")?,
            fy: npz.scalar_f64("fy")?,
            cx: npz.scalar_f64("cx")?,
            cy: npz.scalar_f64("cy")?,
            width: size_key(&npz, "width")?,
            height: size_key(&npz, "height")?,
        };
        camera.validate(f)?;
        let compensation = match npz.scalar_i64("compensation")? {
            0 => false,
            1 => true,
            v => return Err(Error::input(f, "compensation", format!("expected 0 or 1, found {v}"))),
        };
        let settings = RenderSettings {
            filter2d: npz.scalar_f64("filter2d")?,
            compensation,
            filter3d: if npz.has("filter3d") { npz.scalar_f64("filter3d")? } else { 0.0 },
            background: npz.f32s("background", &[Dim::Exactly(channels)])?,
        };
        settings.validate(f, channels)?;
        Ok(SceneFile { gaussians, camera, settings, npz })
    }
}
