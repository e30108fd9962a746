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
        /// Also copy the README's figures (PNG) into this folder (e.g. host-sim/figures).
        #[arg(long)]
        snapshot: Option<PathBuf>,
    },
    /// Anti-windup and parameter projection with and without, a payload step and single
    /// faults (issue 6): CSV and metrics per run, comparison figures (PNG+SVG).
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
    /// The measured identification chain (issue 14 §3): run `excite`, identify, validate on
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
        Command::Paper { out, snapshot } => paper(&out, snapshot.as_deref()),
        Command::Robustness { out, snapshot } => {
            let (metrics, stems) = host_sim::robustness::robustness(&out)?;
            let path = out.join("robustness_metrics.json");
            let text = serde_json::to_string_pretty(&metrics).map_err(|e| e.to_string())?;
            std::fs::write(&path, text + "\n").map_err(|e| format!("{}: {e}", path.display()))?;
            if let Some(dir) = snapshot {
                std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
                for stem in &stems {
                    let (from, to) = (out.join(format!("{stem}.png")), dir.join(format!("{stem}.png")));
                    std::fs::copy(&from, &to)
                        .map_err(|e| format!("{} -> {}: {e}", from.display(), to.display()))?;
                }
                println!("copied {} figures to {}", stems.len(), dir.display());
            }
            println!(
                "wrote {} and {} (.png+.svg) in {}",
                path.display(),
                stems.join(", "),
                out.display()
            );
            Ok(())
        }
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
            scan,
            delay,
            out,
        } => stability_cmd(&scenario, lo, hi, tol, scan, delay, &out),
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
            out,
        } => {
            let spec = host_sim::sweep::SweepSpec {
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
            };
            sweep_cmd(&scenario, &spec, &out)
        }
        Command::Bench { rate, repeat } => bench_cmd(rate, repeat),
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

/// The figures the README embeds (copied by `paper --snapshot`).
const README_FIGURES: &[&str] = &[
    "paper_fig1",
    "paper_fig2",
    "paper-set1_fig3_path",
    "paper-set2_fig3_path",
    "paper_fig1_horizontal",
    "paper_fig2_horizontal",
    "paper_subtask_comparison",
    "paper_error_comparison",
    "paper-set2_lyapunov",
    "paper-set2_torque",
    "paper-set2_phihat",
];

