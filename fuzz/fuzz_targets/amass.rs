//! An AMASS-style motion npz.
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = persona_engine::animation::files::read_amass(&common::file("npz", data));
});
