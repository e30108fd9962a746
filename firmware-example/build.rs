//! Picks the memory layout of the selected board and the linker scripts, for bare-metal
//! targets only (host builds and tests need neither).

use std::env;
use std::fs;
use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=memory");
    if env::var("CARGO_CFG_TARGET_OS").as_deref() != Ok("none") {
        return;
    }
    let qemu = env::var_os("CARGO_FEATURE_QEMU").is_some();
    let stm32 = env::var_os("CARGO_FEATURE_STM32F405").is_some();
    let layout = match (qemu, stm32) {
        (true, true) => {
            eprintln!("features `qemu` and `stm32f405` select different memory layouts: enable one");
            std::process::exit(1);
        }
        (true, false) => "memory/mps2-an386.x",
        (false, true) => "memory/stm32f405.x",
        // A library-only build (no board binary): nothing to link.
        (false, false) => return,
    };
    let out = PathBuf::from(env::var_os("OUT_DIR").unwrap_or_default());
    if let Err(e) = fs::copy(layout, out.join("memory.x")) {
        eprintln!("cannot copy {layout} to OUT_DIR: {e}");
        std::process::exit(1);
    }
    println!("cargo:rustc-link-search={}", out.display());
    // Only the board binaries are linked with cortex-m-rt's and defmt's scripts, so the
    // flags touch no other crate (the knurling template puts them in rustflags instead).
    println!("cargo:rustc-link-arg-bins=-Tlink.x");
    println!("cargo:rustc-link-arg-bins=-Tdefmt.x");
    println!("cargo:rustc-link-arg-bins=--nmagic");
}
