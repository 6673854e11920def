//! NumPy `.npz` archives (stored or deflated) of little-endian `.npy` arrays: read with
//! shape and dtype checks that name the file and key, written atomically.
use crate::{Error, Result};
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::Path;

/// Element type of an array as stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dtype {
    F32,
    F64,
    I32,
    I64,
    U32,
    U64,
    U8,
    Bool,
}

impl Dtype {
    fn parse(d: &str) -> Option<Dtype> {
        Some(match d {
            "<f4" => Dtype::F32,
            "<f8" => Dtype::F64,
            "<i4" => Dtype::I32,
            "<i8" => Dtype::I64,
            "<u4" => Dtype::U32,
            "<u8" => Dtype::U64,
            "|u1" | "<u1" => Dtype::U8,
            "|b1" => Dtype::Bool,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Dtype::F32 | Dtype::I32 | Dtype::U32 => 4,
            Dtype::F64 | Dtype::I64 | Dtype::U64 => 8,
            Dtype::U8 | Dtype::Bool => 1,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Dtype::F32 => "float32",
            Dtype::F64 => "float64",
            Dtype::I32 => "int32",
            Dtype::I64 => "int64",
            Dtype::U32 => "uint32",
            Dtype::U64 => "uint64",
            Dtype::U8 => "uint8",
            Dtype::Bool => "bool",
        }
    }
    fn descr(self) -> &'static str {
        match self {
            Dtype::F32 => "<f4",
            Dtype::F64 => "<f8",
            Dtype::I32 => "<i4",
            Dtype::I64 => "<i8",
            Dtype::U32 => "<u4",
            Dtype::U64 => "<u8",
            Dtype::U8 => "|u1",
            Dtype::Bool => "|b1",
        }
    }
}

/// One array: shape, dtype and raw little-endian bytes in C order.
#[derive(Clone, Debug)]
pub struct Array {
    pub dtype: Dtype,
    pub shape: Vec<usize>,
    pub data: Vec<u8>,
}

impl Array {
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn from_f32(shape: &[usize], v: &[f32]) -> Array {
        assert_eq!(shape.iter().product::<usize>(), v.len());
        Array { dtype: Dtype::F32, shape: shape.to_vec(), data: bytemuck::cast_slice(v).to_vec() }
    }
    pub fn from_f64(shape: &[usize], v: &[f64]) -> Array {
        assert_eq!(shape.iter().product::<usize>(), v.len());
        Array { dtype: Dtype::F64, shape: shape.to_vec(), data: bytemuck::cast_slice(v).to_vec() }
    }
    pub fn from_bool(shape: &[usize], v: &[bool]) -> Array {
        assert_eq!(shape.iter().product::<usize>(), v.len());
        Array { dtype: Dtype::Bool, shape: shape.to_vec(), data: v.iter().map(|&b| b as u8).collect() }
    }
    pub fn from_i64(shape: &[usize], v: &[i64]) -> Array {
        assert_eq!(shape.iter().product::<usize>(), v.len());
        Array { dtype: Dtype::I64, shape: shape.to_vec(), data: bytemuck::cast_slice(v).to_vec() }
    }

    /// Values as f64, whatever the stored type.
    pub fn to_f64(&self) -> Vec<f64> {
        let d = &self.data;
        let n = self.len();
        let at = |i: usize, s: usize| &d[i * s..(i + 1) * s];
        (0..n)
            .map(|i| match self.dtype {
                Dtype::F32 => f32::from_le_bytes(at(i, 4).try_into().unwrap()) as f64,
                Dtype::F64 => f64::from_le_bytes(at(i, 8).try_into().unwrap()),
                Dtype::I32 => i32::from_le_bytes(at(i, 4).try_into().unwrap()) as f64,
                Dtype::I64 => i64::from_le_bytes(at(i, 8).try_into().unwrap()) as f64,
                Dtype::U32 => u32::from_le_bytes(at(i, 4).try_into().unwrap()) as f64,
                Dtype::U64 => u64::from_le_bytes(at(i, 8).try_into().unwrap()) as f64,
                Dtype::U8 | Dtype::Bool => d[i] as f64,
            })
            .collect()
    }

