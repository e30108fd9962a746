//! Gives each board binary its own memory layout and the linker scripts, for bare-metal
//! targets only (host builds and tests need neither). Board features are additive: every
//! binary finds `memory.x` in its own directory under OUT_DIR, passed to its link alone.

use std::env;
use std::fs;
use std::path::PathBuf;

#[path = "build_arm.rs"]
mod build_arm;

/// (binary, its feature, its memory layout).
const BOARDS: [(&str, &str, &str); 2] = [
    ("qemu-closed-loop", "CARGO_FEATURE_QEMU", "memory/netduinoplus2.x"),
    ("stm32f405-servo", "CARGO_FEATURE_STM32F405", "memory/stm32f405.x"),
];

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=build_arm.rs");
    println!("cargo:rerun-if-changed=memory");
    let out = PathBuf::from(env::var_os("OUT_DIR").unwrap_or_default());
    arm_config(&out);
    if env::var("CARGO_CFG_TARGET_OS").as_deref() != Ok("none") {
        return;
    }
    let mut any = false;
    for (bin, feature, layout) in BOARDS {
        if env::var_os(feature).is_none() {
            continue;
        }
        let dir = out.join(bin);
        if let Err(e) = fs::create_dir_all(&dir).and_then(|_| fs::copy(layout, dir.join("memory.x"))) {
            eprintln!("cannot copy {layout} to {}: {e}", dir.display());
            std::process::exit(1);
        }
        // Two arguments, `-L` then the directory: flip-link only reads that form.
        println!("cargo:rustc-link-arg-bin={bin}=-L");
        println!("cargo:rustc-link-arg-bin={bin}={}", dir.display());
        any = true;
    }
    if any {
        // Only the board binaries are linked with cortex-m-rt's and defmt's scripts, so the
        // flags touch no other crate (the knurling template puts them in rustflags instead).
        println!("cargo:rustc-link-arg-bins=-Tlink.x");
        println!("cargo:rustc-link-arg-bins=-Tdefmt.x");
        println!("cargo:rustc-link-arg-bins=--nmagic");
    }
}

/// `arm.toml` (or the file FIRMWARE_ARM_CONFIG names) → OUT_DIR/arm.rs, for `board::ARM`.
fn arm_config(out: &std::path::Path) {
    println!("cargo:rerun-if-env-changed=FIRMWARE_ARM_CONFIG");
    let path = env::var("FIRMWARE_ARM_CONFIG").unwrap_or_else(|_| "arm.toml".into());
    println!("cargo:rerun-if-changed={path}");
    let rust = fs::read_to_string(&path)
        .map_err(|e| e.to_string())
        .and_then(|text| build_arm::arm_rust(&text));
    match rust.and_then(|r| fs::write(out.join("arm.rs"), r).map_err(|e| e.to_string())) {
        Ok(()) => {}
        Err(e) => {
            eprintln!("the arm configuration {path}: {e}");
            std::process::exit(1);
        }
    }
}
