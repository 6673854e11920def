//! Reads a subject in the release's layout: `SUBJECT/{captured, generated_0, generated_1,
//! test}/`, each with `images/{i}.png`, `masks/{i}.png`, `cam_params/{i}.json` and
//! `smplx_optimized/smplx_params/{i}.json` (required), `depths/{i}.npy` + `{i}_mask.npy`,
//! `normals/{i}.npy` + `{i}_mask.npy`, `segs/{i}.png` + `segs/{i}.npy` (optional maps: a
//! missing one is a warning and disables what needs it), `frame_idx_list.txt` in generated
//! clips; `captured/` also has `image_intrinsics/{i}_albedo.png` (optional) and
//! `smplx_optimized/{shape_param, joint_offset, face_offset}.json`; `test/` has
//! `images/{i}_bbox_orig.json` and `img_shape_orig.json` (optional). Opening indexes the files
//! and checks every camera and SMPL-X file and every map's size; `Split::load` reads a frame's
//! pixels.
use super::{read_camera, read_smplx, SmplxFrame};
use crate::io::npz::{read_npy, Array};
use crate::scene::Camera;
use crate::{Error, Result};
use std::path::{Path, PathBuf};

pub const SPLITS: [&str; 4] = ["captured", "generated_0", "generated_1", "test"];

/// Which optional maps every frame of a split has.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Maps {
    pub depth: bool,
    pub normal: bool,
    pub seg: bool,
    pub albedo: bool,
    /// Face patches (`captured/face_patches/{images/{i}.png, bbox/{i}.json}`).
    pub face: bool,
}

/// One indexed frame.
#[derive(Clone, Debug)]
pub struct FrameInfo {
    pub id: u64,
    pub width: u32,
    pub height: u32,
    pub camera: Camera,
    pub smplx: SmplxFrame,
}

#[derive(Clone, Debug)]
pub struct Split {
    pub name: String,
    pub dir: PathBuf,
    pub frames: Vec<FrameInfo>,
    pub maps: Maps,
}

/// The subject's identity from `captured/smplx_optimized/`.
#[derive(Clone, Debug, Default)]
pub struct Identity {
    /// Shape coefficients (the release fits 100).
    pub shape: Vec<f64>,
    /// [55] per-joint offsets.
    pub joint_offset: Vec<[f64; 3]>,
    /// [V,3] per-vertex face offsets of the model's template.
    pub face_offset: Vec<f64>,
}

#[derive(Clone, Debug)]
pub struct Subject {
    pub root: PathBuf,
    pub splits: Vec<Split>,
    pub identity: Identity,
    /// The UV images for the initial colours, when the subject has them.
    pub uv: Option<super::uv::UvImages>,
    /// Missing optional files and what they disable.
    pub warnings: Vec<String>,
}

/// A frame's pixels: colours [H,W,3] in [0,1], mask [H,W] in {0,1}, and the optional maps
/// with their validity masks.
#[derive(Clone, Debug)]
pub struct FrameData {
    pub rgb: Vec<f32>,
    pub mask: Vec<f32>,
    pub depth: Option<(Vec<f32>, Vec<f32>)>,
    /// Camera-space normals with y and z negated (the release's convention), [H,W,3].
    pub normal: Option<(Vec<f32>, Vec<f32>)>,
    pub seg: Option<(Vec<f32>, Vec<f32>)>,
    pub albedo: Option<Vec<f32>>,
    pub face: Option<FacePatch>,
}

/// A close-up of the face: its pixels [H,W,3] and the box [x, y, w, h] it shows of the frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FacePatch {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<f32>,
    pub bbox: [f64; 4],
}

impl FacePatch {
    /// The camera that sees the patch: the frame's, its intrinsics mapped from the box to the
    /// patch (the release's `cam_param_face`).
    pub fn camera(&self, frame: &crate::scene::Camera) -> crate::scene::Camera {
        face_camera(frame, self.bbox, self.width, self.height)
    }
}

