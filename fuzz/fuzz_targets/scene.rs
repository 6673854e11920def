//! A scene npz in the fixture schema (what `persona splat` reads).
#![no_main]
#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = persona_engine::io::scene::SceneFile::read(&common::file("npz", data));
});
