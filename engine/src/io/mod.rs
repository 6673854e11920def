//! File formats: NumPy `.npy`/`.npz`, 3DGS PLY, PNG and OpenEXR images. Every writer goes through a
//! temporary file and a rename, so a failed run never leaves a partial file behind; a command's
//! several outputs are one commit (`Outputs`).
pub mod image;
pub mod npz;
pub mod outputs;
pub mod ply;
pub mod safetensors;
pub mod scene;

use crate::Result;
pub use outputs::Outputs;
use std::path::Path;

/// Refuses a folder where a file is read (opening one succeeds on Linux and its reads then fail
/// with a bare "i/o error" or "format could not be determined").
pub fn expect_file(path: &Path) -> Result<()> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => Err(crate::Error::file(path.display().to_string(), "is a directory; expected a file")),
        _ => Ok(()),
    }
}

/// Writes one file atomically (see `Outputs`: a temporary beside it, then a rename; symlinks
/// followed, devices and FIFOs written through, the old file's mode kept).
pub fn write_atomic(path: &Path, write: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>) -> Result<()> {
    let mut out = Outputs::new();
    out.file(path)?;
    out.write(path, write)?;
    out.commit()
}
