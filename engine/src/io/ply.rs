//! Gaussians in the standard 3D Gaussian Splatting PLY layout: binary little-endian `vertex`
//! elements with `x y z nx ny nz f_dc_0..2 opacity scale_0..2 rot_0..3` (opacity as a logit,
//! log-scales, degree-0 spherical harmonics from the colours), as common splat viewers and the
//! `plyfile` package read them. Reading accepts extra properties (`f_rest_*`, ...) and any order,
//! and refuses anisotropic Gaussians, which the engine does not render.
use crate::scene::Gaussians;
use crate::{Error, Result};
use std::path::Path;

/// The degree-0 spherical-harmonic constant: colour = 0.5 + SH_C0 * f_dc.
pub const SH_C0: f64 = 0.282_094_791_773_878_14;

const PROPS: [&str; 17] = ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"];

/// The file's bytes for `g` (RGB features; `normals` [N,3] or none).
pub fn encode(g: &Gaussians, normals: Option<&[f32]>) -> Result<Vec<u8>> {
    if g.channels != 3 {
        return Err(Error::Invalid(format!("PLY export needs 3 colour channels, found {}", g.channels)));
    }
    let n = g.len();
    let mut out = format!("ply\nformat binary_little_endian 1.0\ncomment persona\nelement vertex {n}\n").into_bytes();
    for p in PROPS {
        out.extend(format!("property float {p}\n").bytes());
    }
    out.extend(b"end_header\n");
    out.reserve(n * PROPS.len() * 4);
    for i in 0..n {
        let o = (g.opacities[i] as f64).clamp(1e-6, 1.0 - 1e-6);
        let s = (g.sigmas[i] as f64).max(1e-30).ln();
        let nrm = normals.map_or([0.0; 3], |v| [v[3 * i], v[3 * i + 1], v[3 * i + 2]]);
        let mut row = vec![g.means[3 * i], g.means[3 * i + 1], g.means[3 * i + 2], nrm[0], nrm[1], nrm[2]];
        row.extend((0..3).map(|c| ((g.features[3 * i + c] as f64 - 0.5) / SH_C0) as f32));
        row.push((o / (1.0 - o)).ln() as f32);
        row.extend([s as f32; 3]);
        row.extend([1.0, 0.0, 0.0, 0.0]);
        for v in row {
            out.extend(v.to_le_bytes());
        }
    }
    Ok(out)
}

#[derive(Clone, Copy)]
enum Ty {
    F32,
    F64,
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
}

impl Ty {
    fn parse(s: &str) -> Option<Ty> {
        Some(match s {
            "float" | "float32" => Ty::F32,
            "double" | "float64" => Ty::F64,
            "uchar" | "uint8" => Ty::U8,
            "char" | "int8" => Ty::I8,
            "ushort" | "uint16" => Ty::U16,
            "short" | "int16" => Ty::I16,
            "uint" | "uint32" => Ty::U32,
            "int" | "int32" => Ty::I32,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Ty::U8 | Ty::I8 => 1,
            Ty::U16 | Ty::I16 => 2,
            Ty::F32 | Ty::U32 | Ty::I32 => 4,
            Ty::F64 => 8,
        }
    }
    fn read(self, b: &[u8]) -> f64 {
        match self {
            Ty::F32 => f32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
            Ty::F64 => f64::from_le_bytes(b[..8].try_into().unwrap()),
            Ty::U8 => b[0] as f64,
            Ty::I8 => b[0] as i8 as f64,
            Ty::U16 => u16::from_le_bytes(b[..2].try_into().unwrap()) as f64,
            Ty::I16 => i16::from_le_bytes(b[..2].try_into().unwrap()) as f64,
            Ty::U32 => u32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
            Ty::I32 => i32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
        }
    }
}

/// Writes `g` (and `normals`) as a 3DGS PLY file, atomically.
pub fn write(path: &Path, g: &Gaussians, normals: Option<&[f32]>) -> Result<()> {
    let bytes = encode(g, normals)?;
    super::write_atomic(path, |f| std::io::Write::write_all(f, &bytes))
}

/// Reads isotropic Gaussians from a 3DGS PLY file (binary little-endian).
pub fn read(path: &Path) -> Result<Gaussians> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| Error::file(&file, e))?;
    decode(&file, &bytes)
}