    pub fn to_npy(&self) -> Vec<u8> {
        let shape = match self.shape.len() {
            0 => "()".to_string(),
            1 => format!("({},)", self.shape[0]),
            _ => format!("({})", self.shape.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", ")),
        };
        let mut header = format!("{{'descr': '{}', 'fortran_order': False, 'shape': {shape}, }}", self.dtype.descr());
        // Magic (6) + version (2) + length (2) + header, padded with spaces to a multiple of 64, then '\n'.
        let total = (10 + header.len() + 1).div_ceil(64) * 64;
        header.push_str(&" ".repeat(total - 10 - header.len() - 1));
        header.push('\n');
        let mut out = Vec::with_capacity(total + self.data.len());
        out.extend_from_slice(b"\x93NUMPY\x01\x00");
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        out.extend_from_slice(&self.data);
        out
    }
}

/// The arrays of one `.npz` file, by key.
#[derive(Clone, Debug)]
pub struct Npz {
    pub file: String,
    pub arrays: BTreeMap<String, Array>,
    /// Entries not read, with why: strings and pickled Python objects (AMASS's `gender`, the
    /// SMPL-X file's `joint2num`), which are never unpickled, and malformed arrays. Asking for
    /// one is an error that says why; files with such extra entries load.
    pub skipped: BTreeMap<String, String>,
    /// Scalar unicode strings (`np.str_`, dtype `<U{n}`), such as a fixture's `net`.
    pub strings: BTreeMap<String, String>,
    /// Arrays over `DEFER_BYTES`, inflated only when asked for: an unused entry of a small
    /// file (a deflate bomb, or a big table no command reads) costs no memory.
    deferred: BTreeMap<String, Deferred>,
}

/// Arrays larger than this are read from the file when first asked for (`Npz::get`).
const DEFER_BYTES: u64 = 16 << 20;

/// Where a deferred array lies: the zip entry's index, the offset of its data after the .npy
/// header, and what the header declared (checked against the entry and the budget already).
#[derive(Clone, Debug)]
struct Deferred {
    path: std::path::PathBuf,
    index: usize,
    start: usize,
    dtype: Dtype,
    shape: Vec<usize>,
    loaded: std::sync::OnceLock<Array>,
}

impl Deferred {
    fn load(&self, file: &str, key: &str) -> Result<&Array> {
        if let Some(a) = self.loaded.get() {
            return Ok(a);
        }
        let want = self.shape.iter().product::<usize>() * self.dtype.size();
        let f = std::fs::File::open(&self.path).map_err(|e| Error::file(file, e))?;
        let mut zip = zip::ZipArchive::new(f).map_err(|e| Error::file(file, format!("not an npz (zip) archive: {e}")))?;
        let mut entry = zip.by_index(self.index).map_err(|e| Error::file(file, e))?;
        std::io::copy(&mut (&mut entry).take(self.start as u64), &mut std::io::sink()).map_err(|e| Error::input(file, key, e.to_string()))?;
        let mut data = Vec::with_capacity(want);
        (&mut entry).take(want as u64).read_to_end(&mut data).map_err(|e| Error::input(file, key, e.to_string()))?;
        if data.len() < want {
            return Err(Error::input(file, key, format!("truncated: {} bytes of data for shape {:?} {}", data.len(), self.shape, self.dtype.name())));
        }
        Ok(self.loaded.get_or_init(|| Array { dtype: self.dtype, shape: self.shape.clone(), data }))
    }
}

/// Largest array a file may declare, in bytes (`PERSONA_MAX_ARRAY_BYTES` raises it): a small
/// file cannot make the engine allocate more.
pub fn max_array_bytes() -> u64 {
    std::env::var("PERSONA_MAX_ARRAY_BYTES").ok().and_then(|v| v.parse().ok()).unwrap_or(4 << 30)
}

/// How a dimension must look.
#[derive(Clone, Copy, Debug)]
pub enum Dim {
    Exactly(usize),
    Any,
}