/// `frame` seen through the box `bbox` [x, y, w, h] resampled to `width` x `height`.
pub fn face_camera(frame: &crate::scene::Camera, bbox: [f64; 4], width: u32, height: u32) -> crate::scene::Camera {
    let (sx, sy) = (width as f64 / bbox[2], height as f64 / bbox[3]);
    crate::scene::Camera { fx: frame.fx * sx, fy: frame.fy * sy, cx: (frame.cx - bbox[0]) * sx, cy: (frame.cy - bbox[1]) * sy, width, height, ..frame.clone() }
}

/// A face patch's box file: four finite numbers [x, y, w, h] with w, h > 0.
pub fn read_face_bbox(path: &Path) -> Result<[f64; 4]> {
    let file = path.display().to_string();
    let v = super::json(path)?;
    let n = crate::animation::files::numbers(&v).filter(|n| n.len() == 4 && n.iter().all(|x| x.is_finite()) && n[2] > 0.0 && n[3] > 0.0);
    let n = n.ok_or_else(|| Error::file(&file, "expected [x, y, w, h]: four finite numbers, w and h positive"))?;
    Ok([n[0], n[1], n[2], n[3]])
}

fn frame_err(path: &Path, id: u64, msg: impl std::fmt::Display) -> Error {
    Error::file(path.display().to_string(), format!("frame {id}: {msg}"))
}

/// Frame ids in `dir/images/`: the `{i}.png` files (not `{i}_albedo.png` and the like).
fn image_ids(dir: &Path) -> Result<Vec<u64>> {
    let images = dir.join("images");
    let name = images.display().to_string();
    let mut ids = Vec::new();
    for e in std::fs::read_dir(&images).map_err(|e| Error::file(&name, format!("required folder: {e}")))? {
        let p = e.map_err(|e| Error::file(&name, e))?.path();
        if p.extension().is_some_and(|x| x == "png") {
            if let Some(i) = p.file_stem().and_then(|s| s.to_str()).and_then(|s| s.parse().ok()) {
                ids.push(i);
            }
        }
    }
    ids.sort();
    if ids.is_empty() {
        return Err(Error::file(&name, "no {i}.png frames"));
    }
    Ok(ids)
}

fn npy_shape(path: &Path) -> Result<Vec<usize>> {
    // Only the header is needed to check the shape; the file is small enough to read whole.
    Ok(read_npy(path)?.shape)
}

