//! `host-sim`: run the paper's simulations and more; see `host-sim --help`.

use clap::{Parser, Subcommand};
use host_sim::scenario::{self, PAPER_SET};
use host_sim::{model, runner, stability};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "host-sim",
    version,
    about = "Closed-loop simulation of the adaptive task-space controller with sub-task (3R arm)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the paper's Section V set (and the variants) and write CSV, metrics and figures.
    Paper {
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Run one scenario: a built-in name or a TOML file.
    Run {
        /// Built-in name (see `host-sim list`) or path to a .toml file.
        scenario: String,
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Skip the figures (CSV and metrics only).
        #[arg(long)]
        no_figures: bool,
    },
    /// List the built-in scenarios.
    List,
    /// Print a scenario as complete TOML (a starting point for your own file).
    Show {
        /// Built-in name or path.
        scenario: String,
    },
    /// Find the slowest stable zero-order-hold rate by experiment and compare it with the
    /// prediction of controller_core::stability.
    Stability {
        /// Scenario whose sampled-data version is searched.
        #[arg(long, default_value = "paper-set2")]
        scenario: String,
        /// Lower end of the search (must be unstable), Hz.
        #[arg(long, default_value_t = 500.0)]
        lo: f64,
        /// Upper end of the search (must be stable), Hz.
        #[arg(long, default_value_t = 4000.0)]
        hi: f64,
        /// Resolution of the search, Hz.
        #[arg(long, default_value_t = 1.0)]
        tol: f64,
        /// Output folder for stability.json.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Print M, C(θ,θ̇)θ̇, G, x and J at one state as JSON.
    Model {
        /// Arm parameter file (TOML): l, g, [fd], and m, lc, I or beta, p, a.
        #[arg(long)]
        params: String,
        /// Joint angles θ, rad: a,b,c.
        #[arg(long, allow_hyphen_values = true)]
        q: String,
        /// Joint velocities θ̇, rad/s: d,e,f.
        #[arg(long, allow_hyphen_values = true, default_value = "0,0,0")]
        qd: String,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match dispatch(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn dispatch(command: Command) -> Result<(), String> {
    match command {
        Command::Paper { out } => paper(&out),
        Command::Run {
            scenario,
            out,
            no_figures,
        } => {
            let s = scenario::load(&scenario).map_err(|e| e.to_string())?;
            if let Some(w) = stability::warning(&s) {
                eprintln!("{w}");
            }
            let w = runner::run_and_write(&s, &out, !no_figures)?;
            println!("{}", w.metrics.line());
            println!(
                "wrote {}/{}.csv, {}_metrics.json and {} figures",
                out.display(),
                s.name,
                s.name,
                w.figures.len()
            );
            Ok(())
        }
        Command::Stability {
            scenario,
            lo,
            hi,
            tol,
            out,
        } => stability_cmd(&scenario, lo, hi, tol, &out),
        Command::List => {
            for (name, _) in scenario::BUILTIN {
                let s = scenario::load(name).map_err(|e| e.to_string())?;
                println!("{name:<28} {}", s.description);
            }
            Ok(())
        }
        Command::Show { scenario } => {
            let s = scenario::load(&scenario).map_err(|e| e.to_string())?;
            print!("{}", s.to_toml());
            Ok(())
        }
        Command::Model { params, q, qd } => {
            let p = model::load_params(&params)?;
            let q = model::parse_triple(&q, "--q")?;
            let qd = model::parse_triple(&qd, "--qd")?;
            let v = model::model_json(&p, q, qd)?;
            println!("{}", serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?);
            Ok(())
        }
    }
}

fn paper(out: &std::path::Path) -> Result<(), String> {
    let mut all = Vec::new();
    for name in PAPER_SET {
        let s = scenario::load(name).map_err(|e| e.to_string())?;
        let w = runner::run_and_write(&s, out, true)?;
        println!("{}", w.metrics.line());
        all.push(w.metrics);
    }
    let path = out.join("paper_metrics.json");
    let text = serde_json::to_string_pretty(&all).map_err(|e| e.to_string())?;
    std::fs::write(&path, text + "\n").map_err(|e| format!("{}: {e}", path.display()))?;
    println!(
        "wrote {} and the per-run CSV, metrics and figures",
        path.display()
    );
    Ok(())
}

fn stability_cmd(name: &str, lo: f64, hi: f64, tol: f64, out: &std::path::Path) -> Result<(), String> {
    use controller_core::stability::JointRange;
    let base = scenario::load(name).map_err(|e| e.to_string())?;
    // The continuous-time run tells which part of the joint space the trajectory visits.
    let mut continuous = base.clone();
    continuous.simulation = scenario::SimulationSpec::Continuous {
        rtol: 1e-9,
        atol: 1e-10,
    };
    continuous.noise = None;
    let reference = host_sim::sim::run(&continuous, Default::default())?;
    let visited = stability::visited_range(&reference.samples);
    let (probes, measured) = stability::boundary(&base, lo, hi, tol)?;
    println!(
        "{:>10}  {:>8}  {:>16}  {:>12}  outcome",
        "rate [Hz]", "stable", "max|e|[10,T] [m]", "peak|τ| [N·m]"
    );
    for p in &probes {
        let outcome = match &p.outcome {
            host_sim::sim::Outcome::Completed => "completed".to_string(),
            host_sim::sim::Outcome::Failed { t, reason } => format!("stopped at {t:.2} s: {reason}"),
        };
        println!(
            "{:>10.1}  {:>8}  {:>16.3e}  {:>12.1}  {outcome}",
            p.rate_hz, p.stable, p.max_e_after_10s_m, p.peak_tau_nm
        );
    }
    let (lambda_path, at) = stability::min_eigenvalue_along(&base, &reference.samples)?;
    let point = JointRange {
        theta2: [at[0], at[0]],
        theta3: [at[1], at[1]],
    };
    let along = stability::predict(&base, measured, &point)?;
    let on_path = stability::predict(&base, measured, &visited)?;
    let full = stability::predict(&base, measured, &JointRange::full())?;
    println!(
        "measured: slowest stable rate {measured:.1} Hz (T_s = {:.4} ms), resolution {tol} Hz",
        1e3 / measured
    );
    println!(
        "predicted (controller_core::stability, no delay, margin 1) at the path's smallest λ_min(M) = {:.5} \
         kg·m² (θ2 = {:.3}, θ3 = {:.3} rad): slowest stable rate {:.1} Hz",
        lambda_path,
        at[0],
        at[1],
        1.0 / along.max_stable_period
    );
    println!(
        "predicted over the bounding box of the visited θ2 ∈ [{:.3}, {:.3}], \
         θ3 ∈ [{:.3}, {:.3}] rad: λ_min(M) = {:.5} kg·m², slowest stable rate {:.1} Hz",
        visited.theta2[0],
        visited.theta2[1],
        visited.theta3[0],
        visited.theta3[1],
        on_path.min_inertia_eigenvalue,
        1.0 / on_path.max_stable_period
    );
    println!(
        "predicted over the whole joint space: λ_min(M) = {:.5} kg·m², slowest stable rate {:.1} Hz",
        full.min_inertia_eigenvalue,
        1.0 / full.max_stable_period
    );
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let json = serde_json::json!({
        "scenario": base.name,
        "criterion": format!("completed and max |e| over [10 s, end] < {} m", stability::STABLE_ERROR_M),
        "measured_slowest_stable_rate_hz": measured,
        "resolution_hz": tol,
        "predicted_along_path": {
            "theta2": at[0], "theta3": at[1],
            "lambda_min": along.min_inertia_eigenvalue,
            "slowest_stable_rate_hz": 1.0 / along.max_stable_period,
        },
        "predicted_bounding_box": {
            "theta2": visited.theta2, "theta3": visited.theta3,
            "lambda_min": on_path.min_inertia_eigenvalue,
            "slowest_stable_rate_hz": 1.0 / on_path.max_stable_period,
        },
        "predicted_full_joint_space": {
            "lambda_min": full.min_inertia_eigenvalue,
            "slowest_stable_rate_hz": 1.0 / full.max_stable_period,
        },
        "probes": probes,
    });
    let path = out.join("stability.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&json).map_err(|e| e.to_string())? + "\n",
    )
    .map_err(|e| format!("{}: {e}", path.display()))?;
    println!("wrote {}", path.display());
    Ok(())
}