impl Npz {
    pub fn read(path: &Path) -> Result<Npz> {
        let file = path.display().to_string();
        super::expect_file(path)?;
        let f = std::fs::File::open(path).map_err(|e| Error::file(&file, e))?;
        let mut zip = zip::ZipArchive::new(f).map_err(|e| Error::file(&file, format!("not an npz (zip) archive: {e}")))?;
        let (mut arrays, mut skipped, mut strings, mut deferred) = (BTreeMap::new(), BTreeMap::new(), BTreeMap::new(), BTreeMap::new());
        for i in 0..zip.len() {
            let mut entry = zip.by_index(i).map_err(|e| Error::file(&file, e))?;
            let name = entry.name().to_string();
            let Some(key) = name.strip_suffix(".npy") else { continue };
            let declared = entry.size();
            // The header first: an entry of another dtype is skipped before its data is read.
            let mut head = Vec::new();
            (&mut entry).take(12).read_to_end(&mut head).map_err(|e| Error::file(&file, format!("{name}: {e}")))?;
            let hlen = match head.get(6) {
                Some(1) if head.len() >= 10 => (u16::from_le_bytes([head[8], head[9]]) as u64).saturating_sub(2),
                Some(2 | 3) if head.len() >= 12 => u32::from_le_bytes([head[8], head[9], head[10], head[11]]) as u64,
                _ => 0,
            };
            if hlen > 1 << 20 {
                skipped.insert(key.to_string(), format!("its .npy header declares {hlen} bytes"));
                continue;
            }
            (&mut entry).take(hlen).read_to_end(&mut head).map_err(|e| Error::file(&file, format!("{name}: {e}")))?;
            if let Some(chars) = scalar_string_header(&head) {
                let mut data = Vec::new();
                (&mut entry).take(chars as u64 * 4).read_to_end(&mut data).map_err(|e| Error::file(&file, format!("{name}: {e}")))?;
                let text: Option<String> = data.chunks_exact(4).map(|c| char::from_u32(u32::from_le_bytes([c[0], c[1], c[2], c[3]]))).collect();
                match text {
                    Some(t) if data.len() == chars * 4 => {
                        strings.insert(key.to_string(), t.trim_end_matches('\0').to_string());
                    }
                    _ => {
                        skipped.insert(key.to_string(), "a malformed unicode string".into());
                    }
                }
                continue;
            }
            let (dtype, shape, start) = match parse_header(&head) {
                Ok(h) => h,
                Err(why) => {
                    skipped.insert(key.to_string(), why);
                    continue;
                }
            };
            let want = shape.iter().try_fold(dtype.size() as u64, |a, &d| a.checked_mul(d as u64)).ok_or_else(|| Error::input(&file, key, format!("shape {shape:?} overflows")))?;
            let limit = max_array_bytes();
            if want > limit {
                return Err(Error::input(&file, key, format!("declares {want} bytes, beyond the limit of {limit} (set PERSONA_MAX_ARRAY_BYTES to raise it)")));
            }
            if want + start as u64 > declared {
                return Err(Error::input(&file, key, format!("truncated: shape {shape:?} {} needs {want} bytes; the entry holds {}", dtype.name(), declared.saturating_sub(start as u64))));
            }
            if want > DEFER_BYTES {
                deferred.insert(key.to_string(), Deferred { path: path.to_path_buf(), index: i, start, dtype, shape, loaded: Default::default() });
                continue;
            }
            let mut data = Vec::with_capacity(want as usize);
            (&mut entry).take(want).read_to_end(&mut data).map_err(|e| Error::file(&file, format!("{name}: {e}")))?;
            if (data.len() as u64) < want {
                return Err(Error::input(&file, key, format!("truncated: {} bytes of data for shape {shape:?} {}", data.len(), dtype.name())));
            }
            arrays.insert(key.to_string(), Array { dtype, shape, data });
        }
        Ok(Npz { file, arrays, skipped, strings, deferred })
    }

    pub fn new(file: &str) -> Npz {
        Npz { file: file.into(), arrays: BTreeMap::new(), skipped: BTreeMap::new(), strings: BTreeMap::new(), deferred: BTreeMap::new() }
    }

    /// The keys of every numeric array (read or deferred).
    pub fn keys(&self) -> Vec<String> {
        self.arrays.keys().chain(self.deferred.keys()).cloned().collect()
    }

