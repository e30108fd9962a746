//! The supervision bounds in host-sim: the fault matrix of `host-sim faults` (set 2 at 10 kHz with the
//! sub-task, 14-bit encoders, σ_θ = 10⁻⁴ rad, σ_θ̇ = 0.01 rad/s, φ̂(0) = 0, the supervisor
//! handed the nominal φ) against the bounds, and the false alarms of the fault-free
//! runs: the paper's transient, the payload step, the one-hour soak (`SOAK_SECONDS` shortens
//! it). The matrix runs once; its `faults_summary.json` is left in `$CARGO_TARGET_TMPDIR/faults/`
//! for the README's fault table (`cargo xtask readme`). The 100-run sweep's false alarms are
//! checked by `cargo xtask test` on `host-sim sweep --supervisor`.

use host_sim::fault_matrix::{run_matrix, MatrixSpec, Row, Summary};
use host_sim::sim::Outcome;
use host_sim::supervision::ReactionState;
use std::sync::OnceLock;

fn matrix() -> &'static Summary {
    static MATRIX: OnceLock<Summary> = OnceLock::new();
    MATRIX.get_or_init(|| {
        let soak_seconds = std::env::var("SOAK_SECONDS")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(3600.0);
        let spec = MatrixSpec {
            soak_seconds,
            ..MatrixSpec::default()
        };
        let (summary, _) = run_matrix(&spec, &|_| false, &|_| {}).unwrap_or_else(|e| panic!("{e}"));
        let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("faults");
        let written = std::fs::create_dir_all(&dir)
            .map_err(|e| e.to_string())
            .and_then(|()| host_sim::output::write_json(&dir.join("faults_summary.json"), &summary));
        if let Err(e) = written {
            eprintln!("cannot record the fault matrix in {}: {e}", dir.display());
        }
        eprintln!("{}", host_sim::fault_matrix::table(&summary));
        summary
    })
}

fn row(name: &str) -> &'static Row {
    matrix()
        .rows
        .iter()
        .find(|r| r.name == name)
        .unwrap_or_else(|| panic!("no run {name}"))
}

/// The common part: completed, the expected event first after the fault, nothing before it.
fn detected(name: &str) -> &'static Row {
    let r = row(name);
    assert_eq!(r.outcome, Outcome::Completed, "{name}");
    assert_eq!(r.metrics.false_alarms, 0, "{name}: {:?}", r.metrics.events);
    assert!(
        r.as_expected,
        "{name}: expected {}, got {:?}",
        r.expected, r.metrics.events
    );
    r
}

fn ms(v: Option<f64>) -> f64 {
    v.map_or(f64::NAN, |x| x * 1e3)
}

#[test]
fn a_stuck_encoder_on_each_joint_is_detected_with_the_true_tip_within_20_mm_of_the_path() {
    for j in 1..=3 {
        for mode in ["report", "on"] {
            let r = detected(&format!("stuck-encoder-j{j}-{mode}"));
            let m = &r.metrics;
            eprintln!(
                "stuck encoder {j} ({mode}): {} after {:.1} ms, tip {:.2} mm off",
                m.detected.as_deref().unwrap_or("-"),
                ms(m.detection_latency),
                ms(m.tip_deviation_at_detection)
            );
            assert!(
                m.tip_deviation_at_detection.is_some_and(|d| d < 0.020),
                "joint {j}: {:?}",
                m.tip_deviation_at_detection
            );
        }
    }
}

#[test]
fn a_wall_at_0_1_m_per_s_is_detected_within_20_ms_of_contact_and_the_reflex_cuts_the_peak_force_3_times() {
    let without = detected("collision-j3-report");
    let with = detected("collision-j3-on");
    let (f0, f1) = (
        without.metrics.peak_contact_force.unwrap_or(f64::NAN),
        with.metrics.peak_contact_force.unwrap_or(f64::NAN),
    );
    eprintln!(
        "wall: detected {:.1} ms after contact; peak force {f0:.1} N reporting only, {f1:.2} N with the reflex",
        ms(with.metrics.detection_latency)
    );
    for r in [without, with] {
        assert!(
            r.metrics.detection_latency.is_some_and(|l| l < 0.020),
            "{}: {:?}",
            r.name,
            r.metrics.detection_latency
        );
    }
    assert!(f1 * 3.0 <= f0, "{f1} N with the reflex, {f0} N without");
    let states: Vec<ReactionState> = with.metrics.reactions.iter().map(|p| p.state).collect();
    assert_eq!(
        states,
        [
            ReactionState::None,
            ReactionState::Retracting,
            ReactionState::Compliant,
            ReactionState::ReflexHolding
        ]
    );
    assert!(with.metrics.stopped_at.is_some(), "the reflex ends at rest");
}

