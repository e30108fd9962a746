//! Scenarios: everything one run needs, as a TOML file a user can copy and edit.
//!
//! The built-in scenarios are TOML files in `host-sim/scenarios/`, compiled into the binary.
//! A user file may start with `base = "<built-in name>"` and then override only what it
//! changes; tables are merged key by key, except that a table whose `kind` (or `mode`)
//! changes replaces the base table whole.

use crate::faults::FaultSpec;
use crate::plant::ArmParams;
use crate::supervision::SupervisorSpec;
use controller_core::model::dynamics::CoriolisForm;
use controller_core::plant::Plant;
use controller_core::{
    AdaptationConfig, AnyController, AnySubTask, AnyTrajectory, ArmGeometry, Circle, DynamicParameters,
    Gains, Joint, JointLimitBand, JointTarget, ModelKnowledge, NullSpaceChoice, ParameterBounds,
    ParameterVector, QuinticMove, ToolOrientation,
};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;

/// One simulation run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Run name; also the stem of the output files. A file without one is named after the
    /// file (`my-run.toml` runs as `my-run`).
    pub name: String,
    /// One line saying what the run shows.
    #[serde(default)]
    pub description: String,
    /// Built-in scenario this one starts from (only meaningful in files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base: Option<String>,
    /// Simulated time, s.
    pub duration: f64,
    /// CSV/figure sampling period, s (default 1 ms).
    #[serde(default = "default_output_period")]
    pub output_period: f64,
    /// Continuous time or sampled data.
    pub simulation: SimulationSpec,
    /// The true arm.
    pub plant: ArmParams,
    /// θ(0), θ̇(0).
    pub initial: InitialState,
    /// The controller and its gains.
    pub controller: ControllerSpec,
    /// x_d(t).
    pub trajectory: TrajectorySpec,
    /// y_s(θ); monitored (CSV column `y_s`) even when the null-space law is `none`.
    pub subtask: SubTaskSpec,
    /// Sensor noise and quantisation (sampled-data mode only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseSpec>,
    /// Injected faults (sampled-data mode only); see [`crate::faults`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub faults: Option<FaultSpec>,
    /// The supervisor and its reactions (sampled-data mode only); see [`crate::supervision`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub supervisor: Option<SupervisorSpec>,
}

fn default_output_period() -> f64 {
    1e-3
}

/// How time advances.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case", deny_unknown_fields)]
pub enum SimulationSpec {
    /// The paper's setting: the law inside the ODE, φ̂ part of the state, Dormand–Prince 5(4).
    Continuous {
        /// Relative tolerance of the error control.
        #[serde(default = "default_rtol")]
        rtol: f64,
        /// Absolute tolerance of the error control.
        #[serde(default = "default_atol")]
        atol: f64,
    },
    /// The firmware's setting: τ held over each servo period, φ̂ updated by `Controller::step`.
    Sampled {
        /// Servo rate, Hz.
        rate_hz: f64,
        /// Largest RK4 sub-step of the plant inside one servo period, s (default 0.1 ms).
        #[serde(default = "default_substep")]
        max_substep: f64,
        /// Computational delay in servo periods: 0 applies τₖ at t_k, 1 at t_{k+1}
        /// (default 0).
        #[serde(default)]
        delay_samples: u32,
    },
}

fn default_rtol() -> f64 {
    1e-9
}
fn default_atol() -> f64 {
    1e-10
}
fn default_substep() -> f64 {
    1e-4
}

/// Initial joint state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialState {
    /// θ(0), rad.
    pub theta: [f64; 3],
    /// θ̇(0), rad/s (default 0).
    #[serde(default)]
    pub dtheta: [f64; 3],
}

/// Exact-model (17) or adaptive (34)–(35).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// φ known.
    Exact,
    /// φ̂ adapted.
    Adaptive,
}

/// Which null-space input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NullSpaceSpec {
    /// h = 0 (set 1).
    None,
    /// The paper's law (23).
    Asymptotic,
    /// Remark 4's earlier law.
    Remark4,
}

/// Which Coriolis factorisation the regressor uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CoriolisSpec {
    /// Christoffel symbols (default).
    Christoffel,
    /// The matrix printed in the paper.
    Paper,
}

/// Controller settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// `exact` or `adaptive`.
    pub kind: ControllerKind,
    /// `none`, `asymptotic` or `remark4`.
    pub null_space: NullSpaceSpec,
    /// `christoffel` (default) or `paper`.
    #[serde(default = "default_coriolis")]
    pub coriolis: CoriolisSpec,
    /// α, 1/s.
    pub alpha: [f64; 2],
    /// K_r, N·m·s/rad.
    pub k_r: [f64; 3],
    /// k_s, 1/s.
    pub k_s: f64,
    /// |τᵢ| limits, N·m.
    pub torque_limit: [f64; 3],
    /// Γ (adaptive only), order [β₁ β₂ β₃ p₁ p₂ p₃ f_d1 f_d2 f_d3 a₁ a₂ a₃].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gamma: Option<[f64; 12]>,
    /// φ̂(0) (adaptive only; default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_estimate: Option<[f64; 12]>,
    /// Anti-windup: hold φ̂ while τ is clipped (adaptive only; default false).
    #[serde(default)]
    pub freeze_when_saturated: bool,
    /// Parameter projection: keep φ̂ inside this box (adaptive only; default none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parameter_bounds: Option<BoundsSpec>,
    /// φ the exact-model controller uses (default: the plant's true φ).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub known_parameters: Option<[f64; 12]>,
    /// g the controller assumes (default: the plant's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gravity: Option<f64>,
    /// Composite adaptation (adaptive only; issue 14): see [`crate::identification::CompositeSpec`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub composite: Option<crate::identification::CompositeSpec>,
}