    /// The shape an array declares, without reading a deferred one.
    fn shape_of(&self, key: &str) -> Option<&[usize]> {
        self.arrays.get(key).map(|a| a.shape.as_slice()).or_else(|| self.deferred.get(key).map(|d| d.shape.as_slice()))
    }

    /// The array under `key`, reading a deferred one now.
    fn array(&self, key: &str) -> Option<Result<&Array>> {
        match self.arrays.get(key) {
            Some(a) => Some(Ok(a)),
            None => self.deferred.get(key).map(|d| d.load(&self.file, key)),
        }
    }

    pub fn insert(&mut self, key: &str, a: Array) {
        self.arrays.insert(key.into(), a);
    }

    /// The scalar string under `key`.
    pub fn string(&self, key: &str) -> Result<&str> {
        if let Some(s) = self.strings.get(key) {
            return Ok(s);
        }
        let found = if self.has(key) { "a numeric array" } else { "missing" };
        Err(Error::input(&self.file, key, format!("expected a string, found {found}")))
    }

    pub fn has(&self, key: &str) -> bool {
        self.arrays.contains_key(key) || self.deferred.contains_key(key)
    }

    /// The array under `key`, checked against `shape`; Any dims are returned resolved.
    pub fn get(&self, key: &str, shape: &[Dim]) -> Result<&Array> {
        if let Some(why) = self.skipped.get(key) {
            return Err(Error::input(&self.file, key, format!("not read: {why}")));
        }
        if let Some(text) = self.strings.get(key) {
            return Err(Error::input(&self.file, key, format!("is a string ({text:?}), not a numeric array")));
        }
        let found = self.shape_of(key).ok_or_else(|| {
            let keys = self.keys();
            let has = if keys.is_empty() { "no arrays".to_string() } else { keys.join(", ") };
            Error::input(&self.file, key, format!("missing; the file has {has}"))
        })?;
        // The shape is checked before a deferred array is read.
        let fits = found.len() == shape.len()
            && found.iter().zip(shape).all(|(s, d)| match d {
                Dim::Exactly(x) => s == x,
                Dim::Any => true,
            });
        if !fits {
            let want: Vec<String> = shape.iter().map(|d| match d { Dim::Exactly(x) => x.to_string(), Dim::Any => "N".into() }).collect();
            return Err(Error::input(&self.file, key, format!("expected shape [{}], found {:?}", want.join(","), found)));
        }
        self.array(key).expect("a key with a shape")
    }

    /// A float array (float32 or float64 accepted) as f32; non-finite values are an error.
    pub fn f32s(&self, key: &str, shape: &[Dim]) -> Result<Vec<f32>> {
        let a = self.get(key, shape)?;
        if !matches!(a.dtype, Dtype::F32 | Dtype::F64) {
            return Err(Error::input(&self.file, key, format!("expected float32 or float64, found {}", a.dtype.name())));
        }
        let v = a.to_f64();
        let bad = v.iter().filter(|x| !x.is_finite()).count();
        if bad > 0 {
            return Err(Error::input(&self.file, key, format!("expected finite values, found {bad} NaN or infinite")));
        }
        Ok(v.into_iter().map(|x| x as f32).collect())
    }

    /// A float array as f64 (finite).
    pub fn f64s(&self, key: &str, shape: &[Dim]) -> Result<Vec<f64>> {
        let a = self.get(key, shape)?;
        if !matches!(a.dtype, Dtype::F32 | Dtype::F64) {
            return Err(Error::input(&self.file, key, format!("expected float32 or float64, found {}", a.dtype.name())));
        }
        let v = a.to_f64();
        if let Some(x) = v.iter().find(|x| !x.is_finite()) {
            return Err(Error::input(&self.file, key, format!("expected finite values, found {x}")));
        }
        Ok(v)
    }

    /// A float scalar (0-d or one element).
    pub fn scalar_f64(&self, key: &str) -> Result<f64> {
        let a = self.array(key).ok_or_else(|| Error::input(&self.file, key, "missing"))??;
        if a.len() != 1 || a.shape.len() > 1 {
            return Err(Error::input(&self.file, key, format!("expected a scalar, found shape {:?}", a.shape)));
        }
        let v = a.to_f64()[0];
        if !v.is_finite() {
            return Err(Error::input(&self.file, key, format!("expected a finite value, found {v}")));
        }
        Ok(v)
    }

