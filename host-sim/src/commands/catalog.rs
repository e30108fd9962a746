//! `host-sim list` and `host-sim show`: the built-in scenarios, and one as complete TOML.

use crate::scenario;

/// Prints every built-in scenario's name and description.
pub fn list() -> Result<(), String> {
    for (name, _) in scenario::BUILTIN {
        let s = scenario::load(name).map_err(|e| e.to_string())?;
        println!("{name:<28} {}", s.description);
    }
    Ok(())
}

/// Prints `name_or_path` as complete TOML (its `base` resolved).
pub fn show(name_or_path: &str) -> Result<(), String> {
    let s = scenario::load(name_or_path).map_err(|e| e.to_string())?;
    print!("{}", s.to_toml());
    Ok(())
}