impl Split {
    fn open(root: &Path, name: &str, warnings: &mut Vec<String>) -> Result<Split> {
        let dir = root.join(name);
        if !dir.is_dir() {
            return Err(Error::file(dir.display().to_string(), format!("missing split {name:?} (a subject has {})", SPLITS.join(", "))));
        }
        let mut ids = image_ids(&dir)?;
        let list = dir.join("frame_idx_list.txt");
        if name.starts_with("generated") {
            match std::fs::read_to_string(&list) {
                Ok(text) => {
                    let mut listed = Vec::new();
                    for (ln, tok) in text.split_whitespace().enumerate() {
                        listed.push(tok.parse::<u64>().map_err(|_| Error::file(list.display().to_string(), format!("entry {}: {tok:?} is not a frame index", ln + 1)))?);
                    }
                    let mut sorted = listed.clone();
                    sorted.sort();
                    if sorted != ids {
                        let missing: Vec<u64> = listed.iter().filter(|i| !ids.contains(i)).copied().collect();
                        let extra: Vec<u64> = ids.iter().filter(|i| !listed.contains(i)).copied().collect();
                        return Err(Error::file(list.display().to_string(), format!("frame indices do not match images/: listed without an image {missing:?}, images not listed {extra:?}")));
                    }
                    ids = listed;
                }
                Err(_) => warnings.push(format!("{}: no frame_idx_list.txt; frames in index order", dir.display())),
            }
        }
        let has = |sub: &str| dir.join(sub).is_dir();
        let mut maps = Maps { depth: has("depths"), normal: has("normals"), seg: has("segs"), albedo: name == "captured" && has("image_intrinsics"), face: name == "captured" && has("face_patches") };
        for (on, what, disables) in [(maps.depth, "depths/", "the depth loss"), (maps.normal, "normals/", "the normal loss"), (maps.seg, "segs/", "the segmentation loss")] {
            if !on {
                warnings.push(format!("{}: no {what}; {disables} is off for this split", dir.display()));
            }
        }
        if name == "captured" && !maps.albedo {
            warnings.push(format!("{}: no image_intrinsics/; the albedo target is off", dir.display()));
        }
        if name == "captured" && !maps.face {
            warnings.push(format!("{}: no face_patches/; the face patch terms are off", dir.display()));
        }
        let mut frames = Vec::new();
        for &id in &ids {
            let img = dir.join(format!("images/{id}.png"));
            let (width, height) = image::image_dimensions(&img).map_err(|e| frame_err(&img, id, e))?;
            let mask = dir.join(format!("masks/{id}.png"));
            match image::image_dimensions(&mask) {
                Ok(d) if d == (width, height) => {}
                Ok(d) => return Err(frame_err(&mask, id, format!("mask is {}x{}, the image {width}x{height}", d.0, d.1))),
                Err(e) => return Err(frame_err(&mask, id, format!("required mask: {e}"))),
            }
            let cam_path = dir.join(format!("cam_params/{id}.json"));
            if !cam_path.exists() {
                return Err(frame_err(&cam_path, id, "required camera file is missing"));
            }
            let camera = read_camera(&cam_path, width, height).map_err(|e| Error::Invalid(format!("frame {id}: {e}")))?;
            let smplx_path = dir.join(format!("smplx_optimized/smplx_params/{id}.json"));
            if !smplx_path.exists() {
                return Err(frame_err(&smplx_path, id, "required SMPL-X parameter file is missing"));
            }
            let smplx = read_smplx(&smplx_path).map_err(|e| Error::Invalid(format!("frame {id}: {e}")))?;
            let hw = vec![height as usize, width as usize];
            let mut hw3 = hw.clone();
            hw3.push(3);
            let checks: [(bool, &str, &Vec<usize>); 4] =
                [(maps.depth, "depths/{}.npy", &hw), (maps.depth, "depths/{}_mask.npy", &hw), (maps.normal, "normals/{}.npy", &hw3), (maps.normal, "normals/{}_mask.npy", &hw)];
            for (on, pattern, want) in checks {
                if !on {
                    continue;
                }
                let p = dir.join(pattern.replace("{}", &id.to_string()));
                let got = npy_shape(&p).map_err(|e| Error::Invalid(format!("frame {id}: {e}")))?;
                if &got != want {
                    return Err(frame_err(&p, id, format!("expected shape {want:?} (the image's size), found {got:?}")));
                }
            }
            if maps.seg {
                let p = dir.join(format!("segs/{id}.png"));
                let d = image::image_dimensions(&p).map_err(|e| frame_err(&p, id, e))?;
                if d != (width, height) {
                    return Err(frame_err(&p, id, format!("segmentation is {}x{}, the image {width}x{height}", d.0, d.1)));
                }
                let v = dir.join(format!("segs/{id}.npy"));
                let got = npy_shape(&v).map_err(|e| Error::Invalid(format!("frame {id}: {e}")))?;
                if got != hw {
                    return Err(frame_err(&v, id, format!("expected shape {hw:?} (the image's size), found {got:?}")));
                }
            }
            if maps.albedo {
                let p = dir.join(format!("image_intrinsics/{id}_albedo.png"));
                if !p.exists() {
                    warnings.push(format!("{}: frame {id} has no albedo; the albedo target is off", p.display()));
                    maps.albedo = false;
                }
            }
            if maps.face {
                let (img, bbox) = (dir.join(format!("face_patches/images/{id}.png")), dir.join(format!("face_patches/bbox/{id}.json")));
                if !img.exists() || !bbox.exists() {
                    warnings.push(format!("{}: frame {id} has no face patch (images/{id}.png and bbox/{id}.json); the face patch terms are off", dir.join("face_patches").display()));
                    maps.face = false;
                } else {
                    read_face_bbox(&bbox).map_err(|e| Error::Invalid(format!("frame {id}: {e}")))?;
                }
            }
            frames.push(FrameInfo { id, width, height, camera, smplx });
        }
        Ok(Split { name: name.to_string(), dir, frames, maps })
    }

