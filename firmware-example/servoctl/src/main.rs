//! `servoctl`: commands, telemetry recording and a live status view for the servo firmware,
//! over a serial port or TCP (the emulator). The protocol is in firmware-example/PROTOCOL.md.

use clap::{Parser, Subcommand};
use firmware_example::protocol::messages::{
    GainSettings, Request, Response, Status, SubTaskSpec, Telemetry, TrajectorySpec,
};
use servoctl::client::{Client, ClientError};
use servoctl::record::CsvRecorder;
use servoctl::{emulator, excite, transport, view};
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    name = "servoctl",
    version,
    about = "Commands, telemetry and status for the servo firmware"
)]
struct Cli {
    /// TCP address of the board or emulator, e.g. 127.0.0.1:7000.
    #[arg(long, global = true, conflicts_with = "serial")]
    tcp: Option<String>,
    /// Serial port of the board, e.g. /dev/ttyACM0.
    #[arg(long, global = true)]
    serial: Option<String>,
    /// Baud rate of the serial port.
    #[arg(long, global = true, default_value_t = 115_200)]
    baud: u32,
    /// Reply timeout per try, ms (a request is tried 4 times).
    #[arg(long, global = true, default_value_t = 500)]
    timeout_ms: u64,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The loop's state, fault, step times and link counters.
    Status {
        /// Redraw the view until interrupted (or `--count` times), with telemetry if it is on.
        #[arg(long)]
        watch: bool,
        /// Redraw interval, ms.
        #[arg(long, default_value_t = 200)]
        interval_ms: u64,
        /// Stop after this many redraws.
        #[arg(long)]
        count: Option<u64>,
    },
    /// Run the start-up checks and enable the drivers.
    Arm {
        /// The joint angles the arm is at now (homing), rad: t1,t2,t3.
        #[arg(long, value_parser = list::<3>)]
        home: Option<[f32; 3]>,
    },
    /// Outputs safe, drivers off.
    Disarm,
    /// Clear a latched fault (the loop stays disarmed).
    ClearFault,
    /// Blend to a circle's centre, then follow the circle.
    Circle {
        /// Centre x,z in m.
        #[arg(long, value_parser = list::<2>)]
        center: [f32; 2],
        /// Radius, m.
        #[arg(long)]
        radius: f32,
        /// Angular rate ω, rad/s.
        #[arg(long)]
        rate: f32,
        /// Radius ramp k of 1 − e^(−kt³), s⁻³.
        #[arg(long, default_value_t = 0.3)]
        ramp: f32,
        /// Blend to the centre, s.
        #[arg(long, default_value_t = 2.0)]
        lead_in: f32,
    },
    /// Blend to the start of a scenario's exciting trajectory (`[trajectory.fourier]`, from
    /// `host-sim excite`), then follow it (for identification: record it with `record`).
    Excite {
        /// The scenario file, e.g. host-sim/scenarios/excite.toml.
        #[arg(long)]
        file: std::path::PathBuf,
        /// Blend to the series' start, s.
        #[arg(long, default_value_t = 2.0)]
        lead_in: f32,
    },
    /// Move to a point with quintic (C²) timing and hold it.
    Move {
        /// Target x,z in m.
        #[arg(long, value_parser = list::<2>)]
        to: [f32; 2],
        /// Duration, s.
        #[arg(long)]
        duration: f32,
    },
    /// The sub-task: `joint N TARGET`, `orientation TARGET` or `band LOWER UPPER` (a,b,c each).
    Subtask {
        /// joint | orientation | band.
        kind: String,
        /// The values (see above); negative ones need no `--`.
        #[arg(allow_hyphen_values = true)]
        values: Vec<String>,
    },
    /// Gains; those not given keep their values.
    Gains {
        /// α₁,α₂, 1/s.
        #[arg(long, value_parser = list::<2>)]
        alpha: Option<[f32; 2]>,
        /// K_r diagonal k1,k2,k3.
        #[arg(long = "k-r", value_parser = list::<3>)]
        k_r: Option<[f32; 3]>,
        /// k_s, 1/s.
        #[arg(long = "k-s")]
        k_s: Option<f32>,
    },
    /// Torque limits t1,t2,t3 in N·m.
    TorqueLimit {
        #[arg(value_parser = list::<3>)]
        limit: [f32; 3],
    },
    /// φ̂: `phi` prints it; `phi v1,…,v12` sets it (disarmed).
    Phi {
        #[arg(value_parser = list::<12>)]
        values: Option<[f32; 12]>,
    },
    /// The settings in force.
    Settings,
    /// Save settings and φ̂ to flash (disarmed).
    Save,
    /// Load settings and φ̂ from flash (disarmed).
    Load,
    /// Telemetry every N ticks (0 stops).
    Telemetry { decimation: u32 },
    /// Forget the maximum step time.
    ResetMax,
    /// Record telemetry to CSV (host-sim's columns).
    Record {
        /// Output file.
        #[arg(long)]
        out: std::path::PathBuf,
        /// Ticks per sample.
        #[arg(long, default_value_t = 10)]
        decimation: u32,
        /// How long, s of wall time.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
    },
    /// A board simulated on this computer, served on TCP (try the tool without hardware).
    Sim {
        /// Address to listen on.
        #[arg(long, default_value = "127.0.0.1:7000")]
        listen: String,
        /// Simulated time per wall-clock time.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
    },
}