    /// An integer scalar.
    pub fn scalar_i64(&self, key: &str) -> Result<i64> {
        let a = self.array(key).ok_or_else(|| Error::input(&self.file, key, "missing"))??;
        if !matches!(a.dtype, Dtype::I32 | Dtype::I64 | Dtype::U32 | Dtype::U64 | Dtype::U8 | Dtype::Bool) {
            return Err(Error::input(&self.file, key, format!("expected an integer, found {}", a.dtype.name())));
        }
        if a.len() != 1 || a.shape.len() > 1 {
            return Err(Error::input(&self.file, key, format!("expected a scalar, found shape {:?}", a.shape)));
        }
        Ok(a.to_f64()[0] as i64)
    }

    /// Writes every array to `path` (deflated) atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        super::write_atomic(path, |f| self.encode(f))
    }

    /// Writes every array (deflated) into `f`: `write`'s encoder, for a command's `Outputs`.
    pub fn encode(&self, f: &mut std::fs::File) -> std::io::Result<()> {
        let mut zip = zip::ZipWriter::new(f);
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated)
            .large_file(true);
        for k in self.keys() {
            let a = self.array(&k).expect("a listed key").map_err(std::io::Error::other)?;
            zip.start_file(format!("{k}.npy"), opts).map_err(std::io::Error::other)?;
            zip.write_all(&a.to_npy())?;
        }
        zip.finish().map_err(std::io::Error::other)?;
        Ok(())
    }
}

/// The length in characters when the entry is a scalar or one-element unicode string of at
/// most 1024 characters.
fn scalar_string_header(b: &[u8]) -> Option<usize> {
    let start = match b.get(6)? {
        1 => 10,
        2 | 3 => 12,
        _ => return None,
    };
    let hlen = b.len().checked_sub(start)?;
    let header = std::str::from_utf8(&b[start..start + hlen]).ok()?;
    let descr = header.split("'descr':").nth(1)?.trim_start().strip_prefix('\'')?.split('\'').next()?;
    let chars: usize = descr.strip_prefix("<U")?.parse().ok()?;
    let shape = header.split("'shape':").nth(1)?.trim_start().strip_prefix('(')?.split(')').next()?.replace(' ', "");
    (chars <= 1024 && (shape.is_empty() || shape == "1,") && !header.contains("'fortran_order': True")).then_some(chars)
}

/// The dtype, shape and data offset of a .npy entry from its first bytes (magic and header).
fn parse_header(b: &[u8]) -> std::result::Result<(Dtype, Vec<usize>, usize), String> {
    if b.len() < 10 || &b[..6] != b"\x93NUMPY" {
        return Err("not a .npy array".into());
    }
    let (hlen, start) = match b[6] {
        1 => (u16::from_le_bytes([b[8], b[9]]) as usize, 10),
        2 | 3 => {
            if b.len() < 12 {
                return Err("truncated .npy header".into());
            }
            (u32::from_le_bytes([b[8], b[9], b[10], b[11]]) as usize, 12)
        }
        v => return Err(format!("unsupported .npy version {v}")),
    };
    let header = std::str::from_utf8(b.get(start..start + hlen).ok_or("truncated .npy header")?).map_err(|_| "bad .npy header")?;
    let field = |name: &str| -> Option<&str> {
        let i = header.find(&format!("'{name}'"))?;
        Some(header[i + name.len() + 2..].trim_start().trim_start_matches(':').trim_start())
    };
    let descr = field("descr").and_then(|s| s.strip_prefix('\'')).and_then(|s| s.split('\'').next()).ok_or("no dtype in .npy header")?;
    let dtype = Dtype::parse(descr).ok_or_else(|| match descr {
        "|O" => "an array of Python objects (pickled; never unpickled)".to_string(),
        d if d.contains('U') || d.contains('S') => format!("a string array ({d:?})"),
        d => format!("unsupported dtype {d:?} (expected little-endian float, int, uint or bool)"),
    })?;
    if field("fortran_order").is_some_and(|s| s.starts_with("True")) {
        return Err("Fortran-order arrays are not supported".into());
    }
    let shape_s = field("shape").and_then(|s| s.strip_prefix('(')).and_then(|s| s.split(')').next()).ok_or("no shape in .npy header")?;
    let shape: Vec<usize> = shape_s
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>().map_err(|_| format!("bad shape {shape_s:?}")))
        .collect::<std::result::Result<_, _>>()?;
    Ok((dtype, shape, start + hlen))
}

