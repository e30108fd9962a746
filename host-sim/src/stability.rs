//! Sampled-data stability: the slowest stable servo rate found by experiment, next to
//! controller-core's prediction (`controller_core::stability`).

use crate::output::Metrics;
use crate::scenario::{Scenario, SimulationSpec};
use crate::sim::{run, Outcome, RunOptions};
use controller_core::stability::{check_sampled_data, ActuationDelay, JointRange, SampledDataReport};
use serde::Serialize;

/// A run counts as stable when it completes and max ‖e‖ over [10 s, end] stays below
/// max(this, 2 × the continuous-time run's value): the continuous paper runs reach 0.09–2.6 mm,
/// an unstable hold grows to decimetres within seconds.
pub const STABLE_ERROR_M: f64 = 1e-3;

/// The error bound [`probe`] judges by, given the continuous-time run's max ‖e‖[10 s, end].
pub fn threshold(continuous_max_e: f64) -> f64 {
    STABLE_ERROR_M.max(2.0 * continuous_max_e)
}

/// One probe of the boundary search.
#[derive(Debug, Clone, Serialize)]
pub struct Probe {
    /// Servo rate, Hz.
    pub rate_hz: f64,
    /// Completed with max ‖e‖[10 s, end] below the threshold (see [`threshold`]).
    pub stable: bool,
    /// max ‖e‖ over [10 s, end], m (over what was simulated if the run stopped).
    pub max_e_after_10s_m: f64,
    /// Largest |τᵢ| over the run, N·m.
    pub peak_tau_nm: f64,
    /// Completed or why it stopped.
    pub outcome: Outcome,
}

/// The scenario at a zero-order hold of `rate_hz` (the controller's sample period 1/`rate_hz`).
pub fn at_rate(base: &Scenario, rate_hz: f64) -> Scenario {
    let mut s = base.clone();
    let (max_substep, delay_samples) = match base.simulation {
        SimulationSpec::Sampled {
            max_substep,
            delay_samples,
            ..
        } => (max_substep, delay_samples),
        SimulationSpec::Continuous { .. } => (1e-4, 0),
    };
    s.simulation = SimulationSpec::Sampled {
        max_substep,
        delay_samples,
    };
    s.controller.config.sample_period = 1.0 / rate_hz;
    s.name = format!("{}-{:.0}hz", base.name, rate_hz);
    s
}

/// Runs `base` in sampled data at `rate_hz` and judges it against `limit` (m).
pub fn probe(base: &Scenario, rate_hz: f64, limit: f64) -> Result<Probe, String> {
    let s = at_rate(base, rate_hz);
    let r = run(
        &s,
        RunOptions {
            no_samples: false,
            abort_error: Some(1.0),
        },
    )?;
    let m = Metrics::from_run(&s.name, &r);
    let completed = r.outcome == Outcome::Completed;
    let reached_10s = m.t_end >= 10.0;
    let max_e = match (reached_10s, m.max_e_after_10s_m) {
        (true, Some(v)) => v,
        _ => r.samples.iter().map(|x| x.e[0].hypot(x.e[1])).fold(0.0, f64::max),
    };
    Ok(Probe {
        rate_hz,
        stable: completed && max_e < limit,
        max_e_after_10s_m: max_e,
        peak_tau_nm: m.peak_tau_nm.iter().copied().fold(0.0, f64::max),
        outcome: r.outcome,
    })
}

/// Bisection on the rate between an unstable `lo` and a stable `hi` (Hz) down to `tol` Hz.
/// Returns every probe and the slowest rate found stable.
pub fn boundary(
    base: &Scenario,
    lo: f64,
    hi: f64,
    tol: f64,
    limit: f64,
) -> Result<(Vec<Probe>, f64), String> {
    let mut probes = Vec::new();
    let p_lo = probe(base, lo, limit)?;
    let p_hi = probe(base, hi, limit)?;
    let (lo_stable, hi_stable) = (p_lo.stable, p_hi.stable);
    probes.push(p_lo);
    probes.push(p_hi);
    if lo_stable || !hi_stable {
        return Err(format!(
            "the search needs an unstable lower rate and a stable upper rate; got {lo} Hz {} and {hi} Hz {}",
            if lo_stable { "stable" } else { "unstable" },
            if hi_stable { "stable" } else { "unstable" }
        ));
    }
    let (mut a, mut b) = (lo, hi);
    while b - a > tol {
        let mid = 0.5 * (a + b);
        let p = probe(base, mid, limit)?;
        if p.stable {
            b = mid;
        } else {
            a = mid;
        }
        probes.push(p);
    }
    probes.sort_by(|x, y| x.rate_hz.total_cmp(&y.rate_hz));
    Ok((probes, b))
}

