//! The library code builds without `std`: `cargo rustc` compiles just the rlib with the `std`
//! feature off, so any use of `std` (a float method from libm such as `tanh`, `HashMap`, `println!`)
//! fails this test. (The cdylib/staticlib need a panic handler and allocator, which the `std`
//! feature supplies on hosted targets; a bare-metal user links the rlib and brings their own.)
use std::process::Command;

#[test]
fn library_builds_without_std() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let target_dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("policy-no-std");
    let out = Command::new(cargo)
        .args(["rustc", "--offline", "-p", "policy", "--lib", "--no-default-features", "--crate-type", "rlib"])
        .arg("--target-dir")
        .arg(&target_dir)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo runs");
    assert!(out.status.success(), "no_std build failed:\n{}", String::from_utf8_lossy(&out.stderr));
}
