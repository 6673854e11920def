//! safetensors files: an 8-byte little-endian header length, a JSON header naming each tensor's
//! dtype, shape and byte range (plus string metadata under `__metadata__`), then the data.
//! Read with checks that name the file and the tensor; written atomically.
use crate::{Error, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// f32 tensors and string metadata.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SafeTensors {
    pub tensors: BTreeMap<String, (Vec<usize>, Vec<f32>)>,
    pub metadata: BTreeMap<String, String>,
}

impl SafeTensors {
    pub fn insert(&mut self, name: &str, shape: &[usize], data: Vec<f32>) {
        assert_eq!(shape.iter().product::<usize>(), data.len(), "{name}");
        self.tensors.insert(name.into(), (shape.to_vec(), data));
    }

    pub fn write(&self, path: &Path) -> Result<()> {
        let mut header = serde_json::Map::new();
        let mut offset = 0usize;
        for (name, (shape, data)) in &self.tensors {
            let end = offset + data.len() * 4;
            header.insert(name.clone(), serde_json::json!({ "dtype": "F32", "shape": shape, "data_offsets": [offset, end] }));
            offset = end;
        }
        header.insert("__metadata__".into(), serde_json::json!(self.metadata));
        let mut text = serde_json::Value::Object(header).to_string();
        while text.len() % 8 != 0 {
            text.push(' ');
        }
        super::write_atomic(path, |f| {
            use std::io::Write;
            let mut w = std::io::BufWriter::new(f);
            w.write_all(&(text.len() as u64).to_le_bytes())?;
            w.write_all(text.as_bytes())?;
            for (_, data) in self.tensors.values() {
                w.write_all(bytemuck::cast_slice(data))?;
            }
            w.flush()
        })
    }

    pub fn read(path: &Path) -> Result<SafeTensors> {
        let file = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| Error::file(&file, e))?;
        let bad = |msg: String| Error::file(&file, format!("not a safetensors file: {msg}"));
        if bytes.len() < 8 {
            return Err(bad("shorter than its header length".into()));
        }
        let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        let body = bytes.get(8..8usize.saturating_add(n)).ok_or_else(|| bad(format!("header of {n} bytes is past the end")))?;
        let header: serde_json::Value = serde_json::from_slice(body).map_err(|e| bad(format!("header is not JSON: {e}")))?;
        let obj = header.as_object().ok_or_else(|| bad("header is not an object".into()))?;
        let data = &bytes[8 + n..];
        let mut out = SafeTensors::default();
        for (name, v) in obj {
            if name == "__metadata__" {
                for (k, val) in v.as_object().into_iter().flatten() {
                    // The format's metadata are strings; another JSON value keeps its text, so an
                    // error about it shows what the file holds (a version 2, not "").
                    out.metadata.insert(k.clone(), val.as_str().map_or_else(|| val.to_string(), str::to_string));
                }
                continue;
            }
            let dtype = v.get("dtype").and_then(|d| d.as_str()).unwrap_or("?");
            if dtype != "F32" {
                return Err(Error::input(&file, name, format!("expected dtype F32, found {dtype}")));
            }
            // Every entry a non-negative integer (one that is not would otherwise vanish from the
            // shape), and the element count overflow-checked (a wrapping product could match an
            // empty byte range).
            let ints = |key: &str| -> Result<Vec<usize>> {
                let list = v.get(key).and_then(|s| s.as_array()).ok_or_else(|| Error::input(&file, name, format!("{key}: expected a list of integers")))?;
                list.iter().map(|x| x.as_u64().and_then(|x| usize::try_from(x).ok()).ok_or_else(|| Error::input(&file, name, format!("{key}: expected non-negative integers, found {x}")))).collect()
            };
            let (shape, offs) = (ints("shape")?, ints("data_offsets")?);
            let bytes_needed = shape.iter().try_fold(4usize, |a, &d| a.checked_mul(d)).ok_or_else(|| Error::input(&file, name, format!("shape {shape:?} overflows")))?;
            if offs.len() != 2 || offs[1] < offs[0] || offs[1] > data.len() || offs[1] - offs[0] != bytes_needed {
                return Err(Error::input(&file, name, format!("byte range {offs:?} does not hold shape {shape:?} of F32 in {} data bytes", data.len())));
            }
            out.tensors.insert(name.clone(), (shape, bytemuck::pod_collect_to_vec(&data[offs[0]..offs[1]])));
        }
        Ok(out)
    }

    /// The tensor `name` with exactly `shape`.
    pub fn get(&self, file: &str, name: &str, shape: &[usize]) -> Result<&[f32]> {
        let (s, d) = self.tensors.get(name).ok_or_else(|| Error::input(file, name, "missing tensor"))?;
        if s != shape {
            return Err(Error::input(file, name, format!("expected shape {shape:?}, found {s:?}")));
        }
        Ok(d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file_with(header: &str, data: &[u8]) -> std::path::PathBuf {
        let p = std::env::temp_dir().join(format!("persona-st-{}-{}.safetensors", std::process::id(), header.len()));
        let mut h = header.as_bytes().to_vec();
        while h.len() % 8 != 0 {
            h.push(b' ');
        }
        let mut bytes = (h.len() as u64).to_le_bytes().to_vec();
        bytes.extend(h);
        bytes.extend(data);
        std::fs::write(&p, bytes).unwrap();
        p
    }

    #[test]
    fn shapes_that_wrap_or_are_not_integers_are_refused() {
        // 2^62 x 4 elements x 4 bytes wraps to 0 in 64 bits: it must not pass as an empty tensor.
        let p = file_with(r#"{"x":{"dtype":"F32","shape":[4611686018427387904,4],"data_offsets":[0,0]}}"#, &[]);
        let e = SafeTensors::read(&p).unwrap_err().to_string();
        let _ = std::fs::remove_file(&p);
        assert!(e.contains("x: shape") && e.contains("overflows"), "{e}");
        let p = file_with(r#"{"x":{"dtype":"F32","shape":[-1,2],"data_offsets":[0,8]}}"#, &[0; 8]);
        let e = SafeTensors::read(&p).unwrap_err().to_string();
        let _ = std::fs::remove_file(&p);
        assert!(e.contains("shape: expected non-negative integers"), "{e}");
        let p = file_with(r#"{"x":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}}"#, &[0; 8]);
        assert_eq!(SafeTensors::read(&p).unwrap().get("f", "x", &[2]).unwrap(), [0.0, 0.0]);
        let _ = std::fs::remove_file(p);
    }
}
