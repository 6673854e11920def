//! A subject's UV images (`smplx_optimized/smplx_{texture_inpaint, texture_mask,
//! seg_inpaint}.png` in `captured/` and `generated_0/`): the release initialises each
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
    /// [H,W] in {0,1}: texels the photo observed (the rest comes from the generated clip or
    /// is inpainted).
    pub mask: Option<Vec<f32>>,
    pub seg: Option<Texture>,
}

fn read_texture(path: &Path) -> Result<Texture> {
    let (width, height, rgb) = crate::io::image::read_rgb(path)?;
    Ok(Texture { width, height, rgb })
}

/// One split's UV images.
struct SplitImages {
    dir: PathBuf,
    texture: Texture,
    mask: Option<Vec<f32>>,
    seg: Option<Texture>,
}

fn read_split(dir: PathBuf, warnings: &mut Vec<String>) -> Result<Option<SplitImages>> {
    let tex = dir.join("smplx_texture_inpaint.png");
    if !tex.exists() {
        return Ok(None);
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
        Some(m.rgb.chunks(3).map(|c| if c[0] > 0.0 { 1.0 } else { 0.0 }).collect())
    } else {
        warnings.push(format!("{}: no smplx_texture_mask.png; its texture is taken as observed everywhere", dir.display()));
        None
    };
    let seg_path = dir.join("smplx_seg_inpaint.png");
    let seg = if seg_path.exists() {
        let s = read_texture(&seg_path)?;
        same(&seg_path, &s)?;
        Some(s)
    } else {
        None
    };
    Ok(Some(SplitImages { dir, texture, mask, seg }))
}

impl UvImages {
    /// The release's combination: the photo's texture (`captured/`) where its mask marks texels
    /// it observed, the generated clip's (`generated_0/`) elsewhere; segmentation from the
    /// generated clip, else the photo. None (and a warning saying what that turns off) when
    /// neither has a `smplx_texture_inpaint.png`.
    pub fn find(root: &Path, warnings: &mut Vec<String>) -> Result<Option<UvImages>> {
        let cap = read_split(root.join("captured/smplx_optimized"), warnings)?;
        let gen = read_split(root.join("generated_0/smplx_optimized"), warnings)?;
        let (base, other) = match (cap, gen) {
            (Some(c), g) => (c, g),
            (None, Some(g)) => (g, None),
            (None, None) => {
                warnings.push(format!("{}: no smplx_optimized/smplx_texture_inpaint.png in captured/ or generated_0/; initial colours come from the procedural texture", root.display()));
                return Ok(None);
            }
        };
        let mut texture = base.texture.clone();
        let mut seg = base.seg.clone();
        if let Some(g) = &other {
            if (g.texture.width, g.texture.height) != (texture.width, texture.height) {
                return Err(Error::file(g.dir.join("smplx_texture_inpaint.png").display().to_string(), format!("{}x{}; expected the photo's texture size {}x{}", g.texture.width, g.texture.height, texture.width, texture.height)));
            }
            if let Some(m) = &base.mask {
                for (p, &seen) in m.iter().enumerate() {
                    if seen < 0.5 {
                        texture.rgb[3 * p..3 * p + 3].copy_from_slice(&g.texture.rgb[3 * p..3 * p + 3]);
                    }
                }
            }
            if g.seg.is_some() {
                seg = g.seg.clone();
            }
        }
        if seg.is_none() {
            warnings.push(format!("{}: no smplx_seg_inpaint.png; segmentation colours start from the body parts", base.dir.display()));
        }
        Ok(Some(UvImages { dir: base.dir, texture, mask: base.mask, seg }))
    }

    /// Sets `learn`'s colour logits (and `rgb_aux`) and segmentation colours from the images at
    /// each Gaussian's texture coordinates. Returns a line saying what
    /// it did, or why it did nothing (a body model without texture coordinates).
    pub fn initialise(&self, avatar: &Avatar, learn: &mut Learnables) -> String {
        let Some(uvs) = avatar.gaussian_uvs() else {
            return format!("the body model has no texture coordinates (vt, ft): {} is not used; initial colours come from the procedural texture", self.dir.display());
        };
        // The combined texture is inpainted everywhere: every texel is a valid sample.
        let mut colors = vec![0.0f32; 3 * avatar.n];
        colors_from_texture(&mut colors, &uvs, &self.texture);
        learn.color_logits = colors.iter().map(|&c| crate::math::logit(c, 1e-3)).collect();
        learn.rgb_aux_logits = learn.color_logits.clone();
        if let Some(seg) = &self.seg {
            colors_from_texture(&mut learn.seg_colors, &uvs, seg);
        }
        let seg = if self.seg.is_some() { " and their segmentation colours" } else { "" };
        format!("initial colours of all {} Gaussians{seg} from {}", avatar.n, self.dir.display())
    }
}