fn list<const N: usize>(s: &str) -> Result<[f32; N], String> {
    let v: Result<Vec<f32>, _> = s.split(',').map(|x| x.trim().parse::<f32>()).collect();
    let v = v.map_err(|e| format!("`{s}`: {e}"))?;
    v.try_into()
        .map_err(|v: Vec<f32>| format!("`{s}`: {} numbers, expected {N}", v.len()))
}

fn connect(cli: &Cli) -> Result<Client, String> {
    let stream = match (&cli.tcp, &cli.serial) {
        (Some(a), _) => transport::tcp(a).map_err(|e| format!("cannot connect to {a}: {e}"))?,
        (None, Some(p)) => transport::serial(p, cli.baud).map_err(|e| format!("cannot open {p}: {e}"))?,
        (None, None) => return Err("give --tcp ADDR or --serial PATH".into()),
    };
    let mut c = Client::new(stream);
    c.timeout = Duration::from_millis(cli.timeout_ms);
    Ok(c)
}

fn status(c: &mut Client) -> Result<Status, ClientError> {
    match c.request(&Request::Status)? {
        Response::Status(s) => Ok(s),
        other => Err(ClientError::Unexpected(Box::new(other))),
    }
}

fn settings(c: &mut Client) -> Result<firmware_example::protocol::Settings, ClientError> {
    match c.request(&Request::GetSettings)? {
        Response::Settings(s) => Ok(s),
        other => Err(ClientError::Unexpected(Box::new(other))),
    }
}

fn subtask(kind: &str, values: &[String]) -> Result<SubTaskSpec, String> {
    let num = |i: usize| -> Result<f32, String> {
        values
            .get(i)
            .ok_or_else(|| format!("subtask {kind}: value {} missing", i + 1))?
            .parse::<f32>()
            .map_err(|e| format!("subtask {kind}: {e}"))
    };
    match kind {
        "joint" => Ok(SubTaskSpec::JointTarget {
            joint: num(0)? as u8,
            target: num(1)?,
        }),
        "orientation" => Ok(SubTaskSpec::ToolOrientation { target: num(0)? }),
        "band" => {
            let get = |i: usize| {
                values
                    .get(i)
                    .ok_or_else(|| "subtask band LOWER UPPER".to_string())
            };
            Ok(SubTaskSpec::JointLimitBand {
                lower: list::<3>(get(0)?)?,
                upper: list::<3>(get(1)?)?,
            })
        }
        other => Err(format!("subtask: `{other}` is not joint, orientation or band")),
    }
}

fn record(
    c: &mut Client,
    out: &std::path::Path,
    decimation: u32,
    seconds: f64,
) -> Result<String, Box<dyn std::error::Error>> {
    let s = status(c)?;
    let file = std::io::BufWriter::new(std::fs::File::create(out)?);
    let mut rec = CsvRecorder::new(file, s.link_lengths, s.sample_period)?;
    c.command(&Request::Telemetry { decimation })?;
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    let mut last: Option<Telemetry> = None;
    while Instant::now() < end {
        for t in c.telemetry_for(Duration::from_millis(50))? {
            rec.write(&t)?;
            last = Some(t);
        }
    }
    c.command(&Request::Telemetry { decimation: 0 })?;
    for t in c.telemetry_for(Duration::from_millis(50))? {
        rec.write(&t)?;
        last = Some(t);
    }
    let rows = rec.rows;
    rec.finish()?;
    let counters = c.counters();
    let mut summary = format!(
        "recorded {rows} rows to {} ({} telemetry frames, {} lost)",
        out.display(),
        counters.telemetry,
        counters.telemetry_lost
    );
    if let Some(t) = last.filter(|t| t.fault != 0) {
        summary.push_str(&format!("; the loop stopped with fault {:#06x}", t.fault));
    }
    Ok(summary)
}

