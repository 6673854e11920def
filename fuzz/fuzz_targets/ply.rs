//! A 3D Gaussian Splatting PLY file.
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = persona_engine::io::ply::read(&common::file("ply", data));
});