/// controller-core's prediction for `scenario` (true plant inertia; the scenario's actuation
/// delay, none for continuous time), over `range`.
pub fn predict(
    scenario: &Scenario,
    rate_hz: f64,
    range: &JointRange<f64>,
) -> Result<SampledDataReport<f64>, String> {
    let s = at_rate(scenario, rate_hz);
    let built = s.build().map_err(|(f, m)| format!("{f}: {m}"))?;
    let delay = match s.simulation {
        SimulationSpec::Sampled { delay_samples: 1, .. } => ActuationDelay::OneSample,
        _ => ActuationDelay::None,
    };
    Ok(check_sampled_data(
        &built.spec.config,
        &built.plant.params,
        range,
        delay,
        1.0,
    ))
}

/// The [θ₂, θ₃] ranges a run visits (from its samples).
pub fn visited_range(samples: &[crate::sim::Sample]) -> JointRange<f64> {
    let mut r = JointRange {
        theta2: [f64::INFINITY, f64::NEG_INFINITY],
        theta3: [f64::INFINITY, f64::NEG_INFINITY],
    };
    for s in samples {
        r.theta2 = [r.theta2[0].min(s.theta[1]), r.theta2[1].max(s.theta[1])];
        r.theta3 = [r.theta3[0].min(s.theta[2]), r.theta3[1].max(s.theta[2])];
    }
    r
}

/// The smallest λ_min(M(θ(t))) along a run's samples (true inertia) and the (θ₂, θ₃) where
/// it occurs.
pub fn min_eigenvalue_along(
    scenario: &Scenario,
    samples: &[crate::sim::Sample],
) -> Result<(f64, [f64; 2]), String> {
    use controller_core::model::dynamics::inertia;
    use controller_core::model::trig::JointTrig;
    use controller_core::stability::smallest_eigenvalue;
    let built = scenario.build().map_err(|(f, m)| format!("{f}: {m}"))?;
    let mut best = (f64::INFINITY, [f64::NAN; 2]);
    for s in samples {
        let trig = JointTrig::new(&nalgebra::Vector3::from(s.theta));
        let l = smallest_eigenvalue(&inertia(&built.plant.params, &trig));
        if l < best.0 {
            best = (l, [s.theta[1], s.theta[2]]);
        }
    }
    Ok(best)
}

/// A warning to print before a sampled-data run whose rate the check predicts unstable
/// (over the whole joint space, with the true inertia), or None.
pub fn warning(scenario: &Scenario) -> Option<String> {
    let rate_hz = scenario.rate_hz()?;
    let report = predict(scenario, rate_hz, &JointRange::full()).ok()?;
    (!report.stable).then(|| {
        format!(
            "warning: {}: at {rate_hz} Hz, T_s·max K_r/λ_min(M) = {:.2} ≥ {} somewhere in the joint space \
             (λ_min = {:.4} kg·m²): the zero-order hold may be unstable; the check predicts stability \
             everywhere above {:.0} Hz (controller_core::stability)",
            scenario.name,
            report.loop_gain,
            report.limit,
            report.min_inertia_eigenvalue,
            1.0 / report.max_stable_period
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::load;

    #[test]
    fn short_runs_separate_a_fast_stable_hold_from_a_slow_unstable_one() {
        let mut s = load("paper-set2").unwrap_or_else(|e| panic!("{e}"));
        s.duration = 12.0;
        let fast = probe(&s, 5000.0, STABLE_ERROR_M).unwrap_or_else(|e| panic!("{e}"));
        let slow = probe(&s, 800.0, STABLE_ERROR_M).unwrap_or_else(|e| panic!("{e}"));
        assert!(fast.stable, "{fast:?}");
        assert!(!slow.stable, "{slow:?}");
    }

    #[test]
    fn one_sample_of_delay_destabilises_a_rate_that_is_stable_without() {
        let mut s = load("paper-set2").unwrap_or_else(|e| panic!("{e}"));
        s.duration = 12.0;
        let plain = probe(&s, 1500.0, STABLE_ERROR_M).unwrap_or_else(|e| panic!("{e}"));
        let mut delayed = at_rate(&s, 1500.0);
        if let SimulationSpec::Sampled { delay_samples, .. } = &mut delayed.simulation {
            *delay_samples = 1;
        }
        let late = probe(&delayed, 1500.0, STABLE_ERROR_M).unwrap_or_else(|e| panic!("{e}"));
        assert!(plain.stable, "{plain:?}");
        assert!(!late.stable, "{late:?}");
        // And the check knows the delay halves the allowed period.
        let a = predict(&s, 1500.0, &JointRange::full()).unwrap_or_else(|e| panic!("{e}"));
        let b = predict(&delayed, 1500.0, &JointRange::full()).unwrap_or_else(|e| panic!("{e}"));
        assert!((a.max_stable_period / b.max_stable_period - 2.0).abs() < 1e-12);
    }

    #[test]
    fn prediction_and_warning_follow_the_rate() {
        let s = load("paper-set2-sampled-1k").unwrap_or_else(|e| panic!("{e}"));
        assert!(warning(&s).is_some_and(|w| w.contains("1000 Hz")));
        let fast = load("paper-set2-sampled-10k").unwrap_or_else(|e| panic!("{e}"));
        assert!(warning(&fast).is_none());
        assert!(warning(&load("paper-set2").unwrap_or_else(|e| panic!("{e}"))).is_none());
    }
}