    /// Reads frame `i`'s pixels and maps, checking values (finite depths and normals).
    pub fn load(&self, i: usize) -> Result<FrameData> {
        let f = &self.frames[i];
        let id = f.id;
        let px = f.width as usize * f.height as usize;
        let p = |s: String| self.dir.join(s);
        let rgb = read_image(&p(format!("images/{id}.png")), f)?;
        let mask = read_gray(&p(format!("masks/{id}.png")), f)?.iter().map(|&v| (v >= 0.5) as u8 as f32).collect();
        let npy = |path: PathBuf, n: usize| -> Result<Vec<f32>> {
            let a: Array = read_npy(&path)?;
            let v: Vec<f32> = a.to_f64().iter().map(|&x| x as f32).collect();
            if v.len() != n {
                return Err(frame_err(&path, id, format!("{} values, {n} expected", v.len())));
            }
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                return Err(frame_err(&path, id, format!("value {k} is {}; expected finite values", v[k])));
            }
            Ok(v)
        };
        let depth = if self.maps.depth { Some((npy(p(format!("depths/{id}.npy")), px)?, npy(p(format!("depths/{id}_mask.npy")), px)?)) } else { None };
        let normal = if self.maps.normal { Some((npy(p(format!("normals/{id}.npy")), 3 * px)?, npy(p(format!("normals/{id}_mask.npy")), px)?)) } else { None };
        let seg = if self.maps.seg { Some((read_image(&p(format!("segs/{id}.png")), f)?, npy(p(format!("segs/{id}.npy")), px)?)) } else { None };
        let albedo = if self.maps.albedo { Some(read_image(&p(format!("image_intrinsics/{id}_albedo.png")), f)?) } else { None };
        let face = if self.maps.face {
            let path = p(format!("face_patches/images/{id}.png"));
            let (width, height, rgb) = crate::io::image::read_rgb(&path).map_err(|e| frame_err(&path, id, e))?;
            Some(FacePatch { width, height, rgb, bbox: read_face_bbox(&p(format!("face_patches/bbox/{id}.json")))? })
        } else {
            None
        };
        Ok(FrameData { rgb, mask, depth, normal, seg, albedo, face })
    }
}

fn read_image(path: &Path, f: &FrameInfo) -> Result<Vec<f32>> {
    let (w, h, rgb) = crate::io::image::read_rgb(path)?;
    if (w, h) != (f.width, f.height) {
        return Err(frame_err(path, f.id, format!("{w}x{h}, the frame is {}x{}", f.width, f.height)));
    }
    Ok(rgb)
}

fn read_gray(path: &Path, f: &FrameInfo) -> Result<Vec<f32>> {
    let img = image::open(path).map_err(|e| frame_err(path, f.id, e))?.to_luma32f();
    if img.dimensions() != (f.width, f.height) {
        return Err(frame_err(path, f.id, format!("{:?}, the frame is {}x{}", img.dimensions(), f.width, f.height)));
    }
    Ok(img.into_raw())
}