/// One `.npy` file (the subject layout's depth, normal and mask maps).
pub fn read_npy(path: &Path) -> Result<Array> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| Error::file(&file, e))?;
    let (dtype, shape, start) = parse_header(&bytes).map_err(|why| Error::file(&file, why))?;
    let want = shape.iter().try_fold(dtype.size() as u64, |a, &d| a.checked_mul(d as u64)).ok_or_else(|| Error::file(&file, format!("shape {shape:?} overflows")))?;
    if want > max_array_bytes() {
        return Err(Error::file(&file, format!("declares {want} bytes, beyond the limit (PERSONA_MAX_ARRAY_BYTES)")));
    }
    let data = bytes.get(start..start + want as usize).ok_or_else(|| Error::file(&file, format!("truncated: shape {shape:?} {} needs {want} bytes", dtype.name())))?;
    Ok(Array { dtype, shape, data: data.to_vec() })
}

/// Writes one `.npy` file atomically.
pub fn write_npy(path: &Path, a: &Array) -> Result<()> {
    super::write_atomic(path, |f| f.write_all(&a.to_npy()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn peak_rss() -> u64 {
        let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
        s.lines().find_map(|l| l.strip_prefix("VmHWM:")).and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok()).unwrap_or(0) << 10
    }

    #[test]
    fn large_arrays_are_read_when_asked_and_unused_ones_never() {
        let dir = std::env::temp_dir().join(format!("persona-npz-defer-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // A used array over the deferral size reads back exactly.
        let n = (DEFER_BYTES as usize / 4) + 1000;
        let big: Vec<f32> = (0..n).map(|i| (i % 977) as f32 * 0.5).collect();
        let mut z = Npz::new("big");
        z.insert("big", Array::from_f32(&[n], &big));
        z.insert("small", Array::from_f32(&[2], &[1.0, 2.0]));
        let p = dir.join("big.npz");
        z.write(&p).unwrap();
        let r = Npz::read(&p).unwrap();
        assert!(r.arrays.contains_key("small") && !r.arrays.contains_key("big") && r.has("big"));
        assert!(r.get("big", &[Dim::Exactly(n + 1)]).is_err(), "a wrong shape is refused before reading");
        assert_eq!(r.f32s("big", &[Dim::Exactly(n)]).unwrap(), big);
        // An unused 256 MiB entry that deflates to about 256 KB: reading the file costs no memory.
        let header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({},), }}", 1u64 << 26);
        let pad = (64 - (10 + header.len() + 1) % 64) % 64;
        let header = format!("{header}{}\n", " ".repeat(pad));
        let p = dir.join("bomb.npz");
        {
            let mut zip = zip::ZipWriter::new(std::fs::File::create(&p).unwrap());
            let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated).large_file(true);
            zip.start_file("small.npy", opts).unwrap();
            zip.write_all(&Array::from_f32(&[2], &[1.0, 2.0]).to_npy()).unwrap();
            zip.start_file("unused.npy", opts).unwrap();
            zip.write_all(b"\x93NUMPY\x01\x00").unwrap();
            zip.write_all(&(header.len() as u16).to_le_bytes()).unwrap();
            zip.write_all(header.as_bytes()).unwrap();
            let chunk = vec![0u8; 1 << 22];
            for _ in 0..64 {
                zip.write_all(&chunk).unwrap();
            }
            zip.finish().unwrap();
        }
        let before = peak_rss();
        let r = Npz::read(&p).unwrap();
        assert_eq!(r.f32s("small", &[Dim::Exactly(2)]).unwrap(), [1.0, 2.0]);
        assert!(r.has("unused"));
        let grew = peak_rss().saturating_sub(before);
        assert!(grew < 64 << 20, "reading grew the peak RSS by {} MiB", grew >> 20);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
