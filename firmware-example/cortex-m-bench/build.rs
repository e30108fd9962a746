//! Memory map and linker scripts, for bare-metal builds only (host builds link nothing here).

use std::{env, fs, path::PathBuf};

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=memory");
    if env::var("CARGO_CFG_TARGET_OS").as_deref() != Ok("none") {
        return;
    }
    let layout = if env::var_os("CARGO_FEATURE_STM32F405").is_some() {
        "memory/stm32f405.x"
    } else {
        "memory/mps2.x"
    };
    let out = PathBuf::from(env::var_os("OUT_DIR").unwrap_or_default());
    if let Err(e) = fs::copy(layout, out.join("memory.x")) {
        eprintln!("cannot copy {layout} to OUT_DIR: {e}");
        std::process::exit(1);
    }
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rustc-link-arg-bins=-Tlink.x");
    println!("cargo:rustc-link-arg-bins=--nmagic");
}
