//! Set-up a fresh machine needs: the thumbv7em target, QEMU, defmt-print.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The workspace root (xtask lives one level below it).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Cargo's target directory: `CARGO_TARGET_DIR` if set (relative to the workspace root),
/// otherwise what `cargo metadata` says (which also honours `build.target-dir` in a config
/// file), otherwise `<root>/target`. Every path under `target/` in the xtask comes from here.
pub fn target_dir() -> PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        if let Some(d) = std::env::var_os("CARGO_TARGET_DIR").map(PathBuf::from) {
            return if d.is_absolute() { d } else { root().join(d) };
        }
        let metadata = cargo()
            .args(["metadata", "--format-version", "1", "--no-deps"])
            .current_dir(root())
            .output()
            .ok()
            .filter(|o| o.status.success())
            .and_then(|o| serde_json::from_slice::<serde_json::Value>(&o.stdout).ok());
        metadata
            .as_ref()
            .and_then(|m| m.get("target_directory"))
            .and_then(|d| d.as_str())
            .map(PathBuf::from)
            .unwrap_or_else(|| root().join("target"))
    })
    .clone()
}

/// Runs a command in the workspace root, echoing it; an error if it fails.
pub fn run(cmd: &mut Command) -> Result<(), String> {
    cmd.current_dir(root());
    eprintln!("+ {}", describe(cmd));
    let status = cmd
        .status()
        .map_err(|e| format!("cannot start `{}`: {e}", describe(cmd)))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("`{}` failed ({status})", describe(cmd)))
    }
}

/// Runs a command and returns its stdout.
pub fn output(cmd: &mut Command) -> Result<String, String> {
    cmd.current_dir(root());
    eprintln!("+ {}", describe(cmd));
    let out = cmd
        .output()
        .map_err(|e| format!("cannot start `{}`: {e}", describe(cmd)))?;
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    } else {
        Err(format!(
            "`{}` failed ({}):\n{}",
            describe(cmd),
            out.status,
            String::from_utf8_lossy(&out.stderr)
        ))
    }
}

pub fn describe(cmd: &Command) -> String {
    let mut s = cmd.get_program().to_string_lossy().into_owned();
    for a in cmd.get_args() {
        s.push(' ');
        s.push_str(&a.to_string_lossy());
    }
    s
}

pub fn cargo() -> Command {
    Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
}

fn have(program: &str) -> bool {
    Command::new(program)
        .arg("--version")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// `rustup target add thumbv7em-none-eabihf` unless it is installed.
pub fn ensure_thumb_target() -> Result<(), String> {
    let installed =
        output(Command::new("rustup").args(["target", "list", "--installed"])).unwrap_or_default();
    if !installed.lines().any(|l| l.trim() == "thumbv7em-none-eabihf") {
        run(Command::new("rustup").args(["target", "add", "thumbv7em-none-eabihf"]))?;
    }
    ensure_flip_link()
}

/// `cargo install flip-link --locked` unless it is on PATH: `.cargo/config.toml` links
/// every thumbv7em binary through it (stack-overflow protection).
pub fn ensure_flip_link() -> Result<(), String> {
    let found = Command::new("flip-link").arg("--help").output().is_ok();
    if found {
        return Ok(());
    }
    run(cargo().args(["install", "flip-link", "--locked"]))
}

/// `apt-get install -y qemu-system-arm` unless `qemu-system-arm` answers.
pub fn ensure_qemu() -> Result<(), String> {
    if have("qemu-system-arm") {
        return Ok(());
    }
    eprintln!("qemu-system-arm is missing: installing it with apt-get");
    let sudo = if is_root() { None } else { Some("sudo") };
    let apt = |args: &[&str]| {
        let mut c = match sudo {
            Some(s) => {
                let mut c = Command::new(s);
                c.arg("apt-get");
                c
            }
            None => Command::new("apt-get"),
        };
        c.args(args).env("DEBIAN_FRONTEND", "noninteractive");
        run(&mut c)
    };
    apt(&["update", "-q"])?;
    apt(&["install", "-y", "-q", "qemu-system-arm"])?;
    if have("qemu-system-arm") {
        Ok(())
    } else {
        Err("qemu-system-arm still not found after apt-get install".into())
    }
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

/// `cargo install defmt-print --locked` unless it is on PATH.
pub fn ensure_defmt_print() -> Result<(), String> {
    if have("defmt-print") {
        return Ok(());
    }
    run(cargo().args(["install", "defmt-print", "--locked"]))
}

/// The directory holding `llvm-objdump`/`llvm-size`/`llvm-nm` of the active toolchain
/// (`rustup component add llvm-tools` unless they are there).
pub fn ensure_llvm_tools() -> Result<PathBuf, String> {
    let sysroot = output(Command::new("rustc").args(["--print", "sysroot"]))?;
    let host = output(Command::new("rustc").arg("-vV"))?
        .lines()
        .find_map(|l| l.strip_prefix("host: ").map(str::to_string))
        .ok_or("`rustc -vV` printed no host triple")?;
    let dir = Path::new(sysroot.trim())
        .join("lib/rustlib")
        .join(host)
        .join("bin");
    if !dir.join("llvm-objdump").exists() {
        run(Command::new("rustup").args(["component", "add", "llvm-tools"]))?;
    }
    if dir.join("llvm-objdump").exists() {
        Ok(dir)
    } else {
        Err(format!(
            "llvm-objdump not found in {} after installing llvm-tools",
            dir.display()
        ))
    }
}