fn run(cli: Cli) -> Result<(), Box<dyn std::error::Error>> {
    if let Command::Sim { listen, speed } = &cli.command {
        let e = emulator::Emulator::spawn(listen, *speed)?;
        println!(
            "simulated board on {} at {speed}× real time (Ctrl-C stops)",
            e.addr()
        );
        e.wait();
        return Ok(());
    }
    let mut c = connect(&cli)?;
    let done = |r: Response| match r {
        Response::Armed {
            loop_gain,
            limit,
            max_stable_period,
        } => println!(
            "armed (sampled-data loop gain {loop_gain:.3} < {limit}; T_s max {max_stable_period:.2e} s)"
        ),
        _ => println!("ok"),
    };
    match cli.command {
        Command::Status {
            watch,
            interval_ms,
            count,
        } => {
            if !watch {
                print!("{}", view::render(&status(&mut c)?, None));
                return Ok(());
            }
            let mut n = 0u64;
            let mut last: Option<Telemetry> = None;
            loop {
                let s = status(&mut c)?;
                if let Some(t) = c.telemetry_for(Duration::from_millis(interval_ms))?.pop() {
                    last = Some(t);
                }
                print!("\x1b[H\x1b[2J{}", view::render(&s, last.as_ref()));
                n += 1;
                if count.is_some_and(|k| n >= k) {
                    return Ok(());
                }
            }
        }
        Command::Arm { home } => done(c.command(&Request::Arm { home })?),
        Command::Disarm => done(c.command(&Request::Disarm)?),
        Command::ClearFault => done(c.command(&Request::ClearFault)?),
        Command::Circle {
            center,
            radius,
            rate,
            ramp,
            lead_in,
        } => done(c.command(&Request::SetTrajectory(TrajectorySpec::Circle {
            center,
            radius,
            angular_rate: rate,
            ramp_rate: ramp,
            lead_in,
        }))?),
        Command::Excite { file, lead_in } => {
            let text = std::fs::read_to_string(&file).map_err(|e| format!("{}: {e}", file.display()))?;
            let spec = excite::fourier_from_scenario(&text, lead_in)
                .map_err(|e| format!("{}: {e}", file.display()))?;
            done(c.command(&Request::SetTrajectory(spec))?)
        }
        Command::Move { to, duration } => {
            done(c.command(&Request::SetTrajectory(TrajectorySpec::MoveTo {
                target: to,
                duration,
            }))?)
        }
        Command::Subtask { kind, values } => done(c.command(&Request::SetSubTask(subtask(&kind, &values)?))?),
        Command::Gains { alpha, k_r, k_s } => {
            let now = settings(&mut c)?.gains;
            done(c.command(&Request::SetGains(GainSettings {
                alpha: alpha.unwrap_or(now.alpha),
                k_r: k_r.unwrap_or(now.k_r),
                k_s: k_s.unwrap_or(now.k_s),
            }))?)
        }
        Command::TorqueLimit { limit } => done(c.command(&Request::SetTorqueLimit(limit))?),
        Command::Phi { values: None } => match c.request(&Request::GetParameters)? {
            Response::Parameters(p) => {
                let s: Vec<String> = p.iter().map(|v| format!("{v:e}")).collect();
                println!("{}", s.join(","));
            }
            other => return Err(Box::new(ClientError::Unexpected(Box::new(other)))),
        },
        Command::Phi { values: Some(v) } => done(c.command(&Request::SetParameters(v))?),
        Command::Settings => println!("{:#?}", settings(&mut c)?),
        Command::Save => done(c.command(&Request::Save)?),
        Command::Load => done(c.command(&Request::Load)?),
        Command::Telemetry { decimation } => done(c.command(&Request::Telemetry { decimation })?),
        Command::ResetMax => done(c.command(&Request::ResetMaxStepTime)?),
        Command::Record {
            out,
            decimation,
            seconds,
        } => println!("{}", record(&mut c, &out, decimation, seconds)?),
        Command::Sim { .. } => {}
    }
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("servoctl: {e}");
            // 2: the board refused (nothing changed); 1: anything else.
            if matches!(e.downcast_ref::<ClientError>(), Some(ClientError::Refused(_))) {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
