//! The `[supervisor]` table of a scenario: whether `controller_core::supervision` runs, its
//! thresholds, observer gain and limits, and the reactions (`[supervisor.reactions]`). Every
//! number defaults to the core's `SupervisorConfig::paper` / `ReactionConfig::paper`, so
//! `enabled = true` alone supervises the paper's arm as the core's tests do.

use crate::scenario::{Scenario, SimulationSpec};
use controller_core::supervision::reaction::controlled_stop::StopConfig;
use controller_core::supervision::reaction::reflex::ReflexConfig;
use controller_core::supervision::{
    LimitConfig, ObserverConfig, ReactionConfig, ReactionKind, ReactionPolicy, ResidualConfig,
    SupervisorConfig,
};
use controller_core::{ConfigError, ParameterVector};
use serde::{Deserialize, Serialize};

/// The servo period the defaults are read at (the defaults are in seconds and rad/s, so the
/// period does not change them).
const NOMINAL_PERIOD: f64 = 1e-4;

/// Which model the momentum observer is handed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SupervisorModel {
    /// A fixed, identified φ: `parameters`, or the plant's true φ at the start when absent
    /// (the sweep hands the nominal φ to every perturbed arm).
    Identified,
    /// The controller's φ̂ (the residual is then the controller's feedback torque; loads are
    /// not modelled, `load_model` defaults to false).
    Estimate,
}

/// A reaction as a scenario names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReactionName {
    /// Report only; the controller keeps running.
    Continue,
    /// The collision reflex: back off, yield, hold.
    Reflex,
    /// Decelerate and hold the position.
    Stop2,
    /// Decelerate, brake, torque off.
    Stop1,
    /// Torque off and brake now.
    Stop0,
}

impl ReactionName {
    fn kind(self) -> ReactionKind {
        match self {
            ReactionName::Continue => ReactionKind::Continue,
            ReactionName::Reflex => ReactionKind::Reflex,
            ReactionName::Stop2 => ReactionKind::Stop2,
            ReactionName::Stop1 => ReactionKind::Stop1,
            ReactionName::Stop0 => ReactionKind::Stop0,
        }
    }

    fn of(kind: ReactionKind) -> Self {
        match kind {
            ReactionKind::Continue => ReactionName::Continue,
            ReactionKind::Reflex => ReactionName::Reflex,
            ReactionKind::Stop2 => ReactionName::Stop2,
            ReactionKind::Stop1 => ReactionName::Stop1,
            ReactionKind::Stop0 => ReactionName::Stop0,
        }
    }
}

/// `[supervisor]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SupervisorSpec {
    /// Run the supervisor (default false: the table may stay in a file, switched off).
    pub enabled: bool,
    /// `identified` (default) or `estimate`.
    pub model: SupervisorModel,
    /// The identified φ for `model = "identified"` (order as `controller.gamma`); default the
    /// plant's true φ at the start.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub parameters: Option<[f64; 12]>,
    /// The supervisor (and with it the reactions) runs from this time on, s (default 0).
    pub start_time: f64,
    /// K_O per joint, 1/s.
    pub observer_gain: [f64; 3],
    /// Low-pass on the residual, rad/s.
    pub filter_bandwidth: f64,
    /// The residual's slow baseline, rad/s.
    pub baseline_bandwidth: f64,
    /// |residual − baseline| above this is a detection, N·m per joint.
    pub threshold: [f64; 3],
    /// Ticks over a threshold (leaky counter) before an event.
    pub debounce_ticks: u8,
    /// No residual event before this time after the supervisor starts, s.
    pub arming_time: f64,
    /// After a load change the residual is not judged for this long, s.
    pub load_settle_time: f64,
    /// Fit a detected load into the observer's model (default: true for `identified`, false
    /// for `estimate`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub load_model: Option<bool>,
    /// A change is a tip force when JᵀF̂ explains it to this fraction.
    pub tip_force_fit: f64,
    /// A tip force within this angle of straight down is a load change, rad.
    pub load_cone: f64,
    /// A change is on one joint alone when the others are below this fraction of their
    /// threshold.
    pub isolation_ratio: f64,
    /// A reading (θ and θ̇) repeating bit for bit this long is a frozen sensor, s; 0 turns the
    /// check off. Default: 0.01 s when the scenario's `[noise]` has velocity noise, off
    /// without (a noise-free sensor of a still joint repeats itself).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frozen_time: Option<f64>,
    /// `[supervisor.limits]`.
    pub limits: LimitsSpec,
    /// `[supervisor.reactions]`.
    pub reactions: ReactionsSpec,
}