fn paper(out: &std::path::Path, snapshot: Option<&std::path::Path>) -> Result<(), String> {
    use host_sim::plots::{save, Chart, Legend, Series, PALETTE};
    let mut all = Vec::new();
    let mut runs = std::collections::BTreeMap::new();
    println!(
        "host-sim paper: Section V of the paper and its variants -> {}",
        out.display()
    );
    for name in PAPER_SET {
        let s = scenario::load(name).map_err(|e| e.to_string())?;
        let w = runner::run_and_write(&s, out, true)?;
        println!("{}", w.metrics.line());
        all.push(w.metrics);
        runs.insert(name.to_string(), w.run.samples);
    }
    let get = |n: &str| runs.get(n).map(Vec::as_slice).unwrap_or(&[]);
    let series = |n: &str, color, f: &dyn Fn(&host_sim::sim::Sample) -> f64| {
        let d = host_sim::plots::decimate(get(n), 2500);
        Series::solid(n, color, d.iter().map(|s| (s.t, f(s))).collect())
    };
    // The paper's figures as it shows them: set 1 above set 2.
    for (suffix, s1, s2) in [
        ("", "paper-set1", "paper-set2"),
        ("_horizontal", "paper-set1-horizontal", "paper-set2-horizontal"),
    ] {
        let err = |n: &str, title: &str| Chart {
            title: format!("{title} ({n}): position error"),
            x_label: "time [s]".into(),
            y_label: "(x_d − x) [cm]".into(),
            series: {
                let d = host_sim::plots::decimate(get(n), 2500);
                vec![
                    Series::solid(
                        "error (X_d − X)",
                        PALETTE[0],
                        d.iter().map(|s| (s.t, s.e[0] * 100.0)).collect(),
                    ),
                    Series::solid(
                        "error (Z_d − Z)",
                        PALETTE[1],
                        d.iter().map(|s| (s.t, s.e[1] * 100.0)).collect(),
                    ),
                ]
            },
            legend: Legend::LowerRight,
            ..Chart::default()
        };
        save(
            &out.join(format!("paper_fig1{suffix}")),
            &[
                err(s1, "Set 1, without sub-task"),
                err(s2, "Set 2, with sub-task"),
            ],
            (1000, 800),
        )?;
        let joints = |n: &str, title: &str| Chart {
            title: format!("{title} ({n}): joint positions"),
            x_label: "time [s]".into(),
            y_label: "[rad]".into(),
            series: (0..3)
                .map(|i| series(n, PALETTE[i], &|s| s.theta[i]))
                .zip(["θ1", "θ2", "θ3"])
                .map(|(mut s, l)| {
                    s.label = l.into();
                    s
                })
                .collect(),
            legend: Legend::MiddleRight,
            ..Chart::default()
        };
        save(
            &out.join(format!("paper_fig2{suffix}")),
            &[
                joints(s1, "Set 1, without sub-task"),
                joints(s2, "Set 2, with sub-task"),
            ],
            (1000, 800),
        )?;
    }
    // The paper's claim: asymptotic (law 23) versus ultimately bounded (Remark 4) sub-task error.
    let set2 = [
        "paper-set2",
        "paper-set2-remark4",
        "paper-set2-emk",
        "paper-set2-horizontal",
        "paper-set1",
    ];
    save(
        &out.join("paper_subtask_comparison"),
        &[Chart {
            title: "sub-task error |y_s| = |θ2 − 1| (paper-set1: not controlled)".into(),
            legend: Legend::LowerRight,
            x_label: "time [s]".into(),
            y_label: "|y_s| [rad]".into(),
            series: set2
                .iter()
                .enumerate()
                .map(|(i, n)| series(n, PALETTE[i], &|s| s.ys.abs()))
                .collect(),
            log_y: true,
            ..Chart::default()
        }],
        (1000, 550),
    )?;
    save(
        &out.join("paper_error_comparison"),
        &[Chart {
            title: "task-space error ‖e‖".into(),
            legend: Legend::MiddleRight,
            x_label: "time [s]".into(),
            y_label: "‖e‖ [m]".into(),
            series: PAPER_SET
                .iter()
                .enumerate()
                .map(|(i, n)| series(n, PALETTE[i % 6], &|s| s.e[0].hypot(s.e[1])))
                .collect(),
            log_y: true,
            ..Chart::default()
        }],
        (1000, 550),
    )?;
    // Integration check: the same run at a 100× tighter tolerance.
    let mut tight = scenario::load("paper-set2").map_err(|e| e.to_string())?;
    tight.simulation = scenario::SimulationSpec::Continuous {
        rtol: 1e-11,
        atol: 1e-12,
    };
    let reference = host_sim::sim::run(&tight, Default::default())?;
    let dev = get("paper-set2")
        .iter()
        .zip(&reference.samples)
        .map(|(a, b)| (a.e[0] - b.e[0]).hypot(a.e[1] - b.e[1]))
        .fold(0.0, f64::max);
    if let Some(dir) = snapshot {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        for stem in README_FIGURES {
            let (from, to) = (out.join(format!("{stem}.png")), dir.join(format!("{stem}.png")));
            std::fs::copy(&from, &to).map_err(|e| format!("{} -> {}: {e}", from.display(), to.display()))?;
        }
        println!(
            "copied {} README figures to {}",
            README_FIGURES.len(),
            dir.display()
        );
    }
    println!("integration check (paper-set2): max ‖e(rtol 1e-9) − e(rtol 1e-11)‖ over 50 s = {dev:.2e} m");
    let path = out.join("paper_metrics.json");
    let text = serde_json::to_string_pretty(&all).map_err(|e| e.to_string())?;
    std::fs::write(&path, text + "\n").map_err(|e| format!("{}: {e}", path.display()))?;
    println!(
        "wrote {} (and per run: <name>.csv, <name>_metrics.json, <name>_fig1_errors/_fig2_joints/_fig3_path/\
         _lyapunov/_torque/_phihat .png+.svg; paper_fig1, paper_fig2, paper_subtask_comparison, \
         paper_error_comparison)",
        path.display()
    );
    Ok(())
}

