//! Scenarios: everything one run needs, as a TOML file a user can copy and edit.
//!
//! The controller (`[controller]`), the trajectory and a monitored sub-task are
//! controller-core's own configuration types ([`ControllerSpec`], [`AnyTrajectory`],
//! [`AnySubTask`]), deserialised straight from the file: every setting of the controller is
//! a key, spelt as in the core, and a value the core refuses is reported under the key's path
//! with the core's words. The simulation mode, the true arm, the initial state, noise and
//! faults are host-sim's own tables.
//!
//! The built-in scenarios are TOML files in `host-sim/scenarios/`, compiled into the binary.
//! A file may start with `base = "<built-in name>"` and then override only what it changes
//! (built-ins do so too): tables are merged key by key, except that a table choosing another
//! variant of a choice (another `model`, `null_space`, `subtask` or `trajectory`, or another
//! simulation `mode`) replaces the base's table whole.

use crate::faults::FaultSpec;
use crate::plant::ArmParams;
use crate::supervision::SupervisorSpec;
use controller_core::plant::Plant;
use controller_core::{
    AnyController, AnySubTask, AnyTrajectory, ConfigError, ControllerSpec, ExactModel, ModelKnowledge,
    ParameterLaw, SubTask,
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
    /// One line saying what the run shows (default empty).
    #[serde(default)]
    pub description: String,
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
    /// x_d(t).
    pub trajectory: AnyTrajectory<f64>,
    /// The controller as controller-core builds it (`AnyController::new`): its numbers
    /// (`config`), where φ comes from (`model`) and the null-space law with its sub-task
    /// (`null_space`). In sampled data the servo period is `config.sample_period`.
    pub controller: ControllerSpec<f64>,
    /// A sub-task logged (CSV column `y_s`) although the null-space law is `none` (default:
    /// none; with a law, y_s is the law's own sub-task).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub monitor: Option<Monitor>,
    /// Sensor noise and quantisation (sampled-data mode only; default: exact measurements).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseSpec>,
    /// Injected faults (sampled-data mode only; default: none); see [`crate::faults`].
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
    /// The paper's setting: the law inside the ODE, φ̂ part of the state, Dormand–Prince 5(4)
    /// (the controller's `sample_period` is not used).
    Continuous {
        /// Relative tolerance of the error control (default 1e-9).
        #[serde(default = "default_rtol")]
        rtol: f64,
        /// Absolute tolerance of the error control (default 1e-10).
        #[serde(default = "default_atol")]
        atol: f64,
    },
    /// The firmware's setting: τ held over each servo period `controller.config.sample_period`,
    /// φ̂ updated by `Controller::step`.
    Sampled {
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

/// What is logged besides the law's own quantities.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Monitor {
    /// y_s(θ) for the CSV column `y_s` and the y_s metrics.
    pub subtask: AnySubTask<f64>,
}

/// Measurement imperfections (sampled-data mode).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    /// Standard deviation of white Gaussian noise on θ, rad (default 0).
    #[serde(default)]
    pub theta_std: f64,
    /// Standard deviation of white Gaussian noise on θ̇, rad/s (default 0).
    #[serde(default)]
    pub dtheta_std: f64,
    /// Encoder resolution in bits per turn: θ is rounded to multiples of 2π/2^bits
    /// (default: not rounded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoder_bits: Option<u32>,
    /// Seed of the noise generator (default 0).
    #[serde(default)]
    pub seed: u64,
}

/// A scenario that could not be loaded: where, which field, what was expected.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScenarioError {
    /// File name or `built-in <name>`.
    pub source: String,
    /// Dotted path of the field (`controller.config.gains.k_r[1]`), or empty for the whole
    /// file.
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
        "excite-composite",
        include_str!("../scenarios/excite-composite.toml"),
    ),
    (
        "excite-composite-payload",
        include_str!("../scenarios/excite-composite-payload.toml"),
    ),
    ("composite-set2", include_str!("../scenarios/composite-set2.toml")),
    (
        "composite-set2-gradient",
        include_str!("../scenarios/composite-set2-gradient.toml"),
    ),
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

