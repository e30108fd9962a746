//! `cargo xtask test`: every check of the project, in order, stopping at the first failure.

use crate::setup::{cargo, ensure_thumb_target, run as sh};

pub fn run_all() -> Result<(), String> {
    ensure_thumb_target()?;
    sh(cargo().args(["fmt", "--all", "--", "--check"]))?;
    sh(cargo().args(["clippy", "--workspace", "--all-targets", "--", "-D", "warnings"]))?;
    sh(cargo().args([
        "clippy",
        "-p",
        "controller-core",
        "--target",
        "thumbv7em-none-eabihf",
        "--release",
        "--",
        "-D",
        "warnings",
    ]))?;
    // The API docs build without a warning (a broken link, or a W[τ] read as one, fails).
    sh(cargo()
        .args(["doc", "--workspace", "--no-deps"])
        .env("RUSTDOCFLAGS", "-D warnings"))?;
    // The core must build for the MCU in release, with and without defmt.
    for features in [&[][..], &["--features", "defmt"][..]] {
        let mut build = cargo();
        build.args([
            "build",
            "-p",
            "controller-core",
            "--target",
            "thumbv7em-none-eabihf",
            "--release",
        ]);
        sh(build.args(features))?;
    }
    // Unit, integration, property, fuzz and soak tests, and the doc tests (the README's
    // example included, through the `tests` crate).
    // Property tests draw random states; CI draws the same ones every time (a fixed seed,
    // unless PROPTEST_RNG_SEED is already set), so a red run can be reproduced exactly.
    // Locally, `cargo test` keeps exploring new states on every run.
    let mut test = cargo();
    test.args(["test", "--workspace", "--profile", "ci"]);
    if std::env::var_os("PROPTEST_RNG_SEED").is_none() {
        test.env("PROPTEST_RNG_SEED", "20261213");
    }
    // The HIL fault tests record what they measure there; start from nothing so that a
    // stale file cannot pass for a fresh measurement.
    let _ = std::fs::remove_dir_all(crate::setup::target_dir().join("tmp").join("hil_faults"));
    let _ = std::fs::remove_dir_all(crate::generated::faults_dir());
    sh(&mut test)?;
    crate::qemu::check_in_test()?;
    crate::bench::check_in_test()?;
    // The generated sections: the runs above produced the bench, QEMU and HIL numbers; the
    // host-sim commands the checked sections quote run once here.
    use crate::generated::{self, Source};
    for source in generated::sources_in_use()? {
        if matches!(
            source,
            Source::Paper | Source::Stability | Source::Sweep | Source::Robustness
        ) {
            source.produce()?;
        }
    }
    let inputs = generated::Inputs::load();
    no_false_alarms_in_the_sweep(&inputs)?;
    generated::check(&inputs)?;
    Ok(())
}

/// The supervised Monte-Carlo sweep (`host-sim sweep --supervisor`, 100 runs with
/// ±20 % parameter errors) raises no event (every event is a false alarm: no fault is injected).
fn no_false_alarms_in_the_sweep(inputs: &crate::generated::Inputs) -> Result<(), String> {
    let Some(sweep) = &inputs.sweep else {
        return Ok(());
    };
    let supervisor = sweep
        .get("supervisor")
        .ok_or("sweep_summary.json has no `supervisor` (run `host-sim sweep --supervisor`)")?;
    let alarms = supervisor.get("false_alarms").and_then(serde_json::Value::as_u64);
    if alarms == Some(0) {
        eprintln!("xtask test: the supervised sweep raised no false alarm");
        Ok(())
    } else {
        Err(format!(
            "the supervised sweep raised false alarms: {}",
            supervisor
                .get("events_by_kind")
                .map_or(String::new(), |v| v.to_string())
        ))
    }
}

pub fn run(args: &[String]) -> Result<(), String> {
    if let Some(a) = args.first() {
        return Err(format!("`cargo xtask test` takes no arguments (got `{a}`)"));
    }
    run_all()?;
    println!("xtask test: all checks passed");
    Ok(())
}