/// `[supervisor.limits]`: hard limits on the measurement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LimitsSpec {
    /// Lower joint-angle limits, rad.
    pub lower: [f64; 3],
    /// Upper joint-angle limits, rad.
    pub upper: [f64; 3],
    /// Joint-speed limits, rad/s.
    pub max_speed: [f64; 3],
    /// Visits (every fourth tick) a limit must be violated before an event.
    pub debounce_visits: u8,
}

/// `[supervisor.reactions]`: what the arm does after an event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReactionsSpec {
    /// Reactions drive the arm (default true); false: events are only recorded.
    pub enabled: bool,
    /// Reaction to a collision (default `reflex`).
    pub collision: ReactionName,
    /// To a load change (default `continue`).
    pub load_change: ReactionName,
    /// To a sensor event (default `stop1`; `stop2` runs as `stop1`).
    pub sensor: ReactionName,
    /// To a joint-limit event (default `stop1`).
    pub joint_limit: ReactionName,
    /// To an over-speed event (default `stop1`).
    pub over_speed: ReactionName,
    /// |τᵢ| limits of every reaction, N·m (default: `controller.torque_limit`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub torque_limit: Option<[f64; 3]>,
    /// Largest stop deceleration per joint, rad/s².
    pub deceleration: [f64; 3],
    /// Stop (and hold) position gain K_p, N·m/rad.
    pub position_gain: [f64; 3],
    /// Stop (and hold) velocity gain K_v, N·m·s/rad.
    pub velocity_gain: [f64; 3],
    /// At rest: every trusted |θ̇ᵢ| below this, rad/s ...
    pub rest_speed: f64,
    /// ... for this long, s.
    pub rest_time: f64,
    /// Not at rest this long after the ramp: Stop0, s.
    pub max_settle_time: f64,
    /// Stop1 holds this long after commanding the brake, then torque off, s.
    pub brake_engage_time: f64,
    /// The reflex's damping D, N·m·s/rad.
    pub reflex_damping: [f64; 3],
    /// The reflex's back-off gain κ along the contact torque.
    pub back_off_gain: f64,
    /// Reflex: backing off, s.
    pub retract_time: f64,
    /// Reflex: floating, gravity compensated, s.
    pub compliant_time: f64,
    /// The simulated brake holds the arm (θ̇ = 0) once it has been commanded this long, s
    /// (default: `brake_engage_time`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub brake_delay: Option<f64>,
}

impl Default for SupervisorSpec {
    fn default() -> Self {
        let c = SupervisorConfig::<f64>::paper(NOMINAL_PERIOD);
        let r = c.residual;
        Self {
            enabled: false,
            model: SupervisorModel::Identified,
            parameters: None,
            start_time: 0.0,
            observer_gain: c.observer.gain,
            filter_bandwidth: r.filter_bandwidth,
            baseline_bandwidth: r.baseline_bandwidth,
            threshold: r.threshold,
            debounce_ticks: r.debounce_ticks,
            arming_time: r.arming_time,
            load_settle_time: r.load_settle_time,
            load_model: None,
            tip_force_fit: r.tip_force_fit,
            load_cone: r.load_cone,
            isolation_ratio: r.isolation_ratio,
            frozen_time: None,
            limits: LimitsSpec::default(),
            reactions: ReactionsSpec::default(),
        }
    }
}

impl Default for LimitsSpec {
    fn default() -> Self {
        let l = SupervisorConfig::<f64>::paper(NOMINAL_PERIOD).limits;
        Self {
            lower: l.lower,
            upper: l.upper,
            max_speed: l.max_speed,
            debounce_visits: l.debounce_visits,
        }
    }
}

impl Default for ReactionsSpec {
    fn default() -> Self {
        let c = ReactionConfig::<f64>::paper(NOMINAL_PERIOD);
        let (s, x, p) = (c.stop, c.reflex, c.policy);
        Self {
            enabled: true,
            collision: ReactionName::of(p.collision),
            load_change: ReactionName::of(p.load_change),
            sensor: ReactionName::of(p.sensor),
            joint_limit: ReactionName::of(p.joint_limit),
            over_speed: ReactionName::of(p.over_speed),
            torque_limit: None,
            deceleration: s.deceleration,
            position_gain: s.position_gain,
            velocity_gain: s.velocity_gain,
            rest_speed: s.rest_speed,
            rest_time: s.rest_time,
            max_settle_time: s.max_settle_time,
            brake_engage_time: s.brake_engage_time,
            reflex_damping: x.damping,
            back_off_gain: x.back_off_gain,
            retract_time: x.retract_time,
            compliant_time: x.compliant_time,
            brake_delay: None,
        }
    }
}

