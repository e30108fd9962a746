//! `host-sim`: run the paper's simulations and more; see `host-sim --help`. The arguments are
//! here; each command is a module of `host_sim::commands`.

use clap::{Parser, Subcommand};
use host_sim::commands;
use host_sim::sweep::SweepSpec;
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
        /// Also copy the README's figures (PNG) into this folder (e.g. host-sim/figures).
        #[arg(long)]
        snapshot: Option<PathBuf>,
    },
    /// Anti-windup and parameter projection with and without, a payload step and single
    /// faults: CSV and metrics per run, comparison figures (PNG+SVG).
    Robustness {
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Also copy the comparison figures (PNG) into this folder (e.g. host-sim/figures).
        #[arg(long)]
        snapshot: Option<PathBuf>,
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
        /// Also draw the arm moving as `<name>.gif`: from 0.4 s before the fault (or the
        /// first supervisor event) to 1.1 s after, at half speed.
        #[arg(long)]
        animate: bool,
    },
    /// The supervision fault matrix: every fault on every joint, the supervisor reporting only
    /// and with its reactions, and the fault-free runs (false alarms); writes
    /// faults_summary.json, faults_table.md, figures and animations.
    Faults {
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Length of the fault-free soak (supervisor on), s; 0 skips it.
        #[arg(long, default_value_t = 3600.0)]
        soak_seconds: f64,
        /// When the injected faults start, s.
        #[arg(long, default_value_t = 12.0)]
        fault_time: f64,
        /// Seed of the sensor noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Skip the animations (GIF).
        #[arg(long)]
        no_animate: bool,
        /// Also copy the README's figures (PNG, GIF) into this folder (e.g. host-sim/figures).
        #[arg(long)]
        snapshot: Option<PathBuf>,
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
        /// Also probe every this many Hz from --lo to --hi and report whether stability is
        /// monotonic in the rate (bisection assumes it).
        #[arg(long)]
        scan: Option<f64>,
        /// Apply each τ one servo period late (computational delay).
        #[arg(long)]
        delay: bool,
        /// Output folder for stability.json.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Monte-Carlo robustness sweep (parallel): parameter errors, initial states, noise and
    /// encoder quantisation; writes sweep.csv, sweep_summary.json and histograms.
    Sweep {
        /// Scenario the runs are drawn around (run in sampled data at --rate).
        #[arg(long, default_value = "paper-set2")]
        scenario: String,
        /// Number of runs.
        #[arg(long, short = 'n', default_value_t = 100)]
        runs: usize,
        /// Seed of run 0.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Relative spread of every true lumped parameter (uniform ±).
        #[arg(long, default_value_t = 0.2)]
        parameter_spread: f64,
        /// Spread of θ(0) around the scenario's, rad (uniform ±).
        #[arg(long, default_value_t = 0.05)]
        angle_spread: f64,
        /// θ̇(0) spread, rad/s (uniform ±).
        #[arg(long, default_value_t = 0.1)]
        velocity_spread: f64,
        /// Gaussian noise on θ, rad (standard deviation, before quantisation).
        #[arg(long, default_value_t = 1e-4)]
        theta_std: f64,
        /// Gaussian noise on θ̇, rad/s (standard deviation).
        #[arg(long, default_value_t = 1e-2)]
        dtheta_std: f64,
        /// Encoder bits per turn.
        #[arg(long, default_value_t = 14)]
        encoder_bits: u32,
        /// Servo rate, Hz.
        #[arg(long, default_value_t = 10_000.0)]
        rate: f64,
        /// Simulated time per run, s.
        #[arg(long, default_value_t = 50.0)]
        duration: f64,
        /// Run the supervisor in every run (handed the nominal φ) and count its events: with
        /// no fault injected, every event is a false alarm.
        #[arg(long)]
        supervisor: bool,
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Time the paper scenario in sampled data (default 10 kHz, 50 s = 500,000 control steps).
    Bench {
        /// Servo rate, Hz.
        #[arg(long, default_value_t = 10_000.0)]
        rate: f64,
        /// Repetitions (the best is reported).
        #[arg(long, default_value_t = 5)]
        repeat: usize,
    },
    /// Design an exciting trajectory (task-space Fourier series optimised for the regressor's
    /// condition number within joint, speed and torque limits) and write it as a complete
    /// scenario DIR/<name>.toml (and, with composite adaptation on, DIR/<name>-composite.toml
    /// and DIR/<name>-composite-payload.toml with a 1 kg tip payload from half-time).
    Excite {
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Scenario name (also the file stem).
        #[arg(long, default_value = "excite")]
        name: String,
        /// Seed of the search.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Seed of the scenario's sensor noise.
        #[arg(long, default_value_t = 1)]
        noise_seed: u64,
        /// Objective evaluations (each predicts the whole run).
        #[arg(long, default_value_t = 600)]
        evaluations: usize,
        /// Period of the fundamental, s.
        #[arg(long, default_value_t = 10.0)]
        period: f64,
        /// Length of the run, s.
        #[arg(long, default_value_t = 60.0)]
        duration: f64,
        /// Do not write the composite-adaptation variant.
        #[arg(long)]
        without_composite: bool,
    },
    /// Identify φ from a log in host-sim's CSV schema (measured θ, θ̇ and τ): weighted,
    /// Huber-robust least squares on the filtered regressor; prints each parameter with its
    /// standard deviation and the condition number.
    Identify {
        /// The CSV log.
        log: PathBuf,
        /// Write the identified parameters here (lumped TOML: l, g, fd, beta, p, a).
        #[arg(long)]
        params_out: Option<PathBuf>,
        /// Arm parameter file whose `l` and `g` to use (default: the paper's arm).
        #[arg(long)]
        geometry: Option<String>,
        /// λ of the filter W(s) = λ/(s+λ), rad/s (see host-sim/IDENTIFICATION.md for the choice).
        #[arg(long, default_value_t = 2.0)]
        bandwidth: f64,
        /// Half-width of the centred moving average of the measured velocity, s (0: none).
        #[arg(long, default_value_t = 0.01)]
        velocity_window: f64,
    },
    /// The measured identification chain: run `excite`, identify, validate on
    /// fresh runs, RLS along the log; writes identification.json, IDENTIFICATION.md, a figure.
    Identification {
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Also write IDENTIFICATION.md and the figure into this folder (e.g. host-sim).
        #[arg(long)]
        snapshot: Option<PathBuf>,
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
        Command::Paper { out, snapshot } => commands::paper::paper(&out, snapshot.as_deref()),
        Command::Robustness { out, snapshot } => commands::robustness::robustness(&out, snapshot.as_deref()),
        Command::Run {
            scenario,
            out,
            no_figures,
            animate,
        } => commands::run::run(&scenario, &out, no_figures, animate),
        Command::Stability {
            scenario,
            lo,
            hi,
            tol,
            scan,
            delay,
            out,
        } => commands::stability::stability(&scenario, lo, hi, tol, scan, delay, &out),
        Command::Sweep {
            scenario,
            runs,
            seed,
            parameter_spread,
            angle_spread,
            velocity_spread,
            theta_std,
            dtheta_std,
            encoder_bits,
            rate,
            duration,
            supervisor,
            out,
        } => {
            let spec = SweepSpec {
                runs,
                seed,
                parameter_spread,
                initial_angle_spread: angle_spread,
                initial_velocity_spread: velocity_spread,
                theta_std,
                dtheta_std,
                encoder_bits,
                rate_hz: rate,
                duration,
                supervisor,
            };
            commands::sweep::sweep(&scenario, &spec, &out)
        }
        Command::Bench { rate, repeat } => commands::bench::bench(rate, repeat),
        Command::Faults {
            out,
            soak_seconds,
            fault_time,
            seed,
            no_animate,
            snapshot,
        } => commands::faults::faults(
            &out,
            &commands::faults::FaultsOptions {
                spec: host_sim::fault_matrix::MatrixSpec {
                    fault_time,
                    soak_seconds,
                    seed,
                },
                animate: !no_animate,
                snapshot,
            },
        ),
        Command::List => commands::catalog::list(),
        Command::Show { scenario } => commands::catalog::show(&scenario),
        Command::Model { params, q, qd } => commands::model::model(&params, &q, &qd),
        Command::Excite {
            out,
            name,
            seed,
            noise_seed,
            evaluations,
            period,
            duration,
            without_composite,
        } => host_sim::identification::commands::excite(
            &out,
            &name,
            (seed, noise_seed),
            evaluations,
            (period, duration),
            !without_composite,
        ),
        Command::Identify {
            log,
            params_out,
            geometry,
            bandwidth,
            velocity_window,
        } => host_sim::identification::commands::identify(
            &log,
            params_out.as_deref(),
            geometry.as_deref(),
            (bandwidth, velocity_window),
        ),
        Command::Identification { out, snapshot } => {
            host_sim::identification::commands::identification(&out, snapshot.as_deref())
        }
    }
}