#[test]
fn torque_loss_to_30_percent_on_each_joint_is_detected_within_100_ms() {
    for j in 1..=3 {
        let r = detected(&format!("torque-loss-j{j}-on"));
        eprintln!(
            "torque loss {j}: {} after {:.1} ms",
            r.metrics.detected.as_deref().unwrap_or("-"),
            ms(r.metrics.detection_latency)
        );
        assert!(
            r.metrics.detection_latency.is_some_and(|l| l < 0.100),
            "joint {j}: {:?}",
            r.metrics.detection_latency
        );
    }
}

#[test]
fn a_joint_limit_or_over_speed_ends_in_stop1_at_rest_within_the_torque_limits_the_tip_falling_less_than_10_mm(
) {
    let torque_limit = 100.0;
    for name in [
        "joint-limit-j1-on",
        "joint-limit-j3-on",
        "over-speed-j1-on",
        "over-speed-j3-on",
    ] {
        let r = detected(name);
        let m = &r.metrics;
        eprintln!(
            "{name}: {} at {:?} s; at rest {:.3} s later, peak |τ| {:.1?} N·m, tip fell {:.2} mm",
            m.detected.as_deref().unwrap_or("-"),
            m.reaction_started,
            m.stopped_at
                .zip(m.reaction_started)
                .map_or(f64::NAN, |(a, b)| a - b),
            m.reaction_peak_torque,
            m.tip_fall * 1e3
        );
        let states: Vec<ReactionState> = m.reactions.iter().map(|p| p.state).collect();
        assert_eq!(
            states,
            [
                ReactionState::None,
                ReactionState::Decelerating,
                ReactionState::Braking,
                ReactionState::Off
            ],
            "{name}"
        );
        assert!(m.stopped_at.is_some(), "{name}: never at rest");
        assert!(m.braked_at.is_some(), "{name}: never braked");
        assert!(
            m.reaction_peak_torque.iter().all(|t| *t <= torque_limit),
            "{name}: {:?}",
            m.reaction_peak_torque
        );
        assert!(m.tip_fall < 0.010, "{name}: the tip fell {} mm", m.tip_fall * 1e3);
    }
}

#[test]
fn no_false_alarm_in_the_paper_transient_from_phi_hat_zero() {
    for mode in ["report", "on"] {
        let r = row(&format!("none-{mode}"));
        eprintln!(
            "paper transient, 50 s from φ̂(0) = 0: {} events; largest |change|/threshold while armed {:.2?}",
            r.metrics.events.len(),
            r.metrics.quiet_peak_ratio
        );
        assert_eq!(r.outcome, Outcome::Completed);
        assert!(r.metrics.events.is_empty(), "{:?}", r.metrics.events);
    }
}

#[test]
fn a_1_kg_payload_at_25_s_is_a_load_change_and_never_a_collision() {
    for mode in ["report", "on"] {
        let r = detected(&format!("payload-step-j3-{mode}"));
        eprintln!(
            "payload 1 kg at 25 s ({mode}): events {:?}",
            r.metrics
                .events
                .iter()
                .map(|e| (e.label(), e.time))
                .collect::<Vec<_>>()
        );
        assert_eq!(r.unexpected_events, 0, "{:?}", r.metrics.events);
        assert!(r.metrics.events.iter().all(|e| e.kind == "load_change"));
    }
}

#[test]
fn a_single_corrupt_sample_is_no_event() {
    for j in 1..=3 {
        for mode in ["report", "on"] {
            let r = detected(&format!("corrupt-samples-j{j}-{mode}"));
            assert!(r.metrics.events.is_empty(), "{:?}", r.metrics.events);
        }
    }
}

#[test]
fn a_push_on_the_tip_is_a_collision() {
    let r = detected("external-force-j3-on");
    assert!(r.metrics.detection_latency.is_some_and(|l| l < 0.020));
}

#[test]
fn no_false_alarm_in_the_soak() {
    let s = matrix().soak.as_ref().expect("the soak ran");
    eprintln!(
        "soak {} s (noise, quantisation, projection): {} events; largest |change|/threshold while armed {:.2?}",
        s.duration,
        s.metrics.events.len(),
        s.metrics.quiet_peak_ratio
    );
    assert_eq!(s.outcome, Outcome::Completed);
    assert!(s.metrics.events.is_empty(), "{:?}", s.metrics.events);
}

#[test]
fn every_run_of_the_matrix_completes_without_false_alarms() {
    for r in &matrix().rows {
        assert_eq!(r.outcome, Outcome::Completed, "{}", r.name);
        assert_eq!(r.metrics.false_alarms, 0, "{}: {:?}", r.name, r.metrics.events);
        if r.supervisor == "on" {
            assert!(r.as_expected, "{}: {:?}", r.name, r.metrics.events);
        }
    }
}