/// Box bounds for φ̂, order as `gamma`. φ(0) and (for the stability argument) the true φ
/// must lie inside.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundsSpec {
    /// Lower bounds.
    pub lower: [f64; 12],
    /// Upper bounds.
    pub upper: [f64; 12],
}

fn default_coriolis() -> CoriolisSpec {
    CoriolisSpec::Christoffel
}

/// Desired trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TrajectorySpec {
    /// x_d = c + R(cos ωt, sin ωt)(1 − e^(−k t³)).
    Circle {
        /// c, m.
        center: [f64; 2],
        /// R, m.
        radius: f64,
        /// ω, rad/s.
        angular_rate: f64,
        /// k, s⁻³.
        ramp_rate: f64,
    },
    /// Quintic point-to-point move.
    Quintic {
        /// m.
        start: [f64; 2],
        /// m.
        end: [f64; 2],
        /// s.
        start_time: f64,
        /// s.
        duration: f64,
    },
    /// Hold one point, m.
    Hold {
        /// m.
        point: [f64; 2],
    },
    /// Exciting motion for identification: c + (1 − e^(−k t³)) Σₙ aₙ sin(nω t) + bₙ cos(nω t)
    /// (`controller_core::identification::excitation`; written by `host-sim excite`).
    Fourier {
        /// c, m.
        center: [f64; 2],
        /// ω, rad/s.
        base_frequency: f64,
        /// aₙ (X, Z), m, n = 1..5.
        sine: [[f64; 2]; controller_core::identification::excitation::HARMONICS],
        /// bₙ (X, Z), m, n = 1..5.
        cosine: [[f64; 2]; controller_core::identification::excitation::HARMONICS],
        /// k, s⁻³.
        ramp_rate: f64,
    },
}

/// Sub-task function.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SubTaskSpec {
    /// No sub-task (only valid with `null_space = "none"`).
    None,
    /// y_s = θ_joint − target.
    JointTarget {
        /// 1, 2 or 3.
        joint: u8,
        /// rad.
        target: f64,
    },
    /// y_s = θ₁+θ₂+θ₃ − target.
    ToolOrientation {
        /// rad.
        target: f64,
    },
    /// Stay inside [lower, upper] per joint.
    JointLimitBand {
        /// rad.
        lower: [f64; 3],
        /// rad.
        upper: [f64; 3],
    },
}

/// Measurement imperfections (sampled-data mode).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    /// Standard deviation of white Gaussian noise on θ, rad.
    #[serde(default)]
    pub theta_std: f64,
    /// Standard deviation of white Gaussian noise on θ̇, rad/s.
    #[serde(default)]
    pub dtheta_std: f64,
    /// Encoder resolution in bits per turn: θ is rounded to multiples of 2π/2^bits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoder_bits: Option<u32>,
    /// Seed of the noise generator.
    #[serde(default)]
    pub seed: u64,
}

/// A scenario that could not be loaded: where, which field, what was expected.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScenarioError {
    /// File name or `built-in <name>`.
    pub source: String,
    /// Dotted path of the field (`controller.k_r[1]`), or empty for the whole file.
    pub field: String,
    /// What was wrong and what was expected.
    pub message: String,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.field.is_empty() {
            write!(f, "scenario {}: {}", self.source, self.message)
        } else {
            write!(
                f,
                "scenario {}: field `{}`: {}",
                self.source, self.field, self.message
            )
        }
    }
}

impl std::error::Error for ScenarioError {}

/// The built-in scenarios: (name, TOML text).
pub const BUILTIN: &[(&str, &str)] = &[
    ("paper-set1", include_str!("../scenarios/paper-set1.toml")),
    ("paper-set2", include_str!("../scenarios/paper-set2.toml")),
    (
        "paper-set1-horizontal",
        include_str!("../scenarios/paper-set1-horizontal.toml"),
    ),
    (
        "paper-set2-horizontal",
        include_str!("../scenarios/paper-set2-horizontal.toml"),
    ),
    ("paper-set2-emk", include_str!("../scenarios/paper-set2-emk.toml")),
    (
        "paper-set2-remark4",
        include_str!("../scenarios/paper-set2-remark4.toml"),
    ),
    (
        "paper-set2-sampled-10k",
        include_str!("../scenarios/paper-set2-sampled-10k.toml"),
    ),
    (
        "paper-set2-sampled-1k",
        include_str!("../scenarios/paper-set2-sampled-1k.toml"),
    ),
    (
        "quintic-tool-orientation",
        include_str!("../scenarios/quintic-tool-orientation.toml"),
    ),
    (
        "saturation-windup",
        include_str!("../scenarios/saturation-windup.toml"),
    ),
    (
        "saturation-antiwindup",
        include_str!("../scenarios/saturation-antiwindup.toml"),
    ),
    ("noise-drift", include_str!("../scenarios/noise-drift.toml")),
    (
        "noise-drift-projection",
        include_str!("../scenarios/noise-drift-projection.toml"),
    ),
    (
        "fault-payload-step",
        include_str!("../scenarios/fault-payload-step.toml"),
    ),
    ("excite", include_str!("../scenarios/excite.toml")),
    (
        "excite-validation",
        include_str!("../scenarios/excite-validation.toml"),
    ),
];

