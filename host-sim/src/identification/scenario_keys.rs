//! Scenario keys for identification: the `fourier` trajectory's checks and `[composite]`,
//! which the scenario accepts (so files can be prepared) and a run refuses until the
//! controller implements composite adaptation.

use crate::scenario::Scenario;
use controller_core::{AnyTrajectory, ModelKnowledge};
use serde::{Deserialize, Serialize};

/// `[composite]`: composite adaptation φ̂̇ = Γ(Yᵀr − κY_fᵀ(Y_fφ̂ − W[τ]))
/// (`controller_core::identification::composite`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompositeSpec {
    /// λ of the filter W(s) = λ/(s+λ), rad/s.
    pub filter_bandwidth: f64,
    /// κ, rad/(N·m·s): the weight of the prediction error against the tracking error.
    pub prediction_weight: f64,
}

/// Checks the keys this module adds; (field, message) like the rest of `Scenario::validate`.
pub fn validate_scenario_keys(s: &Scenario) -> Result<(), (String, String)> {
    if let AnyTrajectory::Fourier(f) = &s.trajectory {
        if !(f.base_frequency.is_finite() && f.base_frequency > 0.0) {
            return Err((
                "trajectory.fourier.base_frequency".into(),
                format!(
                    "expected a finite number of rad/s greater than zero, got {}",
                    f.base_frequency
                ),
            ));
        }
        if !(f.ramp_rate.is_finite() && f.ramp_rate > 0.0) {
            return Err((
                "trajectory.fourier.ramp_rate".into(),
                format!("expected a finite number greater than zero, got {}", f.ramp_rate),
            ));
        }
        let all = f
            .center
            .iter()
            .chain(f.sine.iter().flatten())
            .chain(f.cosine.iter().flatten());
        if !all.into_iter().all(|v| v.is_finite()) {
            return Err((
                "trajectory.fourier".into(),
                "expected finite `center`, `sine` and `cosine` coefficients".into(),
            ));
        }
    }
    if let Some(c) = &s.composite {
        if !matches!(s.controller.model, ModelKnowledge::Adaptive(_)) {
            return Err((
                "composite".into(),
                "only with an adaptive law (`[controller.model.adaptive]`)".into(),
            ));
        }
        if !(c.filter_bandwidth.is_finite() && c.filter_bandwidth > 0.0) {
            return Err((
                "composite.filter_bandwidth".into(),
                format!(
                    "expected a finite number of rad/s greater than zero, got {}",
                    c.filter_bandwidth
                ),
            ));
        }
        if let Some(rate_hz) = s.rate_hz() {
            if c.filter_bandwidth / rate_hz > 20.0 {
                return Err((
                    "composite.filter_bandwidth".into(),
                    format!(
                        "{} rad/s is more than 20 time constants per servo period at {rate_hz} Hz",
                        c.filter_bandwidth
                    ),
                ));
            }
        }
        if !(c.prediction_weight.is_finite() && c.prediction_weight >= 0.0) {
            return Err((
                "composite.prediction_weight".into(),
                format!("expected a finite number ≥ 0, got {}", c.prediction_weight),
            ));
        }
    }
    Ok(())
}

/// A run of a scenario with `[composite]` is refused, by name, until the controller
/// implements it: running the plain law instead would report the wrong thing.
pub fn refuse_unwired(s: &Scenario) -> Result<(), String> {
    if s.composite.is_some() {
        return Err(format!(
            "scenario `{}`: `composite` is set, but the Controller does not implement \
             composite adaptation yet (the law must add FilteredRegressor::composite_term to \
             Yᵀr); remove the table to run the plain law",
            s.name
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::scenario::parse;

    #[test]
    fn composite_keys_parse_are_checked_by_name_and_a_run_refuses_them() {
        let ok = "base = \"paper-set2\"\nname = \"c\"\n[composite]\nfilter_bandwidth = 2.0\nprediction_weight = 0.1\n";
        let s = parse(ok, "c.toml").unwrap_or_else(|e| panic!("{e}"));
        let again = parse(&s.to_toml(), "again").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(again.composite, s.composite);
        let e = crate::sim::run(&s, Default::default()).err().unwrap_or_default();
        assert!(
            e.contains("`composite`") && e.contains("does not implement"),
            "{e}"
        );
        for (text, field) in [
            (ok.replace("2.0", "-1.0"), "composite.filter_bandwidth"),
            (ok.replace("0.1", "nan"), "composite.prediction_weight"),
            (ok.replace("prediction_weight", "weight"), "composite.weight"),
            (
                "base = \"paper-set2-emk\"\nname = \"c\"\n[composite]\nfilter_bandwidth = 2.0\nprediction_weight = 0.1\n"
                    .to_string(),
                "composite",
            ),
        ] {
            let e = parse(&text, "bad.toml").err().unwrap_or_else(|| panic!("accepted:\n{text}"));
            assert_eq!(e.field, field, "{e}");
        }
        // The prepared files parse.
        for (name, text) in [
            (
                "composite-set2.toml",
                include_str!("../../scenarios/composite-set2.toml"),
            ),
            (
                "excite-composite.toml",
                include_str!("../../scenarios/excite-composite.toml"),
            ),
            (
                "excite-composite-payload.toml",
                include_str!("../../scenarios/excite-composite-payload.toml"),
            ),
        ] {
            let s = parse(text, name).unwrap_or_else(|e| panic!("{e}"));
            assert!(s.composite.is_some(), "{name}");
        }
    }

    #[test]
    fn fourier_trajectory_keys_are_checked_by_name() {
        let base = "base = \"excite\"\n[trajectory.fourier]\n";
        let e = parse(&format!("{base}base_frequency = 0.0\n"), "bad.toml")
            .err()
            .unwrap_or_else(|| panic!("accepted"));
        assert_eq!(e.field, "trajectory.fourier.base_frequency");
        let e = parse(&format!("{base}ramp_rate = -1.0\n"), "bad.toml")
            .err()
            .unwrap_or_else(|| panic!("accepted"));
        assert_eq!(e.field, "trajectory.fourier.ramp_rate");
        let e = parse(&format!("{base}sine = [[0.1, 0.2]]\n"), "bad.toml")
            .err()
            .unwrap_or_else(|| panic!("accepted"));
        assert!(e.field.starts_with("trajectory"), "{e}");
        assert!(e.message.contains("length 5"), "{e}");
    }
}
