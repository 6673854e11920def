//! What the CLI tests share: the `persona` command as built, a fresh folder per test, and a
//! run that must succeed cleanly.
#![allow(dead_code)] // each test file uses its own part
use std::path::PathBuf;
use std::process::Command;

pub fn persona() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_persona"));
    // Validation on, synchronisation validation too when the run asks for it (CI's second pass).
    c.env("PERSONA_VALIDATION", std::env::var("PERSONA_VALIDATION").ok().filter(|v| v == "sync").unwrap_or_else(|| "1".into()));
    c
}

/// An empty folder named `name` in Cargo's scratch folder for integration tests (inside the
/// target folder, emptied by the next run of the same test: nothing piles up in /tmp).
pub fn dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("cli-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `persona args`, which must succeed without a validation message; its stdout.
pub fn run_ok(args: &[&str]) -> String {
    let out = persona().args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{args:?}: {stderr}");
    assert!(!stderr.contains("validation"), "validation messages: {stderr}");
    String::from_utf8_lossy(&out.stdout).into_owned()
}
