//! The safetensors reader (avatar files and training states).
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = persona_engine::io::safetensors::SafeTensors::read(&common::file("safetensors", data));
});
