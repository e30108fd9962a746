//! Scenario keys for identification: the `fourier` trajectory's checks, and where composite
//! adaptation (`[controller.model.composite]`, controller-core's `ModelKnowledge::Composite`)
//! can run.

use crate::scenario::{Scenario, SimulationSpec};
use controller_core::{AnyTrajectory, ModelKnowledge};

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
    let composite = matches!(s.controller.model, ModelKnowledge::Composite { .. });
    if composite && matches!(s.simulation, SimulationSpec::Continuous { .. }) {
        return Err((
            "controller.model.composite".into(),
            "composite adaptation filters θ, θ̇ and τ once per servo tick: it runs in sampled mode \
             (`[simulation] mode = \"sampled\"`)"
                .into(),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::scenario::parse;

    #[test]
    fn composite_keys_parse_and_are_checked_by_name() {
        let ok = "base = \"paper-set2-sampled-10k\"\nname = \"c\"\n\
                  [controller.model.composite.adaptation]\n\
                  gamma = [0.1, 0.75, 1.5, 0.035, 1.1, 0.05, 40.0, 30.0, 30.0, 10.0, 10.0, 10.0]\n\
                  initial_estimate = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n\
                  [controller.model.composite.prediction]\nfilter_bandwidth = 2.0\nprediction_weight = 0.1\n";
        let s = parse(ok, "c.toml").unwrap_or_else(|e| panic!("{e}"));
        assert!(s.controller.model.composite().is_some());
        let again = parse(&s.to_toml(), "again").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(again.controller, s.controller);
        for (text, field) in [
            (
                ok.replace("2.0", "-1.0"),
                "controller.model.composite.prediction.filter_bandwidth",
            ),
            (
                ok.replace("0.1\n", "nan\n"),
                "controller.model.composite.prediction.prediction_weight",
            ),
            // 2λT > 20 at 10 kHz: beyond what the per-tick filter discretises.
            (
                ok.replace("2.0", "150000.0"),
                "controller.model.composite.prediction.filter_bandwidth",
            ),
            (
                format!("{ok}[controller.model.composite.prediction.least_squares_gain]\nmemory = -1.0\nmax_trace = 1e4\n"),
                "controller.model.composite.prediction.least_squares_gain.memory",
            ),
            // P(0) = Γ (trace 132.5) outside the bound.
            (
                format!("{ok}[controller.model.composite.prediction.least_squares_gain]\nmemory = 2.0\nmax_trace = 100.0\n"),
                "controller.model.composite.prediction.least_squares_gain.max_trace",
            ),
            (
                format!("{ok}[controller.model.composite.prediction.least_squares_gain]\nmemory = 2.0\n"),
                "controller.model.composite.prediction.least_squares_gain",
            ),
            (
                ok.replace("prediction_weight", "weight"),
                "controller.model.composite.prediction.weight",
            ),
            (
                ok.replace("paper-set2-sampled-10k", "paper-set2"),
                "controller.model.composite",
            ),
        ] {
            let e = parse(&text, "bad.toml")
                .err()
                .unwrap_or_else(|| panic!("accepted:\n{text}"));
            assert!(e.field.starts_with(field), "{field}: {e}");
        }
        // The composite files parse.
        for (name, text) in [
            (
                "composite-set2.toml",
                include_str!("../../scenarios/composite-set2.toml"),
            ),
            (
                "composite-set2-gradient.toml",
                include_str!("../../scenarios/composite-set2-gradient.toml"),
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
            assert!(s.controller.model.composite().is_some(), "{name}");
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