/// What a run's supervision is built from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setup {
    /// The supervisor's configuration.
    pub supervisor: SupervisorConfig<f64>,
    /// The reactions' (None: report only).
    pub reactions: Option<ReactionConfig<f64>>,
    /// The identified φ handed to the observer (None: the controller's φ̂).
    pub parameters: Option<ParameterVector<f64>>,
    /// The supervisor's first tick is the first at or after this time, s.
    pub start_time: f64,
    /// The simulated brake holds after being commanded this long, s.
    pub brake_delay: f64,
}

/// A core configuration error under the scenario's key names.
fn field_of(e: &ConfigError) -> String {
    let f = e.field();
    let key = if let Some(rest) = f.strip_prefix("residual.") {
        rest.to_string()
    } else if f == "observer.gain" {
        "observer_gain".into()
    } else if f == "observer.sample_period" {
        return "controller.config.sample_period".into();
    } else if let Some(rest) = f.strip_prefix("reaction.stop.") {
        format!("reactions.{rest}")
    } else if f == "reaction.reflex.damping" {
        "reactions.reflex_damping".into()
    } else if let Some(rest) = f.strip_prefix("reaction.reflex.") {
        format!("reactions.{rest}")
    } else if f == "reaction.policy.sensor" {
        "reactions.sensor".into()
    } else if let Some(rest) = f.strip_prefix("reaction.") {
        format!("reactions.{rest}")
    } else if f.starts_with("limits.lower/upper") {
        "limits.lower".into()
    } else {
        f.to_string()
    };
    format!("supervisor.{key}")
}

fn message_of(e: &ConfigError) -> String {
    match e {
        ConfigError::NotPositive(_) => "expected finite numbers greater than zero".into(),
        ConfigError::Negative(_) => "expected finite numbers ≥ 0".into(),
        ConfigError::NotFinite(_) => "expected finite numbers".into(),
        ConfigError::Inconsistent(f) => match *f {
            "residual.baseline_bandwidth" => "must be below `filter_bandwidth`".into(),
            "residual.load_cone" => "expected an angle below π/2 rad".into(),
            "limits.lower" => "expected lower < upper for every joint".into(),
            "reaction.policy.sensor" => {
                "a sensor event needs a stop (`stop0`, `stop1` or `stop2`), not `continue` or `reflex`".into()
            }
            _ => e.to_string(),
        },
        _ => e.to_string(),
    }
}