/// Keys whose table holds one variant of a choice (an externally tagged enum: a single key
/// naming the variant). An override naming another variant replaces the base's table.
const CHOICES: &[&str] = &["model", "null_space", "subtask", "trajectory"];

/// How deep `base` may chain (a built-in based on a built-in based on …).
const MAX_BASE_DEPTH: usize = 8;

/// Loads a built-in scenario by name or a TOML file by path.
pub fn load(name_or_path: &str) -> Result<Scenario, ScenarioError> {
    if let Some((_, text)) = BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
        return parse(text, &format!("built-in `{name_or_path}`"));
    }
    let path = Path::new(name_or_path);
    if !path.exists() {
        return Err(ScenarioError {
            source: name_or_path.to_string(),
            field: String::new(),
            message: format!(
                "no such file, and not a built-in scenario (built-ins: {})",
                builtin_names()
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

fn builtin_names() -> String {
    BUILTIN.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
}

/// Parses scenario TOML, resolves its `base` and checks it, the controller by
/// controller-core's own validation; `source` names the file in error messages, and a
/// `*.toml` source without a `name` key gives the run its file's stem as name.
pub fn parse(text: &str, source: &str) -> Result<Scenario, ScenarioError> {
    let err = |field: &str, message: String| ScenarioError {
        source: source.to_string(),
        field: field.to_string(),
        message,
    };
    let table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| err("", format!("not valid TOML: {e}")))?;
    // A file without a `name` is named after the file, not after its base (whose output
    // files it would overwrite).
    let unnamed = !table.contains_key("name");
    let mut table = resolve_base(table, 0).map_err(|message| err("base", message))?;
    let path = Path::new(source);
    if let (true, Some(stem)) = (
        unnamed && path.extension().is_some_and(|e| e == "toml"),
        path.file_stem().and_then(|s| s.to_str()),
    ) {
        table.insert("name".into(), toml::Value::String(stem.to_string()));
    }
    let scenario: Scenario = serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
        let path = e.path().to_string();
        let field = if path == "." { String::new() } else { path };
        err(&field, e.into_inner().message().to_string())
    })?;
    scenario
        .validate()
        .map_err(|(field, message)| err(&field, message))?;
    Ok(scenario)
}

/// `table` with its `base` (recursively) merged under it, and the `base` key removed.
fn resolve_base(mut table: toml::Table, depth: usize) -> Result<toml::Table, String> {
    let Some(base) = table.remove("base") else {
        return Ok(table);
    };
    let name = base
        .as_str()
        .ok_or("expected the name of a built-in scenario (a string)")?;
    let (_, text) = BUILTIN.iter().find(|(n, _)| *n == name).ok_or_else(|| {
        format!(
            "`{name}` is not a built-in scenario (expected one of: {})",
            builtin_names()
        )
    })?;
    if depth >= MAX_BASE_DEPTH {
        return Err(format!("`{name}`: more than {MAX_BASE_DEPTH} bases in a chain"));
    }
    let base_table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| format!("built-in `{name}` is not valid TOML: {e}"))?;
    let mut merged = resolve_base(base_table, depth + 1)?;
    merge(&mut merged, table);
    Ok(merged)
}