fn stability_cmd(
    name: &str,
    lo: f64,
    hi: f64,
    tol: f64,
    scan: Option<f64>,
    delay: bool,
    out: &std::path::Path,
) -> Result<(), String> {
    use controller_core::stability::JointRange;
    let mut base = scenario::load(name).map_err(|e| e.to_string())?;
    if delay {
        base = stability::at_rate(&base, 1000.0);
        if let scenario::SimulationSpec::Sampled { delay_samples, .. } = &mut base.simulation {
            *delay_samples = 1;
        }
        base.name = format!("{name}-delayed");
    }
    // The continuous-time run tells which part of the joint space the trajectory visits.
    let mut continuous = base.clone();
    continuous.simulation = scenario::SimulationSpec::Continuous {
        rtol: 1e-9,
        atol: 1e-10,
    };
    continuous.noise = None;
    let reference = host_sim::sim::run(&continuous, Default::default())?;
    let visited = stability::visited_range(&reference.samples);
    let reference_max_e = host_sim::output::Metrics::from_run(&base.name, &reference).max_e_after_10s_m;
    let limit = stability::threshold(reference_max_e);
    println!(
        "criterion: completes and max‖e‖ over [10 s, end] < {limit:.2e} m (continuous time: {reference_max_e:.2e} m)"
    );
    let (probes, measured) = stability::boundary(&base, lo, hi, tol, limit)?;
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
    let mut scan_probes = Vec::new();
    if let Some(step) = scan.filter(|s| *s > 0.0) {
        let mut rate = lo;
        while rate <= hi + 1e-9 {
            scan_probes.push(stability::probe(&base, rate, limit)?);
            rate += step;
        }
        let exceptions: Vec<String> = scan_probes
            .iter()
            .filter(|p| p.stable != (p.rate_hz >= measured))
            .map(|p| {
                format!(
                    "{:.1} Hz {}",
                    p.rate_hz,
                    if p.stable { "stable" } else { "unstable" }
                )
            })
            .collect();
        println!(
            "scan every {step} Hz over [{lo}, {hi}]: {} probes, {}",
            scan_probes.len(),
            if exceptions.is_empty() {
                "all unstable below and stable above the boundary (monotonic)".to_string()
            } else {
                format!("NOT monotonic: {}", exceptions.join(", "))
            }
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
        "predicted (controller_core::stability, {} delay, margin 1) at the path's smallest λ_min(M) = {:.5} \
         kg·m² (θ2 = {:.3}, θ3 = {:.3} rad): slowest stable rate {:.1} Hz",
        if delay { "one-sample" } else { "no" },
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
        "criterion": format!("completed and max |e| over [10 s, end] < {limit} m"),
        "continuous_time_max_e_after_10s_m": reference_max_e,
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
        "scan": scan_probes,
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

fn sweep_cmd(name: &str, spec: &host_sim::sweep::SweepSpec, out: &std::path::Path) -> Result<(), String> {
    use host_sim::sweep;
    use std::io::Write;
    let base = scenario::load(name).map_err(|e| e.to_string())?;
    if let Ok(first) = host_sim::sweep::draw(&base, spec, 0) {
        if let Some(w) = stability::warning(&first) {
            eprintln!("{w}");
        }
    }
    if spec.runs == 0 {
        return Err("--runs must be at least 1".into());
    }
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    println!(
        "sweep of {} runs around {}: parameters ×(1 ± U{}), θ(0) ± U{} rad, θ̇(0) ± U{} rad/s, noise σθ = {} rad, \
         σθ̇ = {} rad/s, {}-bit encoder, {} Hz, {} s each",
        spec.runs,
        base.name,
        spec.parameter_spread,
        spec.initial_angle_spread,
        spec.initial_velocity_spread,
        spec.theta_std,
        spec.dtheta_std,
        spec.encoder_bits,
        spec.rate_hz,
        spec.duration
    );
    let bar = indicatif::ProgressBar::new(spec.runs as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} runs  [{elapsed_precise} < {eta}]")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let start = std::time::Instant::now();
    let runs = sweep::sweep(&base, spec, &|| bar.inc(1))?;
    bar.finish();
    let wall = start.elapsed().as_secs_f64();
    let summary = sweep::summarize(spec, &runs);
    println!("{} runs in {wall:.1} s ({} failed)", runs.len(), summary.failed);
    println!(
        "{:<28} {:>12} {:>12} {:>12}",
        "quantity", "median", "95th pct", "max"
    );
    for (label, s) in [
        ("|e(end)| [m]", &summary.e_final_m),
        ("max|e| over [10 s, end] [m]", &summary.max_e_after_10s_m),
        ("|y_s(end)| [rad]", &summary.ys_final),
        ("max|y_s| over [10 s, end]", &summary.max_ys_after_10s),
        ("peak |τ| [N·m]", &summary.peak_tau_nm),
    ] {
        println!(
            "{label:<28} {:>12.3e} {:>12.3e} {:>12.3e}",
            s.median, s.p95, s.max
        );
    }
    let csv_path = out.join("sweep.csv");
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(&csv_path).map_err(|e| format!("{}: {e}", csv_path.display()))?,
    );
    let mut header = vec!["run".to_string(), "completed".to_string()];
    header.extend((1..=12).map(|i| format!("phi{i}")));
    header.extend(
        [
            "theta1_0",
            "theta2_0",
            "theta3_0",
            "dtheta1_0",
            "dtheta2_0",
            "dtheta3_0",
        ]
        .map(String::from),
    );
    header.extend(
        [
            "e_final",
            "max_e_after_10s",
            "ys_final",
            "max_ys_after_10s",
            "peak_tau",
        ]
        .map(String::from),
    );
    let io = |e: std::io::Error| format!("{}: {e}", csv_path.display());
    writeln!(f, "{}", header.join(",")).map_err(io)?;
    for r in &runs {
        let m = &r.metrics;
        let mut v: Vec<String> = vec![
            r.index.to_string(),
            u8::from(m.outcome == host_sim::sim::Outcome::Completed).to_string(),
        ];
        v.extend(
            r.true_phi
                .iter()
                .chain(&r.theta0)
                .chain(&r.dtheta0)
                .map(|x| x.to_string()),
        );
        v.extend(
            [
                m.e_final_m,
                m.max_e_after_10s_m,
                m.ys_final,
                m.max_ys_after_10s,
                m.peak_tau_nm.iter().copied().fold(0.0, f64::max),
            ]
            .map(|x| x.to_string()),
        );
        writeln!(f, "{}", v.join(",")).map_err(io)?;
    }
    f.flush().map_err(io)?;
    let json = out.join("sweep_summary.json");
    std::fs::write(
        &json,
        serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())? + "\n",
    )
    .map_err(|e| format!("{}: {e}", json.display()))?;
    let values = |f: &dyn Fn(&host_sim::output::Metrics) -> f64| -> Vec<f64> {
        runs.iter().map(|r| f(&r.metrics)).collect()
    };
    host_sim::plots::save_histogram(
        &out.join("sweep_e_final"),
        &format!("final tracking error over {} runs", runs.len()),
        "log10 |e(end)| [m]",
        &values(&|m| m.e_final_m),
        30,
        true,
    )?;
    host_sim::plots::save_histogram(
        &out.join("sweep_ys_final"),
        &format!("final sub-task error over {} runs", runs.len()),
        "log10 |y_s(end)| [rad]",
        &values(&|m| m.ys_final),
        30,
        true,
    )?;
    println!(
        "wrote {}, {} and sweep_e_final.png, sweep_ys_final.png in {}",
        csv_path.display(),
        json.display(),
        out.display()
    );
    Ok(())
}

fn bench_cmd(rate: f64, repeat: usize) -> Result<(), String> {
    let base = scenario::load("paper-set2").map_err(|e| e.to_string())?;
    let s = stability::at_rate(&base, rate);
    let steps = (s.duration * rate).round();
    println!(
        "paper-set2, sampled data at {rate} Hz, {} s: {steps} control steps (controller step + RK4 plant, no logging)",
        s.duration
    );
    let mut best = f64::INFINITY;
    for i in 0..repeat.max(1) {
        let r = host_sim::sim::run(
            &s,
            host_sim::sim::RunOptions {
                no_samples: true,
                abort_error: None,
            },
        )?;
        if r.outcome != host_sim::sim::Outcome::Completed {
            return Err(format!("benchmark run did not complete: {:?}", r.outcome));
        }
        println!(
            "  run {}: {:.3} s, {:.0} steps/s",
            i + 1,
            r.wall_seconds,
            r.control_evaluations as f64 / r.wall_seconds
        );
        best = best.min(r.wall_seconds);
    }
    println!(
        "best: {best:.3} s for {steps} steps = {:.0} steps/s ({:.2} µs per step)",
        steps / best,
        best / steps * 1e6
    );
    let c = host_sim::sim::run(
        &base,
        host_sim::sim::RunOptions {
            no_samples: true,
            abort_error: None,
        },
    )?;
    println!(
        "paper-set2 in continuous time (Dormand–Prince, rtol 1e-9): {:.3} s, {} right-hand-side evaluations",
        c.wall_seconds, c.control_evaluations
    );
    Ok(())
}
