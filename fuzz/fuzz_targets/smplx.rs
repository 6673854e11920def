//! A body model in the SMPL-X npz layout.
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = persona_engine::body::smplx::BodyModel::read(&common::file("npz", data));
});
