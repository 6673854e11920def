//! PNG (8-bit, values clamped to [0, 1] and stored as they are, no colour management) and
//! OpenEXR (32-bit float channels, for depth, alpha and any linear data).
use crate::{Error, Result};
use std::fs::File;
use std::path::Path;

/// Writes an RGB image [H,W,3] in [0, 1] as PNG; alpha [H,W] adds an alpha channel.
pub fn write_png(path: &Path, width: u32, height: u32, rgb: &[f32], alpha: Option<&[f32]>) -> Result<()> {
    super::write_atomic(path, png(width, height, rgb, alpha))
}

/// The PNG encoder of `write_png`, for a command's `Outputs`.
pub fn png<'a>(width: u32, height: u32, rgb: &'a [f32], alpha: Option<&'a [f32]>) -> impl FnOnce(&mut File) -> std::io::Result<()> + 'a {
    assert_eq!(rgb.len(), (width * height) as usize * 3);
    move |f| std::io::Write::write_all(f, &png_bytes(width, height, rgb, alpha)?)
}

/// The PNG file of an RGB image [H,W,3] in [0, 1] (alpha [H,W] adds a channel), in memory.
pub fn png_bytes(width: u32, height: u32, rgb: &[f32], alpha: Option<&[f32]>) -> std::io::Result<Vec<u8>> {
    let px = (width * height) as usize;
    assert_eq!(rgb.len(), px * 3);
    let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
    let (bytes, color) = match alpha {
        Some(a) => {
            let mut out = Vec::with_capacity(px * 4);
            for i in 0..px {
                out.extend_from_slice(&[q(rgb[3 * i]), q(rgb[3 * i + 1]), q(rgb[3 * i + 2]), q(a[i])]);
            }
            (out, image::ExtendedColorType::Rgba8)
        }
        None => (rgb.iter().map(|&v| q(v)).collect(), image::ExtendedColorType::Rgb8),
    };
    let mut encoded = Vec::new();
    image::ImageEncoder::write_image(image::codecs::png::PngEncoder::new(&mut encoded), &bytes, width, height, color).map_err(std::io::Error::other)?;
    Ok(encoded)
}

/// Reads a PNG (or any 8-bit image the `image` crate reads) as RGB [H,W,3] in [0, 1].
pub fn read_rgb(path: &Path) -> Result<(u32, u32, Vec<f32>)> {
    let name = path.display().to_string();
    super::expect_file(path)?;
    let img = image::open(path).map_err(|e| Error::file(&name, e))?.to_rgb8();
    let (w, h) = img.dimensions();
    Ok((w, h, img.into_raw().into_iter().map(|v| v as f32 / 255.0).collect()))
}

/// Writes named float channels, each [H,W], as one OpenEXR layer.
pub fn write_exr(path: &Path, width: u32, height: u32, channels: &[(&str, &[f32])]) -> Result<()> {
    super::write_atomic(path, exr(width, height, channels))
}

/// The OpenEXR encoder of `write_exr`, for a command's `Outputs`.
pub fn exr<'a>(width: u32, height: u32, channels: &'a [(&'a str, &'a [f32])]) -> impl FnOnce(&mut File) -> std::io::Result<()> + 'a {
    move |f| {
        use exr::prelude::*;
        let px = (width * height) as usize;
        let list: SmallVec<[AnyChannel<FlatSamples>; 4]> = channels
            .iter()
            .map(|(name, v)| {
                assert_eq!(v.len(), px, "channel {name}");
                AnyChannel::new(*name, FlatSamples::F32(v.to_vec()))
            })
            .collect();
        let layer = Layer::new((width as usize, height as usize), LayerAttributes::named("persona"), Encoding::FAST_LOSSLESS, AnyChannels::sort(list));
        Image::from_layer(layer).write().to_buffered(f).map_err(std::io::Error::other)
    }
}
