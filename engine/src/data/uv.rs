//! A subject's UV images (`smplx_optimized/smplx_{texture_inpaint, texture_mask,
//! seg_inpaint}.png` in `captured/`, else `generated_0/`): the release initialises each
//! Gaussian's colour and segmentation colour from them at its texture coordinates.
use crate::avatar::file::Learnables;
use crate::avatar::texture::{colors_from_texture, Texture};
use crate::avatar::Avatar;
use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// The UV images of a subject, all of one size.
#[derive(Clone, Debug)]
pub struct UvImages {
    pub dir: PathBuf,
    pub texture: Texture,
    /// [H,W] in {0,1}: texels the texture really covers (the rest is inpainted).
    pub mask: Option<Vec<f32>>,
    pub seg: Option<Texture>,
}

fn read_texture(path: &Path) -> Result<Texture> {
    let (width, height, rgb) = crate::io::image::read_rgb(path)?;
    Ok(Texture { width, height, rgb })
}

impl UvImages {
    /// The first of `captured/`, `generated_0/` with a `smplx_texture_inpaint.png`; None (and a
    /// warning saying what that turns off) when neither has one.
    pub fn find(root: &Path, warnings: &mut Vec<String>) -> Result<Option<UvImages>> {
        for split in ["captured", "generated_0"] {
            let dir = root.join(split).join("smplx_optimized");
            let tex = dir.join("smplx_texture_inpaint.png");
            if !tex.exists() {
                continue;
            }
            let texture = read_texture(&tex)?;
            let same = |p: &Path, t: &Texture| -> Result<()> {
                if (t.width, t.height) != (texture.width, texture.height) {
                    return Err(Error::file(p.display().to_string(), format!("{}x{}; expected the texture's {}x{}", t.width, t.height, texture.width, texture.height)));
                }
                Ok(())
            };
            let mask_path = dir.join("smplx_texture_mask.png");
            let mask = if mask_path.exists() {
                let m = read_texture(&mask_path)?;
                same(&mask_path, &m)?;
                Some(m.rgb.chunks(3).map(|c| if c[0] >= 0.5 { 1.0 } else { 0.0 }).collect())
            } else {
                warnings.push(format!("{}: no smplx_texture_mask.png; the whole texture is taken as valid", dir.display()));
                None
            };
            let seg_path = dir.join("smplx_seg_inpaint.png");
            let seg = if seg_path.exists() {
                let s = read_texture(&seg_path)?;
                same(&seg_path, &s)?;
                Some(s)
            } else {
                warnings.push(format!("{}: no smplx_seg_inpaint.png; segmentation colours start from the body parts", dir.display()));
                None
            };
            return Ok(Some(UvImages { dir, texture, mask, seg }));
        }
        warnings.push(format!("{}: no smplx_optimized/smplx_texture_inpaint.png in captured/ or generated_0/; initial colours come from the procedural texture", root.display()));
        Ok(None)
    }

    /// Sets `learn`'s colour logits (and `rgb_aux`) and segmentation colours from the images at
    /// each Gaussian's texture coordinates, where the mask allows. Returns a line saying what
    /// it did, or why it did nothing (a body model without texture coordinates).
    pub fn initialise(&self, avatar: &Avatar, learn: &mut Learnables) -> String {
        let Some(uvs) = avatar.gaussian_uvs() else {
            return format!("the body model has no texture coordinates (vt, ft): {} is not used; initial colours come from the procedural texture", self.dir.display());
        };
        let mut colors: Vec<f32> = learn.color_logits.iter().map(|&x| 1.0 / (1.0 + (-x).exp())).collect();
        let n = colors_from_texture(&mut colors, &uvs, &self.texture, self.mask.as_deref());
        let logit = |p: f32| {
            let p = p.clamp(1e-3, 1.0 - 1e-3);
            (p / (1.0 - p)).ln()
        };
        learn.color_logits = colors.iter().map(|&c| logit(c)).collect();
        learn.rgb_aux_logits = learn.color_logits.clone();
        let segs = match &self.seg {
            Some(seg) => colors_from_texture(&mut learn.seg_colors, &uvs, seg, self.mask.as_deref()),
            None => 0,
        };
        format!("initial colours of {n} of {} Gaussians (segmentation colours of {segs}) from {}", avatar.n, self.dir.display())
    }
}