impl SupervisorSpec {
    /// The core configurations for `scenario` (servo period, the controller's geometry and
    /// torque limits, the plant's φ); (field, message) names a bad value by its key.
    pub fn setup(&self, scenario: &Scenario) -> Result<Setup, (String, String)> {
        let rate_hz = match scenario.simulation {
            SimulationSpec::Sampled { .. } => 1.0 / scenario.controller.config.sample_period,
            SimulationSpec::Continuous { .. } => {
                return Err((
                    "supervisor".into(),
                    "the supervisor needs `simulation.mode = \"sampled\"` (it runs once per servo tick)"
                        .into(),
                ))
            }
        };
        let (_, params) = scenario.plant.resolve().map_err(|m| ("plant".to_string(), m))?;
        // The supervisor's model of the arm is the controller's: what the firmware knows.
        let geometry = scenario.controller.config.geometry;
        let period = 1.0 / rate_hz;
        if !(self.start_time.is_finite() && self.start_time >= 0.0) {
            return Err((
                "supervisor.start_time".into(),
                format!("expected a time ≥ 0 in s, got {}", self.start_time),
            ));
        }
        let parameters =
            match (self.model, self.parameters) {
                (SupervisorModel::Identified, Some(p)) => {
                    if let Some(i) = p.iter().position(|v| !v.is_finite()) {
                        return Err((
                            format!("supervisor.parameters[{i}]"),
                            format!("expected a finite number, got {}", p[i]),
                        ));
                    }
                    Some(ParameterVector::from(p))
                }
                (SupervisorModel::Identified, None) => Some(params.to_vector()),
                (SupervisorModel::Estimate, Some(_)) => return Err((
                    "supervisor.parameters".into(),
                    "only for `model = \"identified\"` (`estimate` hands the observer the controller's φ̂)"
                        .into(),
                )),
                (SupervisorModel::Estimate, None) => None,
            };
        let frozen_time = match self.frozen_time {
            Some(0.0) => None,
            Some(t) => Some(t),
            None => scenario
                .noise
                .as_ref()
                .is_some_and(|n| n.dtheta_std > 0.0)
                .then_some(0.01),
        };
        let supervisor = SupervisorConfig {
            geometry,
            observer: ObserverConfig {
                gain: self.observer_gain,
                sample_period: period,
            },
            residual: ResidualConfig {
                filter_bandwidth: self.filter_bandwidth,
                baseline_bandwidth: self.baseline_bandwidth,
                threshold: self.threshold,
                debounce_ticks: self.debounce_ticks,
                arming_time: self.arming_time,
                load_settle_time: self.load_settle_time,
                load_model: self
                    .load_model
                    .unwrap_or(self.model == SupervisorModel::Identified),
                tip_force_fit: self.tip_force_fit,
                load_cone: self.load_cone,
                isolation_ratio: self.isolation_ratio,
            },
            limits: LimitConfig {
                lower: self.limits.lower,
                upper: self.limits.upper,
                max_speed: self.limits.max_speed,
                debounce_visits: self.limits.debounce_visits,
            },
            frozen_time,
        };
        supervisor
            .validate()
            .map_err(|e| (field_of(&e), message_of(&e)))?;
        let r = &self.reactions;
        let reactions = ReactionConfig {
            geometry,
            sample_period: period,
            torque_limit: r.torque_limit.unwrap_or(scenario.controller.config.torque_limit),
            stop: StopConfig {
                deceleration: r.deceleration,
                position_gain: r.position_gain,
                velocity_gain: r.velocity_gain,
                rest_speed: r.rest_speed,
                rest_time: r.rest_time,
                max_settle_time: r.max_settle_time,
                brake_engage_time: r.brake_engage_time,
            },
            reflex: ReflexConfig {
                damping: r.reflex_damping,
                back_off_gain: r.back_off_gain,
                retract_time: r.retract_time,
                compliant_time: r.compliant_time,
            },
            policy: ReactionPolicy {
                collision: r.collision.kind(),
                load_change: r.load_change.kind(),
                sensor: r.sensor.kind(),
                joint_limit: r.joint_limit.kind(),
                over_speed: r.over_speed.kind(),
            },
        };
        reactions.validate().map_err(|e| (field_of(&e), message_of(&e)))?;
        let brake_delay = r.brake_delay.unwrap_or(r.brake_engage_time);
        if !(brake_delay.is_finite() && brake_delay >= 0.0) {
            return Err((
                "supervisor.reactions.brake_delay".into(),
                format!("expected a time ≥ 0 in s, got {brake_delay}"),
            ));
        }
        Ok(Setup {
            supervisor,
            reactions: r.enabled.then_some(reactions),
            parameters,
            start_time: self.start_time,
            brake_delay,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::parse;

    const SAMPLED: &str = "base = \"paper-set2-sampled-10k\"\n";

    fn setup_of(text: &str) -> Result<Setup, String> {
        let s = parse(text, "s.toml").map_err(|e| e.to_string())?;
        let spec = s.supervisor.clone().unwrap_or_default();
        spec.setup(&s).map_err(|(f, m)| format!("{f}: {m}"))
    }

    #[test]
    fn enabled_alone_is_the_cores_paper_configuration_with_the_plants_phi() {
        let setup = setup_of(&format!(
            "{SAMPLED}[noise]\ndtheta_std = 0.01\nencoder_bits = 14\n[supervisor]\nenabled = true\n"
        ))
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(setup.supervisor, SupervisorConfig::paper(1e-4));
        assert_eq!(setup.reactions, Some(ReactionConfig::paper(1e-4)));
        assert_eq!(
            setup.parameters,
            Some(controller_core::DynamicParameters::<f64>::paper().to_vector())
        );
        assert_eq!(setup.brake_delay, 0.05);
        // Without velocity noise the frozen check is off; 0 turns it off explicitly.
        let quiet =
            setup_of(&format!("{SAMPLED}[supervisor]\nenabled = true\n")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(quiet.supervisor.frozen_time, None);
        let off = setup_of(&format!(
            "{SAMPLED}[noise]\ndtheta_std = 0.01\n[supervisor]\nenabled = true\nfrozen_time = 0.0\n"
        ))
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(off.supervisor.frozen_time, None);
    }

    #[test]
    fn keys_reach_the_core_configuration() {
        let setup = setup_of(&format!(
            "{SAMPLED}[supervisor]\nenabled = true\nmodel = \"estimate\"\nthreshold = [2.0, 1.0, 0.5]\n\
             observer_gain = [50.0, 60.0, 70.0]\narming_time = 5.0\nstart_time = 1.5\n\
             [supervisor.limits]\nupper = [1.0, 2.0, 2.5]\n[supervisor.reactions]\nenabled = false\n\
             collision = \"stop2\"\ntorque_limit = [40.0, 20.0, 10.0]\nbrake_delay = 0.02\n"
        ))
        .unwrap_or_else(|e| panic!("{e}"));
        let c = setup.supervisor;
        assert_eq!(c.residual.threshold, [2.0, 1.0, 0.5]);
        assert_eq!(c.observer.gain, [50.0, 60.0, 70.0]);
        assert_eq!(c.residual.arming_time, 5.0);
        assert!(!c.residual.load_model, "the estimate learns loads itself");
        assert_eq!(c.limits.upper, [1.0, 2.0, 2.5]);
        assert_eq!(setup.parameters, None);
        assert_eq!(setup.start_time, 1.5);
        assert_eq!(setup.reactions, None, "report only");
        assert_eq!(setup.brake_delay, 0.02);
    }

    #[test]
    fn the_table_round_trips_and_is_off_by_default() {
        let s = parse(
            &format!("{SAMPLED}[supervisor]\nthreshold = [2.0, 1.0, 0.5]\n"),
            "s.toml",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert!(s.supervisor.as_ref().is_some_and(|x| !x.enabled));
        let again = parse(&s.to_toml(), "again").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(again.supervisor, s.supervisor);
        assert!(parse(SAMPLED, "s.toml").is_ok_and(|s| s.supervisor.is_none()));
    }

    #[test]
    fn bad_values_are_named_by_their_key() {
        for (text, field) in [
            ("[supervisor]\nenabled = true\nthreshold = [1.0, -1.0, 1.0]\n", "supervisor.threshold"),
            ("[supervisor]\nenabled = true\nobserver_gain = [0.0, 1.0, 1.0]\n", "supervisor.observer_gain"),
            ("[supervisor]\nenabled = true\nbaseline_bandwidth = 500.0\n", "supervisor.baseline_bandwidth"),
            ("[supervisor]\nenabled = true\n[supervisor.limits]\nlower = [4.0, 0.0, 0.0]\n", "supervisor.limits.lower"),
            ("[supervisor]\nenabled = true\n[supervisor.reactions]\nsensor = \"reflex\"\n", "supervisor.reactions.sensor"),
            ("[supervisor]\nenabled = true\n[supervisor.reactions]\nrest_speed = 0.0\n", "supervisor.reactions.rest_speed"),
            ("[supervisor]\nenabled = true\n[supervisor.reactions]\nreflex_damping = [1.0, -1.0, 1.0]\n", "supervisor.reactions.reflex_damping"),
            ("[supervisor]\nenabled = true\nmodel = \"estimate\"\nparameters = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n", "supervisor.parameters"),
            ("[supervisor]\nenabled = true\nstart_time = -1.0\n", "supervisor.start_time"),
            ("[supervisor]\nenabled = true\nthresholds = [1.0, 1.0, 1.0]\n", "supervisor.thresholds"),
            ("[supervisor.reactions]\ncollision = \"dodge\"\n", "supervisor.reactions.collision"),
        ] {
            let e = parse(&format!("{SAMPLED}{text}"), "s.toml").err().unwrap_or_else(|| panic!("accepted:\n{text}"));
            assert_eq!(e.field, field, "{e}");
        }
        let e = parse("base = \"paper-set2\"\n[supervisor]\nenabled = true\n", "s.toml")
            .err()
            .unwrap_or_else(|| panic!("continuous time accepted"));
        assert_eq!(e.field, "supervisor");
        assert!(e.message.contains("sampled"), "{e}");
    }
}
