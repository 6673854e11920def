//! What every target shares: the readers take paths (their checks include the file's own
//! size), so each input is written to a file in a private folder (memory-backed where there is
//! one) and read back through the public reader. A reader may refuse an input; it may not
//! panic, hang or allocate beyond `PERSONA_MAX_ARRAY_BYTES` (ci/fuzz.sh sets it, and libFuzzer's
//! -malloc_limit_mb turns a larger allocation into a crash).
use std::path::PathBuf;
use std::sync::OnceLock;

/// The file an input is written to (one per process and extension).
pub fn file(ext: &str, data: &[u8]) -> PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    let dir = DIR.get_or_init(|| {
        let base = if std::path::Path::new("/dev/shm").is_dir() { PathBuf::from("/dev/shm") } else { std::env::temp_dir() };
        let d = base.join(format!("persona-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("fuzz folder");
        d
    });
    let p = dir.join(format!("input.{ext}"));
    std::fs::write(&p, data).expect("fuzz input");
    p
}