fn read_identity(root: &Path, warnings: &mut Vec<String>) -> Result<Identity> {
    let dir = root.join("captured/smplx_optimized");
    let nums = |name: &str, key: Option<&str>| -> Result<Option<Vec<f64>>> {
        let path = dir.join(name);
        if !path.exists() {
            return Ok(None);
        }
        let file = path.display().to_string();
        let v = super::json(&path)?;
        let v = match key {
            Some(k) if v.get(k).is_some() => v[k].clone(),
            _ => v,
        };
        let out = crate::animation::files::numbers(&v).ok_or_else(|| Error::file(&file, "expected numbers (nested lists)"))?;
        if let Some(x) = out.iter().find(|x| !x.is_finite()) {
            return Err(Error::file(&file, format!("expected finite values, found {x}")));
        }
        Ok(Some(out))
    };
    let shape = nums("shape_param.json", Some("shape_param"))?;
    let joints = nums("joint_offset.json", Some("joint_offset"))?;
    let face = nums("face_offset.json", Some("face_offset"))?;
    if let Some(j) = &joints {
        if j.len() != 55 * 3 {
            return Err(Error::file(dir.join("joint_offset.json").display().to_string(), format!("expected 55 x 3 numbers, found {}", j.len())));
        }
    }
    if let Some(f) = &face {
        if f.len() % 3 != 0 {
            return Err(Error::file(dir.join("face_offset.json").display().to_string(), format!("expected V x 3 numbers, found {}", f.len())));
        }
    }
    for (have, what) in [(shape.is_some(), "shape_param.json"), (joints.is_some(), "joint_offset.json"), (face.is_some(), "face_offset.json")] {
        if !have {
            warnings.push(format!("{}: no {what}; the template's value is used", dir.display()));
        }
    }
    Ok(Identity {
        shape: shape.unwrap_or_default(),
        joint_offset: joints.map(|j| j.chunks(3).map(|c| [c[0], c[1], c[2]]).collect()).unwrap_or_default(),
        face_offset: face.unwrap_or_default(),
    })
}

/// One split folder on its own (`persona eval AVATAR SUBJECT/test`): the split and warnings.
pub fn open_split(dir: &Path) -> Result<(Split, Vec<String>)> {
    let name = dir.file_name().and_then(|s| s.to_str()).unwrap_or("test").to_string();
    let root = dir.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let mut warnings = Vec::new();
    let split = Split::open(root, &name, &mut warnings)?;
    Ok((split, warnings))
}

impl Subject {
    pub fn open(root: &Path) -> Result<Subject> {
        if !root.is_dir() {
            return Err(Error::file(root.display().to_string(), "not a subject folder"));
        }
        let mut warnings = Vec::new();
        let splits = SPLITS.iter().map(|s| Split::open(root, s, &mut warnings)).collect::<Result<Vec<_>>>()?;
        let identity = read_identity(root, &mut warnings)?;
        let uv = super::uv::UvImages::find(root, &mut warnings)?;
        let test = root.join("test");
        if !test.join("images/img_shape_orig.json").exists() && !test.join("img_shape_orig.json").exists() {
            warnings.push(format!("{}: no img_shape_orig.json; evaluation renders at the stored size", test.display()));
        }
        Ok(Subject { root: root.to_path_buf(), splits, identity, uv, warnings })
    }

    pub fn split(&self, name: &str) -> &Split {
        self.splits.iter().find(|s| s.name == name).expect("a subject has every split")
    }

    /// What `persona data check` prints.
    pub fn summary(&self) -> String {
        let mut s = format!("subject {}\n", self.root.display());
        for sp in &self.splits {
            let mut sizes: Vec<(u32, u32)> = sp.frames.iter().map(|f| (f.width, f.height)).collect();
            sizes.sort();
            sizes.dedup();
            let sizes: Vec<String> = sizes.iter().map(|(w, h)| format!("{w}x{h}")).collect();
            let m = sp.maps;
            let maps: Vec<&str> = [(m.depth, "depth"), (m.normal, "normal"), (m.seg, "seg"), (m.albedo, "albedo"), (m.face, "face patches")].iter().filter(|x| x.0).map(|x| x.1).collect();
            s += &format!("  {:<12} {:>4} frames  {}  maps: {}\n", sp.name, sp.frames.len(), sizes.join(", "), if maps.is_empty() { "none".into() } else { maps.join(", ") });
        }
        let id = &self.identity;
        s += &format!("  identity: {} shape parameters, {} joint offsets, {} face offsets\n", id.shape.len(), id.joint_offset.len(), id.face_offset.len() / 3);
        if let Some(uv) = &self.uv {
            let has = |b: bool| if b { "yes" } else { "no" };
            s += &format!("  UV images: {} ({}x{}; mask {}, segmentation {})\n", uv.dir.display(), uv.texture.width, uv.texture.height, has(uv.mask.is_some()), has(uv.seg.is_some()));
        }
        for w in &self.warnings {
            s += &format!("  warning: {w}\n");
        }
        s
    }
}