/// The runs of `host-sim robustness`: (without, with) the remedy, side by side.
pub const ROBUSTNESS_SET: &[(&str, &str)] = &[
    ("saturation-windup", "saturation-antiwindup"),
    ("noise-drift", "noise-drift-projection"),
    ("paper-set2-sampled-10k", "fault-payload-step"),
];

/// The runs of `host-sim paper`.
pub const PAPER_SET: &[&str] = &[
    "paper-set1",
    "paper-set2",
    "paper-set1-horizontal",
    "paper-set2-horizontal",
    "paper-set2-emk",
    "paper-set2-remark4",
];

/// Loads a built-in scenario by name or a TOML file by path.
pub fn load(name_or_path: &str) -> Result<Scenario, ScenarioError> {
    if let Some((_, text)) = BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
        return parse(text, &format!("built-in `{name_or_path}`"));
    }
    let path = Path::new(name_or_path);
    if !path.exists() {
        let names: Vec<&str> = BUILTIN.iter().map(|(n, _)| *n).collect();
        return Err(ScenarioError {
            source: name_or_path.to_string(),
            field: String::new(),
            message: format!(
                "no such file, and not a built-in scenario (built-ins: {})",
                names.join(", ")
            ),
        });
    }
    let text = std::fs::read_to_string(path).map_err(|e| ScenarioError {
        source: path.display().to_string(),
        field: String::new(),
        message: format!("cannot read the file: {e}"),
    })?;
    parse(&text, &path.display().to_string())
}

/// Parses scenario TOML, checks it and builds it once (so that the controller configuration
/// is checked too); `source` names the file in error messages, and a `*.toml` source without
/// a `name` key gives the run its file's stem as name.
pub fn parse(text: &str, source: &str) -> Result<Scenario, ScenarioError> {
    let err = |field: &str, message: String| ScenarioError {
        source: source.to_string(),
        field: field.to_string(),
        message,
    };
    let mut table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| err("", format!("not valid TOML: {e}")))?;
    // A file without a `name` is named after the file, not after its base (whose output
    // files it would overwrite).
    let unnamed = !table.contains_key("name");
    if let Some(base) = table.get("base") {
        let base_name = base
            .as_str()
            .ok_or_else(|| {
                err(
                    "base",
                    "expected the name of a built-in scenario (a string)".into(),
                )
            })?
            .to_string();
        let (_, base_text) = BUILTIN.iter().find(|(n, _)| *n == base_name).ok_or_else(|| {
            let names: Vec<&str> = BUILTIN.iter().map(|(n, _)| *n).collect();
            err(
                "base",
                format!(
                    "`{base_name}` is not a built-in scenario (expected one of: {})",
                    names.join(", ")
                ),
            )
        })?;
        let mut merged: toml::Table = base_text
            .parse()
            .map_err(|e: toml::de::Error| err("base", format!("built-in is not valid TOML: {e}")))?;
        merge(&mut merged, table);
        table = merged;
    }
    let path = Path::new(source);
    if let (true, Some(stem)) = (
        unnamed && path.extension().is_some_and(|e| e == "toml"),
        path.file_stem().and_then(|s| s.to_str()),
    ) {
        table.insert("name".into(), toml::Value::String(stem.to_string()));
    }
    let value = toml::Value::Table(table);
    let scenario: Scenario = serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let field = if path == "." { String::new() } else { path };
        err(&field, e.into_inner().to_string())
    })?;
    scenario
        .validate()
        .map_err(|(field, message)| err(&field, message))?;
    scenario
        .build()
        .map_err(|(field, message)| err(&field, message))?;
    Ok(scenario)
}

/// Deep merge of `over` into `base`; a table whose discriminating key changes is replaced.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => {
                let discriminant_changes = ["kind", "mode"]
                    .iter()
                    .any(|d| o.get(*d).is_some_and(|v| b.get(*d) != Some(v)));
                if discriminant_changes {
                    *b = o;
                } else {
                    merge(b, o);
                }
            }
            (_, v) => {
                base.insert(key, v);
            }
        }
    }
}

/// Everything a run needs, built from a scenario.
#[derive(Debug, Clone)]
pub struct Built {
    /// The true arm.
    pub plant: Plant<f64>,
    /// The controller (sample period = servo period in sampled mode).
    pub spec: controller_core::ControllerSpec<f64>,
    /// The monitored sub-task (None if the scenario has none).
    pub monitored_subtask: Option<AnySubTask<f64>>,
    /// x_d(t).
    pub trajectory: AnyTrajectory<f64>,
}

