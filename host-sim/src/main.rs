//! `host-sim`: run the paper's simulations and more; see `host-sim --help`.

use clap::{Parser, Subcommand};
use host_sim::scenario::{self, PAPER_SET};
use host_sim::{model, runner};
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
