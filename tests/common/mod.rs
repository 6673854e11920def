//! Helpers shared by the integration tests: a validated device, fixtures, a seeded RNG.
use persona_engine::{Device, DeviceOptions};
use std::path::PathBuf;

/// A device with the Khronos validation layer on. Tests end with `assert_clean`.
pub fn device() -> Device {
    Device::new(&DeviceOptions { device: None, validation: true }).expect("open a Vulkan device with validation")
}

/// Fails the test on any validation warning or error seen so far.
pub fn assert_clean(dev: &Device) {
    let m = dev.validation_messages();
    assert!(m.is_empty(), "{} validation messages:\n{}", m.len(), m.join("\n"));
}

/// `../shared/fixtures/<rel>` from the repository root, or None (with a note) outside CI when
/// absent. Under CI (`CI=true`) a missing fixture fails the test.
pub fn fixture(rel: &str) -> Option<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures");
    let p = root.join(rel);
    if p.exists() {
        return Some(p);
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("fixture {} is missing (CI=true requires ../shared/fixtures)", p.display());
    }
    eprintln!("note: skipping, fixture {} not found (a clone without ../shared)", p.display());
    None
}

/// A small deterministic RNG (xorshift64*), so tests need no extra crates.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }
    /// Uniform in [0, 1).
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.f64()
    }
}

/// Largest absolute difference, with NaN counting as infinite.
pub fn max_abs_diff(a: &[f32], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| { let d = (*x as f64 - y).abs(); if d.is_nan() { f64::INFINITY } else { d } }).fold(0.0, f64::max)
}
