//! Gives each board binary its own memory layout and the linker scripts, for bare-metal
//! targets only (host builds and tests need neither). Board features are additive: every
//! binary finds `memory.x` in its own directory under OUT_DIR, passed to its link alone.

use std::env;
use std::fs;
use std::path::PathBuf;

/// (binary, its feature, its memory layout).
const BOARDS: [(&str, &str, &str); 2] = [
    ("qemu-closed-loop", "CARGO_FEATURE_QEMU", "memory/netduinoplus2.x"),
    ("stm32f405-servo", "CARGO_FEATURE_STM32F405", "memory/stm32f405.x"),
];

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=memory");
    if env::var("CARGO_CFG_TARGET_OS").as_deref() != Ok("none") {
        return;
    }
    let out = PathBuf::from(env::var_os("OUT_DIR").unwrap_or_default());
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
        println!("cargo:rustc-link-arg-bin={bin}=-L{}", dir.display());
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