type FieldError = (String, String);

fn positive(v: f64, field: &str) -> Result<(), FieldError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err((
            field.into(),
            format!("expected a finite number greater than zero, got {v}"),
        ))
    }
}

fn finite_all(v: &[f64], field: &str) -> Result<(), FieldError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err((field.into(), format!("expected finite numbers, got {v:?}")))
    }
}

impl Scenario {
    /// Checks the values serde cannot (signs, consistency) of the scenario's own fields;
    /// returns (field, message). The controller's configuration is checked by
    /// `ControllerConfig::validate` when [`Scenario::build`] makes it ([`parse`] does both).
    pub fn validate(&self) -> Result<(), FieldError> {
        positive(self.duration, "duration")?;
        positive(self.output_period, "output_period")?;
        match &self.simulation {
            SimulationSpec::Continuous { rtol, atol } => {
                positive(*rtol, "simulation.rtol")?;
                positive(*atol, "simulation.atol")?;
                if self.noise.is_some() {
                    return Err((
                        "noise".into(),
                        "measurement noise needs `simulation.mode = \"sampled\"` (a continuous-time \
                         controller has no samples to corrupt)"
                            .into(),
                    ));
                }
                if self.faults.is_some() {
                    return Err((
                        "faults".into(),
                        "fault injection needs `simulation.mode = \"sampled\"` (faults act on servo \
                         ticks)"
                            .into(),
                    ));
                }
            }
            SimulationSpec::Sampled {
                rate_hz,
                max_substep,
                delay_samples,
            } => {
                positive(*rate_hz, "simulation.rate_hz")?;
                positive(*max_substep, "simulation.max_substep")?;
                if *delay_samples > 1 {
                    return Err((
                        "simulation.delay_samples".into(),
                        format!("expected 0 or 1 servo periods, got {delay_samples}"),
                    ));
                }
            }
        }
        self.plant.resolve().map_err(|m| ("plant".to_string(), m))?;
        finite_all(&self.initial.theta, "initial.theta")?;
        finite_all(&self.initial.dtheta, "initial.dtheta")?;
        let c = &self.controller;
        match c.kind {
            ControllerKind::Adaptive => {
                if c.gamma.is_none() {
                    return Err((
                        "controller.gamma".into(),
                        "required when `kind = \"adaptive\"`: 12 positive adaptation gains".into(),
                    ));
                }
                if let Some(b) = &c.parameter_bounds {
                    finite_all(&b.lower, "controller.parameter_bounds.lower")?;
                    finite_all(&b.upper, "controller.parameter_bounds.upper")?;
                    if let Some(i) = (0..12).find(|&i| b.lower[i] > b.upper[i]) {
                        return Err((
                            format!("controller.parameter_bounds.lower[{i}]"),
                            format!("expected lower ≤ upper, got {} > {}", b.lower[i], b.upper[i]),
                        ));
                    }
                    let phi0 = c.initial_estimate.unwrap_or([0.0; 12]);
                    if let Some(i) = (0..12).find(|&i| !(b.lower[i]..=b.upper[i]).contains(&phi0[i])) {
                        return Err((
                            format!("controller.initial_estimate[{i}]"),
                            format!(
                                "{} is outside controller.parameter_bounds [{}, {}]",
                                phi0[i], b.lower[i], b.upper[i]
                            ),
                        ));
                    }
                }
                if c.known_parameters.is_some() {
                    return Err((
                        "controller.known_parameters".into(),
                        "only for `kind = \"exact\"` (the adaptive controller starts from \
                         `initial_estimate`)"
                            .into(),
                    ));
                }
            }
            ControllerKind::Exact => {
                for (set, name) in [
                    (c.gamma.is_some(), "controller.gamma"),
                    (c.initial_estimate.is_some(), "controller.initial_estimate"),
                    (c.parameter_bounds.is_some(), "controller.parameter_bounds"),
                    (c.freeze_when_saturated, "controller.freeze_when_saturated"),
                ] {
                    if set {
                        return Err((name.into(), "only for `kind = \"adaptive\"`".into()));
                    }
                }
            }
        }
        if c.null_space != NullSpaceSpec::None && self.subtask == SubTaskSpec::None {
            return Err((
                "subtask".into(),
                "a null-space law other than \"none\" needs a sub-task (`kind` = \"joint_target\", \
                 \"tool_orientation\" or \"joint_limit_band\")"
                    .into(),
            ));
        }
        if let SubTaskSpec::JointTarget { joint, .. } = self.subtask {
            if !(1..=3).contains(&joint) {
                return Err(("subtask.joint".into(), format!("expected 1, 2 or 3, got {joint}")));
            }
        }
        if let TrajectorySpec::Quintic { duration, .. } = self.trajectory {
            positive(duration, "trajectory.duration")?;
        }
        crate::identification::validate_scenario_keys(self)?;
        if let Some(n) = &self.noise {
            for (v, name) in [
                (n.theta_std, "noise.theta_std"),
                (n.dtheta_std, "noise.dtheta_std"),
            ] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err((name.into(), format!("expected a finite number ≥ 0, got {v}")));
                }
            }
            if let Some(b) = n.encoder_bits {
                if !(1..=32).contains(&b) {
                    return Err((
                        "noise.encoder_bits".into(),
                        format!("expected 1..=32 bits, got {b}"),
                    ));
                }
            }
        }
        if let Some(f) = &self.faults {
            f.validate()?;
        }
        if let Some(s) = self.supervisor.as_ref().filter(|s| s.enabled) {
            s.setup(self)?;
        }
        Ok(())
    }

    /// Servo period in sampled mode, or the nominal 0.1 ms otherwise (the controller's
    /// `sample_period` is unused in continuous time).
    pub fn sample_period(&self) -> f64 {
        match self.simulation {
            SimulationSpec::Sampled { rate_hz, .. } => 1.0 / rate_hz,
            SimulationSpec::Continuous { .. } => 1e-4,
        }
    }

    /// The plant, controller configuration, sub-task and trajectory of this scenario.
    pub fn build(&self) -> Result<Built, FieldError> {
        let (geometry, params) = self.plant.resolve().map_err(|m| ("plant".to_string(), m))?;
        let mut plant = Plant::new(geometry, params);
        if let Some(f) = &self.faults {
            plant.faults = f.plant_faults();
        }
        let c = &self.controller;
        let mut spec = controller_core::ControllerSpec::<f64>::paper_adaptive(self.sample_period());
        let config = &mut spec.config;
        config.geometry = ArmGeometry {
            link_lengths: geometry.link_lengths,
            gravity: c.gravity.unwrap_or(geometry.gravity),
        };
        config.gains = Gains {
            alpha: c.alpha,
            k_r: c.k_r,
            k_s: c.k_s,
        };
        config.torque_limit = c.torque_limit;
        config.coriolis = match c.coriolis {
            CoriolisSpec::Christoffel => CoriolisForm::Christoffel,
            CoriolisSpec::Paper => CoriolisForm::Paper,
        };
        spec.model = match c.kind {
            ControllerKind::Exact => ModelKnowledge::Exact(
                c.known_parameters
                    .map(|v| DynamicParameters::from_vector(&ParameterVector::from(v)))
                    .unwrap_or(params),
            ),
            ControllerKind::Adaptive => {
                let mut a = AdaptationConfig::<f64>::paper();
                a.gamma = ParameterVector::from(c.gamma.unwrap_or([1.0; 12]));
                a.initial_estimate = ParameterVector::from(c.initial_estimate.unwrap_or([0.0; 12]));
                a.freeze_when_saturated = c.freeze_when_saturated;
                a.bounds = c.parameter_bounds.as_ref().map(|b| ParameterBounds {
                    lower: ParameterVector::from(b.lower),
                    upper: ParameterVector::from(b.upper),
                });
                ModelKnowledge::Adaptive(a)
            }
        };
        let monitored_subtask = self.monitored_subtask()?;
        if let Some(subtask) = monitored_subtask {
            spec.null_space = match c.null_space {
                NullSpaceSpec::None => NullSpaceChoice::None,
                NullSpaceSpec::Asymptotic => NullSpaceChoice::Asymptotic { subtask },
                NullSpaceSpec::Remark4 => NullSpaceChoice::Remark4 { subtask },
            };
        } else {
            spec.null_space = NullSpaceChoice::None;
        }
        AnyController::new(spec).map_err(|e| {
            let field = e.field();
            let field = match field {
                "gains.alpha" => "controller.alpha".to_string(),
                "gains.k_r" => "controller.k_r".to_string(),
                "gains.k_s" => "controller.k_s".to_string(),
                "model.gamma" => "controller.gamma".to_string(),
                "model.initial_estimate" => "controller.initial_estimate".to_string(),
                "model.parameters" => "controller.known_parameters".to_string(),
                "model.bounds" => "controller.parameter_bounds".to_string(),
                "torque_limit" => "controller.torque_limit".to_string(),
                other => other.to_string(),
            };
            (field, e.to_string())
        })?;
        let trajectory = match &self.trajectory {
            TrajectorySpec::Circle {
                center,
                radius,
                angular_rate,
                ramp_rate,
            } => AnyTrajectory::Circle(Circle {
                center: *center,
                radius: *radius,
                angular_rate: *angular_rate,
                ramp_rate: *ramp_rate,
            }),
            TrajectorySpec::Quintic {
                start,
                end,
                start_time,
                duration,
            } => AnyTrajectory::Quintic(QuinticMove {
                start: *start,
                end: *end,
                start_time: *start_time,
                duration: *duration,
            }),
            TrajectorySpec::Hold { point } => AnyTrajectory::Hold(*point),
            TrajectorySpec::Fourier {
                center,
                base_frequency,
                sine,
                cosine,
                ramp_rate,
            } => AnyTrajectory::Fourier(controller_core::identification::excitation::FourierTrajectory {
                center: *center,
                base_frequency: *base_frequency,
                sine: *sine,
                cosine: *cosine,
                ramp_rate: *ramp_rate,
            }),
        };
        Ok(Built {
            plant,
            spec,
            monitored_subtask,
            trajectory,
        })
    }

    /// The scenario's sub-task (also logged when the null-space law ignores it).
    fn monitored_subtask(&self) -> Result<Option<AnySubTask<f64>>, FieldError> {
        Ok(match &self.subtask {
            SubTaskSpec::None => None,
            SubTaskSpec::JointTarget { joint, target } => {
                let joint = match joint {
                    1 => Joint::First,
                    2 => Joint::Second,
                    _ => Joint::Third,
                };
                Some(AnySubTask::JointTarget(JointTarget {
                    joint,
                    target: *target,
                }))
            }
            SubTaskSpec::ToolOrientation { target } => {
                Some(AnySubTask::ToolOrientation(ToolOrientation { target: *target }))
            }
            SubTaskSpec::JointLimitBand { lower, upper } => {
                if lower.iter().zip(upper).any(|(l, u)| l > u) {
                    return Err((
                        "subtask.lower".into(),
                        "expected lower ≤ upper for every joint".into(),
                    ));
                }
                Some(AnySubTask::JointLimitBand(JointLimitBand {
                    lower: *lower,
                    upper: *upper,
                }))
            }
        })
    }

    /// The scenario as TOML (complete, with `base` resolved).
    pub fn to_toml(&self) -> String {
        let mut s = self.clone();
        s.base = None;
        toml::to_string(&s).unwrap_or_else(|e| format!("# cannot serialise: {e}\n"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn expect_err(text: &str) -> ScenarioError {
        match parse(text, "bad.toml") {
            Ok(_) => panic!("expected an error for:\n{text}"),
            Err(e) => e,
        }
    }

    #[test]
    fn every_builtin_parses_and_builds() {
        for (name, text) in BUILTIN {
            let s = parse(text, name).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(&s.name, name, "file name and `name` must agree");
            assert!(s.build().is_ok());
            // Round trip through the serialiser gives the same scenario.
            let again = parse(&s.to_toml(), name).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(again, Scenario { base: None, ..s });
        }
        for name in PAPER_SET {
            assert!(BUILTIN.iter().any(|(n, _)| n == name));
        }
    }

    #[test]
    fn builtins_say_what_the_issue_asks() {
        let get = |n: &str| load(n).unwrap_or_else(|e| panic!("{e}"));
        let paper_gamma = [0.1, 0.75, 1.5, 0.035, 1.1, 0.05, 40.0, 30.0, 30.0];
        for n in ["paper-set1-horizontal", "paper-set2-horizontal"] {
            let s = get(n);
            assert_eq!(s.plant.g, 0.0);
            let g = s.controller.gamma.unwrap_or_default();
            assert_eq!(&g[..9], &paper_gamma);
        }
        let s1 = get("paper-set1");
        assert_eq!(s1.controller.null_space, NullSpaceSpec::None);
        assert_eq!(s1.plant.g, 9.81);
        let s2 = get("paper-set2");
        assert_eq!(s2.controller.null_space, NullSpaceSpec::Asymptotic);
        assert_eq!(
            s2.subtask,
            SubTaskSpec::JointTarget {
                joint: 2,
                target: 1.0
            }
        );
        assert_eq!(s2.duration, 50.0);
        assert!(matches!(s2.simulation, SimulationSpec::Continuous { .. }));
        assert_eq!(get("paper-set2-emk").controller.kind, ControllerKind::Exact);
        assert_eq!(
            get("paper-set2-remark4").controller.null_space,
            NullSpaceSpec::Remark4
        );
    }

    #[test]
    fn base_overrides_only_what_it_names() {
        let s = parse(
            "base = \"paper-set2\"\nname = \"mine\"\n[controller]\nk_s = 2.0\n[simulation]\nmode = \
             \"sampled\"\nrate_hz = 5000.0\n",
            "mine.toml",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.controller.k_s, 2.0);
        assert_eq!(s.controller.k_r, [20.0; 3]);
        assert_eq!(
            s.simulation,
            SimulationSpec::Sampled {
                rate_hz: 5000.0,
                max_substep: 1e-4,
                delay_samples: 0
            }
        );
    }

    #[test]
    fn errors_name_the_file_the_field_and_what_was_expected() {
        let base = "base = \"paper-set2\"\n";
        // Wrong type.
        let e = expect_err(&format!("{base}[controller]\nk_r = [20.0, \"x\", 20.0]\n"));
        assert_eq!(e.source, "bad.toml");
        assert_eq!(e.field, "controller.k_r[1]");
        assert!(e.message.contains("expected f64"), "{e}");
        let shown = e.to_string();
        assert!(
            shown.contains("bad.toml") && shown.contains("controller.k_r[1]"),
            "{shown}"
        );
        // Wrong length.
        let e = expect_err(&format!("{base}[controller]\ngamma = [1.0, 2.0]\n"));
        assert_eq!(e.field, "controller.gamma");
        assert!(e.message.contains("length 12"), "{e}");
        // Unknown field.
        let e = expect_err(&format!("{base}[controller]\nkr = [1.0, 2.0, 3.0]\n"));
        assert_eq!(e.field, "controller.kr");
        assert!(
            e.message.contains("unknown field `kr`") && e.message.contains("k_r"),
            "{e}"
        );
        // Bad enum value.
        let e = expect_err(&format!("{base}[controller]\nkind = \"magic\"\n"));
        assert_eq!(e.field, "controller.kind");
        assert!(
            e.message.contains("exact") && e.message.contains("adaptive"),
            "{e}"
        );
        // Semantic checks.
        let e = expect_err(&format!("{base}duration = -1.0\n"));
        assert_eq!(e.field, "duration");
        assert!(e.message.contains("greater than zero"), "{e}");
        let e = expect_err(&format!("{base}[controller]\nk_r = [20.0, 0.0, 20.0]\n"));
        assert_eq!(e.field, "controller.k_r");
        let e = expect_err(&format!(
            "{base}[subtask]\nkind = \"joint_target\"\njoint = 4\ntarget = 1.0\n"
        ));
        assert_eq!(e.field, "subtask.joint");
        let e = expect_err(&format!(
            "{base}[simulation]\nmode = \"sampled\"\nrate_hz = 1000.0\ndelay_samples = 2\n"
        ));
        assert_eq!(e.field, "simulation.delay_samples");
        let e = expect_err(&format!("{base}[noise]\ntheta_std = 0.001\n"));
        assert_eq!(e.field, "noise");
        let e = expect_err(&format!("{base}[plant]\nbeta = [0.01, 0.01, 0.01]\n"));
        assert_eq!(e.field, "plant");
        assert!(e.message.contains("positive definite"), "{e}");
        // Missing field without a base.
        let e = expect_err("name = \"x\"\nduration = 1.0\n");
        assert!(e.message.contains("missing field"), "{e}");
        // Syntax error, and an unknown base.
        let e = expect_err("name = \n");
        assert!(
            e.message.contains("not valid TOML") && e.message.contains("line 1"),
            "{e}"
        );
        let e = expect_err("base = \"paper-set9\"\n");
        assert_eq!(e.field, "base");
        assert!(e.message.contains("paper-set2"), "{e}");
    }

    #[test]
    fn faults_and_bounds_parse_and_bad_values_are_named() {
        let sampled = "base = \"paper-set2-sampled-10k\"\n";
        let s = parse(
            &format!(
                "{sampled}[faults]\npayload_step = {{ time = 25.0, mass = 1.0 }}\ndropped_samples = {{ at = \
                 [1.0, 2.0], every = 1000 }}\ncorrupt_samples = [{{ time = 3.0, joint = 2, offset = 0.5 \
                 }}]\nstuck_encoder = {{ joint = 3, from = 4.0 }}\nmissed_deadlines = {{ every = 7 }}\n\
                 [controller.parameter_bounds]\nlower = [{lo}]\nupper = [{hi}]\n",
                lo = ["-1.0"; 12].join(", "),
                hi = ["100.0"; 12].join(", "),
            ),
            "f.toml",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let f = s.faults.clone().unwrap_or_default();
        assert_eq!(f.corrupt_samples.len(), 1);
        assert_eq!(f.missed_deadlines.and_then(|m| m.every), Some(7));
        assert!(s.build().is_ok_and(|b| matches!(
            b.spec.model,
            ModelKnowledge::Adaptive(a) if a.bounds.is_some()
        )));
        let again = parse(&s.to_toml(), "again").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(again, Scenario { base: None, ..s });
        for (text, field) in [
            (
                "base = \"paper-set2\"\n[faults]\nstuck_encoder = { joint = 1, from = 1.0 }\n".to_string(),
                "faults",
            ),
            (
                format!("{sampled}[faults]\ncorrupt_samples = [{{ time = 1.0, joint = 4, offset = 0.1 }}]\n"),
                "faults.corrupt_samples[0].joint",
            ),
            (
                format!("{sampled}[faults]\npayload_step = {{ time = -1.0, mass = 1.0 }}\n"),
                "faults.payload_step.time",
            ),
            (
                format!("{sampled}[faults]\nmissed_deadlines = {{ every = 0 }}\n"),
                "faults.missed_deadlines.every",
            ),
            (format!("{sampled}[faults]\nstuck = 1\n"), "faults.stuck"),
            (
                format!(
                    "{sampled}[controller.parameter_bounds]\nlower = [{}]\nupper = [{}]\n",
                    ["1.0"; 12].join(", "),
                    ["2.0"; 12].join(", ")
                ),
                "controller.initial_estimate[0]",
            ),
            (
                format!(
                    "{sampled}[controller.parameter_bounds]\nlower = [{}]\nupper = [-1.0, {}]\n",
                    ["0.0"; 12].join(", "),
                    ["2.0"; 11].join(", ")
                ),
                "controller.parameter_bounds.lower[0]",
            ),
        ] {
            let e = expect_err(&text);
            assert_eq!(e.field, field, "{e}");
        }
    }

    #[test]
    fn wall_push_and_torque_loss_parse_into_the_plant_and_bad_values_are_named() {
        let sampled = "base = \"paper-set2-sampled-10k\"\n";
        let s = parse(
            &format!(
                "{sampled}[faults.collision]\ntime = 12.0\npoint = [0.58, 0.0]\nnormal = [-0.7071, 0.7071]\n\
                 stiffness = 1e5\ndamping = 50.0\n[faults.external_force]\ntime = 5.0\nduration = 0.1\n\
                 force = [0.0, -20.0]\n[faults.torque_loss]\njoint = 2\ntime = 5.0\nfraction = 0.3\n"
            ),
            "f.toml",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let plant = s.build().unwrap_or_else(|(f, m)| panic!("{f}: {m}")).plant;
        let wall = plant.faults.wall.unwrap_or_else(|| panic!("no wall"));
        assert!(
            (wall.normal[0].hypot(wall.normal[1]) - 1.0).abs() < 1e-15,
            "normalised"
        );
        assert_eq!(
            (wall.point, wall.stiffness, wall.damping, wall.time),
            ([0.58, 0.0], 1e5, 50.0, 12.0)
        );
        let push = plant.faults.force_pulse.unwrap_or_else(|| panic!("no push"));
        assert_eq!((push.time, push.duration, push.force), (5.0, 0.1, [0.0, -20.0]));
        let loss = plant
            .faults
            .torque_loss
            .unwrap_or_else(|| panic!("no torque loss"));
        assert_eq!((loss.joint, loss.time, loss.fraction), (Joint::Second, 5.0, 0.3));
        let again = parse(&s.to_toml(), "again").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(again, Scenario { base: None, ..s });
        let wall = "[faults.collision]\ntime = 1.0\npoint = [0.6, 0.0]\nstiffness = 1e4\ndamping = 0.0\n";
        let push = "[faults.external_force]\ntime = 1.0\n";
        let loss = "[faults.torque_loss]\n";
        for (text, field) in [
            (format!("{sampled}{wall}normal = [1.0, 1.0]\n"), "faults.collision.normal"),
            (format!("{sampled}{wall}normal = [0.0]\n"), "faults.collision.normal"),
            (format!("{sampled}{wall}"), "faults.collision"),
            (
                format!("{sampled}[faults.collision]\ntime = -1.0\npoint = [0.6, 0.0]\nnormal = [1.0, 0.0]\nstiffness = 1e4\ndamping = 0.0\n"),
                "faults.collision.time",
            ),
            (
                format!("{sampled}[faults.collision]\ntime = 1.0\npoint = [0.6, 0.0]\nnormal = [1.0, 0.0]\nstiffness = 0.0\ndamping = 0.0\n"),
                "faults.collision.stiffness",
            ),
            (
                format!("{sampled}[faults.collision]\ntime = 1.0\npoint = [0.6, 0.0]\nnormal = [1.0, 0.0]\nstiffness = 1e4\ndamping = -1.0\n"),
                "faults.collision.damping",
            ),
            (
                format!("{sampled}[faults.collision]\ntime = 1.0\npoint = [0.6, 0.0]\nnormal = [1.0, 0.0]\nstiffness = 1e4\ndamping = 0.0\nmass = 1.0\n"),
                "faults.collision.mass",
            ),
            (format!("{sampled}{push}duration = 0.0\nforce = [1.0, 0.0]\n"), "faults.external_force.duration"),
            (format!("{sampled}{push}duration = 0.1\nforce = [1.0, nan]\n"), "faults.external_force.force"),
            (format!("{sampled}{loss}joint = 4\ntime = 1.0\nfraction = 0.3\n"), "faults.torque_loss.joint"),
            (format!("{sampled}{loss}joint = 1\ntime = 1.0\nfraction = 1.5\n"), "faults.torque_loss.fraction"),
            (format!("{sampled}{loss}joint = 1\ntime = inf\nfraction = 0.5\n"), "faults.torque_loss.time"),
        ] {
            let e = expect_err(&text);
            assert_eq!(e.field, field, "{e}");
        }
    }

    #[test]
    fn a_file_without_a_name_is_named_after_the_file_not_its_base() {
        let s = parse(
            "base = \"paper-set2\"\n[controller]\nk_s = 2.0\n",
            "dir/my-run.toml",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.name, "my-run");
        let dir = std::env::temp_dir().join(format!("host-sim-scenario-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        let path = dir.join("slower-subtask.toml");
        std::fs::write(&path, "base = \"paper-set2\"\n[controller]\nk_s = 1.0\n")
            .unwrap_or_else(|e| panic!("{e}"));
        let loaded = load(&path.display().to_string()).unwrap_or_else(|e| panic!("{e}"));
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(loaded.name, "slower-subtask");
        // A name given wins; built-ins keep theirs.
        let named = parse("base = \"paper-set2\"\nname = \"mine\"\n", "dir/other.toml")
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(named.name, "mine");
        assert_eq!(
            load("paper-set2").map(|s| s.name).ok().as_deref(),
            Some("paper-set2")
        );
    }

    #[test]
    fn missing_files_are_reported_with_the_builtin_names() {
        let e = match load("/nonexistent/scenario.toml") {
            Ok(_) => panic!("must fail"),
            Err(e) => e,
        };
        assert!(e.to_string().contains("/nonexistent/scenario.toml"));
        assert!(e.message.contains("paper-set1"));
    }
}
