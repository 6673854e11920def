//! The npz/npy reader: any bytes are read or refused with an error, never a panic.
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Ok(z) = persona_engine::io::npz::Npz::read(&common::file("npz", data)) {
        // Every typed accessor on every entry, as the loaders call them.
        for key in z.arrays.keys().cloned().collect::<Vec<_>>() {
            let _ = z.f64s(&key, &[persona_engine::io::npz::Dim::Any]);
            let _ = z.scalar_f64(&key);
            let _ = z.scalar_i64(&key);
        }
    }
    let _ = persona_engine::io::npz::read_npy(&common::file("npy", data));
});
