//! A PERSONA frame (`smplx_params/{i}.json`).
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = persona_engine::animation::files::read_persona_frame(&common::file("json", data));
});