/// Deep merge of `over` into `base`. A table that picks another variant of a choice
/// ([`CHOICES`], or another `mode`) replaces the base's table instead of merging into it.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => {
                let single_key = |t: &toml::Table| (t.len() == 1).then(|| t.keys().next().cloned()).flatten();
                let other_variant = CHOICES.contains(&key.as_str()) && single_key(b) != single_key(&o);
                let other_mode = o.get("mode").is_some_and(|m| b.get("mode") != Some(m));
                if other_variant || other_mode {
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
    /// The true arm, with the faults of the world.
    pub plant: Plant<f64>,
    /// The controller (its `config.sample_period` is the servo period in sampled mode).
    pub spec: ControllerSpec<f64>,
    /// The sub-task logged as y_s: the null-space law's, else the scenario's `monitor`.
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

/// A value controller-core refused, under the scenario path `under` of the part that
/// checked it (the core names a field from that part down: `gains.k_r` in a
/// `ControllerConfig`, `model.gamma` in a `ControllerSpec`, `subtask.target` in a
/// null-space law or a `monitor`).
fn refused(under: &str, e: ConfigError) -> FieldError {
    let field = e.field();
    let text = e.to_string();
    let message = text.strip_prefix(&format!("{field}: ")).unwrap_or(&text);
    (format!("{under}.{field}"), message.to_string())
}

/// The name serde gives an externally tagged enum's variant (`asymptotic`), for field paths.
fn variant_name<V: Serialize>(value: &V) -> String {
    match toml::Value::try_from(value) {
        Ok(toml::Value::String(s)) => s,
        Ok(toml::Value::Table(t)) => t.keys().next().cloned().unwrap_or_default(),
        _ => String::new(),
    }
}

impl Scenario {
    /// Checks every value: the scenario's own ones here, the controller's by controller-core
    /// (`ControllerConfig::validate`, the parameter law's and the sub-task's `validate`, then
    /// `AnyController::new` as the simulation builds it); returns (field, message).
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
                max_substep,
                delay_samples,
            } => {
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
        if let AnyTrajectory::Quintic(q) = &self.trajectory {
            positive(
                q.duration,
                &format!("trajectory.{}.duration", variant_name(&self.trajectory)),
            )?;
        }
        self.validate_controller()?;
        if let Some(m) = &self.monitor {
            m.subtask.validate().map_err(|e| refused("monitor", e))?;
            if self
                .controller
                .null_space
                .subtask()
                .is_some_and(|s| *s != m.subtask)
            {
                return Err((
                    "monitor.subtask".into(),
                    "the null-space law's own sub-task is the one logged; `monitor` is for \
                     `null_space = \"none\"` (or must name the law's sub-task)"
                        .into(),
                ));
            }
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

    /// The controller, checked part by part so that each error is placed under its part's
    /// path, in the order `Controller::new` checks them.
    fn validate_controller(&self) -> Result<(), FieldError> {
        let spec = &self.controller;
        spec.config
            .validate()
            .map_err(|e| refused("controller.config", e))?;
        match &spec.model {
            ModelKnowledge::Adaptive(a) => a.validate(),
            ModelKnowledge::Exact(p) => ExactModel::new(p).validate(),
            ModelKnowledge::Composite {
                adaptation,
                prediction,
            } => {
                // Γ's errors name `model.gamma`; here Γ is under `composite.adaptation`.
                adaptation.validate().map_err(|e| {
                    let (field, message) = refused("controller", e);
                    let inner = field.trim_start_matches("controller.model.");
                    (format!("controller.model.composite.adaptation.{inner}"), message)
                })?;
                prediction.validate_with(adaptation)
            }
        }
        .map_err(|e| refused("controller", e))?;
        if let Some(s) = spec.null_space.subtask() {
            let law = format!("controller.null_space.{}", variant_name(&spec.null_space));
            s.validate().map_err(|e| refused(&law, e))?;
        }
        AnyController::new(*spec).map_err(|e| refused("controller", e))?;
        Ok(())
    }

    /// The servo rate 1 / `controller.config.sample_period` in sampled-data mode, Hz.
    pub fn rate_hz(&self) -> Option<f64> {
        match self.simulation {
            SimulationSpec::Sampled { .. } => Some(1.0 / self.controller.config.sample_period),
            SimulationSpec::Continuous { .. } => None,
        }
    }

    /// The plant, controller, logged sub-task and trajectory of this scenario.
    pub fn build(&self) -> Result<Built, FieldError> {
        let (geometry, params) = self.plant.resolve().map_err(|m| ("plant".to_string(), m))?;
        let mut plant = Plant::new(geometry, params);
        if let Some(f) = &self.faults {
            plant.faults = f.plant_faults();
        }
        let monitored_subtask = self
            .controller
            .null_space
            .subtask()
            .copied()
            .or(self.monitor.as_ref().map(|m| m.subtask));
        Ok(Built {
            plant,
            spec: self.controller,
            monitored_subtask,
            trajectory: self.trajectory,
        })
    }

    /// The scenario as TOML: complete, every setting written out, `base` resolved.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# cannot serialise: {e}\n"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller_core::{
        DynamicParameters, Joint, JointLimitBand, JointTarget, NullSpaceChoice, ParameterBounds,
        ParameterVector, QuinticMove, ToolOrientation,
    };

    fn expect_err(text: &str) -> ScenarioError {
        match parse(text, "bad.toml") {
            Ok(_) => panic!("expected an error for:\n{text}"),
            Err(e) => e,
        }
    }

    fn ok(text: &str) -> Scenario {
        parse(text, "ok.toml").unwrap_or_else(|e| panic!("{e}"))
    }

    fn get(name: &str) -> Scenario {
        load(name).unwrap_or_else(|e| panic!("{e}"))
    }

    fn joint_target(joint: Joint, target: f64) -> AnySubTask<f64> {
        AnySubTask::JointTarget(JointTarget { joint, target })
    }

    #[test]
    fn every_builtin_parses_builds_and_shows_as_toml_that_parses_back_to_it() {
        for (name, text) in BUILTIN {
            let s = parse(text, name).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(&s.name, name, "file name and `name` must agree");
            assert!(s.build().is_ok());
            let shown = s.to_toml();
            assert!(!shown.lines().any(|l| l.starts_with("base ")), "{shown}");
            let again = parse(&shown, name).unwrap_or_else(|e| panic!("{name}: {e}\n{shown}"));
            assert_eq!(again, s, "{name}");
        }
        for name in PAPER_SET {
            assert!(BUILTIN.iter().any(|(n, _)| n == name));
        }
    }

    #[test]
    fn shown_toml_writes_out_every_setting_of_the_controller() {
        let shown = get("paper-set2").to_toml();
        for key in [
            "[controller.config]",
            "coriolis = \"christoffel\"",
            "subtask_threshold = ",
            "sample_period = ",
            "[controller.config.geometry]",
            "[controller.config.gains]",
            "[controller.config.singularity]",
            "det_threshold = ",
            "max_damping = ",
            "[controller.config.limits]",
            "joint_velocity = ",
            "desired_acceleration = ",
            "[controller.model.adaptive]",
            "freeze_when_saturated = false",
            "[controller.null_space.asymptotic.subtask.joint_target]",
            "[trajectory.circle]",
        ] {
            assert!(shown.contains(key), "`{key}` missing from\n{shown}");
        }
    }

    #[test]
    fn builtins_are_what_their_names_say() {
        let paper_gamma = [0.1, 0.75, 1.5, 0.035, 1.1, 0.05, 40.0, 30.0, 30.0];
        for n in ["paper-set1-horizontal", "paper-set2-horizontal"] {
            let s = get(n);
            assert_eq!(s.plant.g, 0.0);
            assert_eq!(s.controller.config.geometry.gravity, 0.0, "{n}");
            let ModelKnowledge::Adaptive(a) = s.controller.model else {
                panic!("{n} is adaptive")
            };
            assert_eq!(&a.gamma.as_slice()[..9], &paper_gamma);
        }
        let s1 = get("paper-set1");
        assert_eq!(s1.controller.null_space, NullSpaceChoice::None);
        assert_eq!(s1.plant.g, 9.81);
        assert_eq!(
            s1.build().ok().and_then(|b| b.monitored_subtask),
            Some(joint_target(Joint::Second, 1.0))
        );
        let s2 = get("paper-set2");
        assert_eq!(
            s2.controller.null_space,
            NullSpaceChoice::Asymptotic {
                subtask: joint_target(Joint::Second, 1.0)
            }
        );
        assert_eq!(s2.duration, 50.0);
        assert_eq!(s2.monitor, None);
        assert!(matches!(s2.simulation, SimulationSpec::Continuous { .. }));
        // The exact-model controller knows the true φ.
        let emk = get("paper-set2-emk");
        let (_, true_phi) = emk.plant.resolve().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(emk.controller.model, ModelKnowledge::Exact(true_phi));
        assert!(matches!(
            get("paper-set2-remark4").controller.null_space,
            NullSpaceChoice::Remark4 { .. }
        ));
        assert_eq!(get("paper-set2-sampled-10k").rate_hz(), Some(10_000.0));
        assert_eq!(get("paper-set2-sampled-1k").rate_hz(), Some(1_000.0));
        assert_eq!(s2.rate_hz(), None);
    }

    #[test]
    fn base_overrides_only_what_it_names() {
        let s = ok(
            "base = \"paper-set2\"\nname = \"mine\"\n[controller.config.gains]\nk_s = 2.0\n\
                    [simulation]\nmode = \"sampled\"\n",
        );
        assert_eq!(s.controller.config.gains.k_s, 2.0);
        assert_eq!(s.controller.config.gains.k_r, [20.0; 3]);
        assert_eq!(
            s.simulation,
            SimulationSpec::Sampled {
                max_substep: 1e-4,
                delay_samples: 0
            }
        );
        // One key of a variant's table merges into the base's variant.
        let s = ok("base = \"paper-set2\"\n[controller.model.adaptive]\nfreeze_when_saturated = true\n");
        let ModelKnowledge::Adaptive(a) = s.controller.model else {
            panic!("still adaptive")
        };
        assert!(a.freeze_when_saturated);
        assert_eq!(a.gamma[6], 40.0);
        // Bases chain: saturation-windup → paper-set2-sampled-10k → paper-set2.
        let s = get("saturation-windup");
        assert_eq!(s.controller.config.torque_limit, [33.0, 20.0, 10.0]);
        assert_eq!(s.rate_hz(), Some(10_000.0));
        assert_eq!(s.trajectory, get("paper-set2").trajectory);
    }

    #[test]
    fn an_override_naming_another_variant_replaces_the_base_table() {
        let base = "base = \"paper-set2\"\n";
        let p = DynamicParameters::<f64>::paper();
        let exact = ok(&format!(
            "{base}[controller.model.exact]\nbeta = {:?}\np = {:?}\nfriction = {:?}\ngravity_moment = {:?}\n",
            p.beta, p.p, p.friction, p.gravity_moment
        ));
        assert_eq!(exact.controller.model, ModelKnowledge::Exact(p));
        let none = ok(&format!("{base}[controller]\nnull_space = \"none\"\n"));
        assert_eq!(none.controller.null_space, NullSpaceChoice::None);
        let band = ok(&format!(
            "{base}[controller.null_space.asymptotic.subtask.joint_limit_band]\nlower = [-1.0, 0.0, 0.0]\n\
             upper = [1.0, 2.0, 2.0]\n"
        ));
        assert_eq!(
            band.controller.null_space.subtask(),
            Some(&AnySubTask::JointLimitBand(JointLimitBand {
                lower: [-1.0, 0.0, 0.0],
                upper: [1.0, 2.0, 2.0]
            }))
        );
        let remark4 = ok(&format!(
            "{base}[controller.null_space.remark4.subtask.tool_orientation]\ntarget = 1.5\n"
        ));
        assert_eq!(
            remark4.controller.null_space,
            NullSpaceChoice::Remark4 {
                subtask: AnySubTask::ToolOrientation(ToolOrientation { target: 1.5 })
            }
        );
        let hold = ok(&format!("{base}[trajectory]\nhold = [0.5, 0.6]\n"));
        assert_eq!(hold.trajectory, AnyTrajectory::Hold([0.5, 0.6]));
        let quintic = ok(&format!(
            "{base}[trajectory.quintic]\nstart = [0.5, 0.5]\nend = [0.4, 0.6]\nstart_time = 1.0\nduration = 2.0\n"
        ));
        assert_eq!(
            quintic.trajectory,
            AnyTrajectory::Quintic(QuinticMove {
                start: [0.5, 0.5],
                end: [0.4, 0.6],
                start_time: 1.0,
                duration: 2.0
            })
        );
        let continuous = ok("base = \"paper-set2-sampled-10k\"\n[simulation]\nmode = \"continuous\"\n");
        assert_eq!(
            continuous.simulation,
            SimulationSpec::Continuous {
                rtol: 1e-9,
                atol: 1e-10
            }
        );
    }

    #[test]
    fn errors_name_the_file_the_toml_field_and_what_was_expected() {
        let base = "base = \"paper-set2\"\n";
        // Wrong type.
        let e = expect_err(&format!(
            "{base}[controller.config.gains]\nk_r = [20.0, \"x\", 20.0]\n"
        ));
        assert_eq!(e.source, "bad.toml");
        assert_eq!(e.field, "controller.config.gains.k_r[1]");
        assert_eq!(e.message, "invalid type: string \"x\", expected f64");
        let shown = e.to_string();
        assert!(
            shown.contains("bad.toml") && shown.contains("controller.config.gains.k_r[1]"),
            "{shown}"
        );
        // Wrong length.
        let e = expect_err(&format!("{base}[controller.config.gains]\nk_r = [20.0, 20.0]\n"));
        assert_eq!(e.field, "controller.config.gains.k_r");
        assert!(e.message.contains("expected an array of length 3"), "{e}");
        let e = expect_err(&format!(
            "{base}[controller.model.adaptive]\ngamma = [1.0, 2.0]\n"
        ));
        assert_eq!(e.field, "controller.model.adaptive.gamma");
        assert!(e.message.contains("invalid length 2"), "{e}");
        // Unknown field.
        let e = expect_err(&format!(
            "{base}[controller.config.gains]\nkr = [1.0, 2.0, 3.0]\n"
        ));
        assert_eq!(e.field, "controller.config.gains.kr");
        assert!(
            e.message.contains("unknown field `kr`") && e.message.contains("k_r"),
            "{e}"
        );
        // Bad variant names, at any depth.
        let e = expect_err(&format!("{base}[controller.model.magic]\ngamma = 1.0\n"));
        assert_eq!(e.field, "controller.model");
        assert!(
            e.message.contains("unknown variant `magic`") && e.message.contains("adaptive"),
            "{e}"
        );
        let e = expect_err(&format!(
            "{base}[controller.null_space.asymptotic.subtask.joint_targte]\njoint = 2\ntarget = 1.0\n"
        ));
        assert_eq!(e.field, "controller.null_space.asymptotic.subtask");
        assert!(e.message.contains("`joint_target`"), "{e}");
        let e = expect_err(&format!(
            "{base}[controller.null_space.asymptotic.subtask.joint_target]\njoint = 4\n"
        ));
        assert_eq!(
            e.field,
            "controller.null_space.asymptotic.subtask.joint_target.joint"
        );
        assert!(e.message.contains("1, 2 or 3"), "{e}");
        // Host-sim's own checks.
        let e = expect_err(&format!("{base}duration = -1.0\n"));
        assert_eq!(e.field, "duration");
        assert!(e.message.contains("greater than zero"), "{e}");
        let e = expect_err(&format!(
            "{base}[simulation]\nmode = \"sampled\"\ndelay_samples = 2\n"
        ));
        assert_eq!(e.field, "simulation.delay_samples");
        let e = expect_err(&format!("{base}[noise]\ntheta_std = 0.001\n"));
        assert_eq!(e.field, "noise");
        let e = expect_err(&format!("{base}[plant]\nbeta = [0.01, 0.01, 0.01]\n"));
        assert_eq!(e.field, "plant");
        assert!(e.message.contains("positive definite"), "{e}");
        let e = expect_err(&format!("{base}[trajectory.quintic]\nstart = [0.5, 0.5]\nend = [0.4, 0.6]\nstart_time = 1.0\nduration = 0.0\n"));
        assert_eq!(e.field, "trajectory.quintic.duration");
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
    fn values_the_core_refuses_carry_its_field_name_under_the_scenario_path() {
        let base = "base = \"paper-set2\"\n";
        let zeros = ["0.0"; 12].join(", ");
        for (text, field, words) in [
            (
                format!("{base}[controller.config.gains]\nk_r = [20.0, 0.0, 20.0]\n"),
                "controller.config.gains.k_r",
                "greater than zero",
            ),
            (
                format!("{base}[controller.config.limits]\njoint_angle = 1e9\n"),
                "controller.config.limits.joint_angle",
                "inconsistent",
            ),
            (
                format!("{base}[controller.config.singularity]\nmax_damping = -1.0\n"),
                "controller.config.singularity.max_damping",
                "greater than zero",
            ),
            (
                format!("{base}[controller.config.geometry]\nlink_lengths = [0.4, 0.0, 0.3]\n"),
                "controller.config.geometry.link_lengths",
                "greater than zero",
            ),
            (
                format!("{base}[controller.config]\nsample_period = 0.0\n"),
                "controller.config.sample_period",
                "greater than zero",
            ),
            (
                format!("{base}[controller.model.adaptive]\ngamma = [-1.0, {}]\n", ["1.0"; 11].join(", ")),
                "controller.model.gamma",
                "not negative",
            ),
            (
                format!(
                    "{base}[controller.model.adaptive.bounds]\nlower = [{zeros}]\nupper = [-1.0, {}]\n",
                    ["2.0"; 11].join(", ")
                ),
                "controller.model.bounds",
                "inconsistent",
            ),
            (
                format!(
                    "{base}[controller.model.adaptive.bounds]\nlower = [{}]\nupper = [{}]\n",
                    ["1.0"; 12].join(", "),
                    ["2.0"; 12].join(", ")
                ),
                "controller.model.initial_estimate",
                "inconsistent",
            ),
            (
                format!("{base}[controller.model.exact]\nbeta = [1.0, 1.0, nan]\np = [0.0, 0.0, 0.0]\nfriction = [0.0, 0.0, 0.0]\ngravity_moment = [0.0, 0.0, 0.0]\n"),
                "controller.model.parameters",
                "finite",
            ),
            (
                format!("{base}[controller.null_space.asymptotic.subtask.joint_target]\ntarget = inf\n"),
                "controller.null_space.asymptotic.subtask.target",
                "finite",
            ),
            (
                format!(
                    "{base}[controller.null_space.remark4.subtask.joint_limit_band]\nlower = [1.0, 0.0, 0.0]\n\
                     upper = [0.0, 1.0, 1.0]\n"
                ),
                "controller.null_space.remark4.subtask.lower",
                "inconsistent",
            ),
            (
                "base = \"paper-set1\"\n[monitor.subtask.tool_orientation]\ntarget = nan\n".to_string(),
                "monitor.subtask.target",
                "finite",
            ),
        ] {
            let e = expect_err(&text);
            assert_eq!(e.field, field, "{e}");
            assert!(e.message.contains(words), "{e}");
            assert!(!e.message.starts_with(field), "the path is said once: {e}");
        }
    }

    #[test]
    fn a_monitor_beside_a_law_must_be_the_laws_own_subtask() {
        let e =
            expect_err("base = \"paper-set2\"\n[monitor.subtask.joint_target]\njoint = 3\ntarget = 0.0\n");
        assert_eq!(e.field, "monitor.subtask");
        let same = ok("base = \"paper-set2\"\n[monitor.subtask.joint_target]\njoint = 2\ntarget = 1.0\n");
        assert_eq!(
            same.build().ok().and_then(|b| b.monitored_subtask),
            Some(joint_target(Joint::Second, 1.0))
        );
        // Set 1 with the law switched on keeps its (identical) monitor.
        let s = ok(
            "base = \"paper-set1\"\n[controller.null_space.asymptotic.subtask.joint_target]\njoint = 2\n\
             target = 1.0\n",
        );
        assert!(s.monitor.is_some());
    }

    #[test]
    fn faults_and_bounds_parse_and_bad_values_are_named() {
        let sampled = "base = \"paper-set2-sampled-10k\"\n";
        let s = ok(&format!(
            "{sampled}[faults]\npayload_step = {{ time = 25.0, mass = 1.0 }}\ndropped_samples = {{ at = \
             [1.0, 2.0], every = 1000 }}\ncorrupt_samples = [{{ time = 3.0, joint = 2, offset = 0.5 \
             }}]\nstuck_encoder = {{ joint = 3, from = 4.0 }}\nmissed_deadlines = {{ every = 7 }}\n\
             [controller.model.adaptive.bounds]\nlower = [{lo}]\nupper = [{hi}]\n",
            lo = ["-1.0"; 12].join(", "),
            hi = ["100.0"; 12].join(", "),
        ));
        let f = s.faults.clone().unwrap_or_default();
        assert_eq!(f.corrupt_samples.len(), 1);
        assert_eq!(f.missed_deadlines.and_then(|m| m.every), Some(7));
        assert!(s.build().is_ok_and(|b| matches!(
            b.spec.model,
            ModelKnowledge::Adaptive(a) if a.bounds == Some(ParameterBounds {
                lower: ParameterVector::repeat(-1.0),
                upper: ParameterVector::repeat(100.0),
            })
        )));
        let again = parse(&s.to_toml(), "again").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(again, s);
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
        ] {
            let e = expect_err(&text);
            assert_eq!(e.field, field, "{e}");
        }
    }

    #[test]
    fn wall_push_and_torque_loss_parse_into_the_plant_and_bad_values_are_named() {
        let sampled = "base = \"paper-set2-sampled-10k\"\n";
        let s = ok(&format!(
            "{sampled}[faults.collision]\ntime = 12.0\npoint = [0.58, 0.0]\nnormal = [-0.7071, 0.7071]\n\
             stiffness = 1e5\ndamping = 50.0\n[faults.external_force]\ntime = 5.0\nduration = 0.1\n\
             force = [0.0, -20.0]\n[faults.torque_loss]\njoint = 2\ntime = 5.0\nfraction = 0.3\n"
        ));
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
        assert_eq!(again, s);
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
            "base = \"paper-set2\"\n[controller.config.gains]\nk_s = 2.0\n",
            "dir/my-run.toml",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.name, "my-run");
        let dir = std::env::temp_dir().join(format!("host-sim-scenario-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        let path = dir.join("slower-subtask.toml");
        std::fs::write(
            &path,
            "base = \"paper-set2\"\n[controller.config.gains]\nk_s = 1.0\n",
        )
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
    fn the_readme_example_parses_to_what_it_says() {
        let readme = include_str!("../../README.md");
        let start = readme
            .find("```toml\nbase = ")
            .unwrap_or_else(|| panic!("no scenario example in the README"));
        let text = readme[start + 8..].split("```").next().unwrap_or_default();
        let s = parse(text, "my-run.toml").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.name, "my-run");
        assert_eq!(s.rate_hz(), Some(8000.0));
        assert_eq!(s.controller.config.gains.k_s, 2.0);
        let (_, true_phi) = s.plant.resolve().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.controller.model, ModelKnowledge::Exact(true_phi));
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