/// `read` on the file's bytes (`file` names it in errors).
pub fn decode(file: &str, bytes: &[u8]) -> Result<Gaussians> {
    let bad = |key: &str, msg: String| Error::input(file, key, msg);
    let end = bytes.windows(11).position(|w| w == b"end_header\n").ok_or_else(|| bad("header", "no end_header line: not a PLY file".into()))?;
    let header = std::str::from_utf8(&bytes[..end]).map_err(|_| bad("header", "not text".into()))?;
    let mut lines = header.lines();
    if lines.next() != Some("ply") {
        return Err(bad("header", "does not start with \"ply\"".into()));
    }
    let (mut n, mut props, mut in_vertex, mut seen_vertex, mut before) = (0usize, Vec::new(), false, false, 0usize);
    for line in lines {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["format", f, _] if *f != "binary_little_endian" => return Err(bad("format", format!("{f}; expected binary_little_endian"))),
            ["element", name, count] => {
                if seen_vertex && !in_vertex {
                    // Elements after the vertices do not matter.
                } else if *name == "vertex" {
                    n = count.parse().map_err(|_| bad("element vertex", format!("count {count:?}")))?;
                    in_vertex = true;
                    seen_vertex = true;
                    continue;
                } else if !seen_vertex {
                    // An element before the vertices: its rows come first; only fixed-size ones
                    // can be skipped.
                    let c: usize = count.parse().map_err(|_| bad("element", format!("count {count:?}")))?;
                    if c > 0 {
                        return Err(bad("element", format!("{name} before vertex; expected vertex first")));
                    }
                }
                in_vertex = false;
            }
            ["property", "list", ..] if in_vertex => return Err(bad("vertex", "list properties are not supported".into())),
            ["property", ty, name] if in_vertex => {
                let t = Ty::parse(ty).ok_or_else(|| bad(name, format!("type {ty}")))?;
                props.push((name.to_string(), t, before));
                before += t.size();
            }
            _ => {}
        }
    }
    let stride = before;
    let body = &bytes[end + 11..];
    let need = n.checked_mul(stride).ok_or_else(|| bad("element vertex", format!("{n} vertices overflow")))?;
    if body.len() < need {
        return Err(bad("element vertex", format!("{n} vertices of {stride} bytes need {need} bytes; the file holds {}", body.len())));
    }
    let col = |name: &str| props.iter().find(|p| p.0 == name).map(|p| (p.1, p.2));
    let need_col = |name: &str| col(name).ok_or_else(|| bad(name, "missing property".into()));
    let (x, y, z) = (need_col("x")?, need_col("y")?, need_col("z")?);
    let colour: Vec<(Ty, usize)> = match (col("f_dc_0"), col("red")) {
        (Some(_), _) => vec![need_col("f_dc_0")?, need_col("f_dc_1")?, need_col("f_dc_2")?],
        (None, Some(_)) => vec![need_col("red")?, need_col("green")?, need_col("blue")?],
        _ => return Err(bad("f_dc_0", "missing property (and no red/green/blue)".into())),
    };
    let sh = col("f_dc_0").is_some();
    let opacity = col("opacity");
    let scales: Vec<(Ty, usize)> = ["scale_0", "scale_1", "scale_2"].iter().filter_map(|s| col(s)).collect();
    if scales.is_empty() {
        return Err(bad("scale_0", "missing property".into()));
    }
    let mut g = Gaussians { channels: 3, ..Default::default() };
    g.means.reserve(3 * n);
    for i in 0..n {
        let row = &body[i * stride..(i + 1) * stride];
        let get = |(t, off): (Ty, usize)| t.read(&row[off..]);
        let m = [get(x), get(y), get(z)];
        let s: Vec<f64> = scales.iter().map(|&c| get(c)).collect();
        if s.iter().any(|v| (v - s[0]).abs() > 1e-4 * s[0].abs().max(1.0)) {
            return Err(bad("scale_0", format!("vertex {i} is anisotropic (log-scales {s:?}); the engine renders isotropic Gaussians only")));
        }
        let c: Vec<f64> = colour.iter().map(|&cc| if sh { 0.5 + SH_C0 * get(cc) } else { get(cc) / 255.0 }).collect();
        let o = opacity.map_or(1.0, |oc| 1.0 / (1.0 + (-get(oc)).exp()));
        let vals = m.iter().chain(&c).chain([&s[0], &o]).copied().collect::<Vec<f64>>();
        if let Some(v) = vals.iter().find(|v| !v.is_finite()) {
            return Err(bad("vertex", format!("vertex {i} holds a non-finite value {v}")));
        }
        g.means.extend(m.map(|v| v as f32));
        g.sigmas.push(s[0].exp() as f32);
        g.opacities.push(o as f32);
        g.features.extend(c.iter().map(|&v| v.clamp(0.0, 1.0) as f32));
    }
    Ok(g)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud() -> Gaussians {
        Gaussians {
            means: vec![0.1, -0.2, 2.0, 0.5, 0.25, 3.0],
            sigmas: vec![0.01, 0.2],
            opacities: vec![1.0, 0.3],
            features: vec![0.9, 0.5, 0.1, 0.0, 1.0, 0.25],
            channels: 3,
        }
    }

    #[test]
    fn round_trips_through_the_3dgs_layout() {
        let g = cloud();
        let bytes = encode(&g, None).unwrap();
        let head = std::str::from_utf8(&bytes[..bytes.windows(11).position(|w| w == b"end_header\n").unwrap()]).unwrap();
        assert!(head.contains("element vertex 2") && head.contains("property float f_dc_0") && head.contains("property float rot_3"));
        let back = decode("t.ply", &bytes).unwrap();
        let close = |a: &[f32], b: &[f32], tol: f32| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol * y.abs().max(1.0));
        assert!(close(&back.means, &g.means, 1e-6) && close(&back.sigmas, &g.sigmas, 1e-5) && close(&back.features, &g.features, 1e-5));
        assert!((back.opacities[0] - 1.0).abs() < 1e-5 && (back.opacities[1] - 0.3).abs() < 1e-5);
    }

    #[test]
    fn extra_properties_and_order_are_accepted_and_bad_files_refused() {
        // A file as other tools write it: doubles, another order, f_rest and an extra element.
        let mut f = b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty double z\nproperty float f_rest_0\nproperty double y\nproperty double x\n".to_vec();
        for p in ["f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2"] {
            f.extend(format!("property float {p}\n").bytes());
        }
        f.extend(b"element face 0\nproperty list uchar int vertex_indices\nend_header\n");
        f.extend(3.0f64.to_le_bytes());
        f.extend(7.0f32.to_le_bytes());
        f.extend(2.0f64.to_le_bytes());
        f.extend(1.0f64.to_le_bytes());
        for v in [0.0f32, 0.0, 0.0, 0.0, -2.0, -2.0, -2.0] {
            f.extend(v.to_le_bytes());
        }
        let g = decode("x.ply", &f).unwrap();
        assert_eq!(g.means, vec![1.0, 2.0, 3.0]);
        assert!((g.opacities[0] - 0.5).abs() < 1e-6 && (g.sigmas[0] - (-2.0f32).exp()).abs() < 1e-6);
        // Anisotropic: refused with a clear reason.
        let mut aniso = f.clone();
        let n = aniso.len();
        aniso[n - 4..].copy_from_slice(&(-1.0f32).to_le_bytes());
        let e = decode("a.ply", &aniso).unwrap_err().to_string();
        assert!(e.contains("a.ply") && e.contains("anisotropic"), "{e}");
        // Truncated and declared-too-large files.
        let e = decode("t.ply", &f[..f.len() - 3]).unwrap_err().to_string();
        assert!(e.contains("t.ply") && e.contains("bytes"), "{e}");
        let huge = String::from_utf8_lossy(&f).replace("element vertex 1", "element vertex 18446744073709551615").into_bytes();
        assert!(decode("h.ply", &huge).is_err());
        assert!(decode("n.ply", b"not a ply").unwrap_err().to_string().contains("n.ply"));
    }
}
