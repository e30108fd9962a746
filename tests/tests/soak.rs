//! Soak (issue 6 §4): an hour of simulated time at 10 kHz (36 million steps) of the
//! paper's adaptive controller with its sub-task, with 14-bit encoder quantization and
//! velocity noise, parameter projection on. φ̂ must stay in its box, nothing may become
//! NaN, and the tracking error must stay below a stated bound after the start-up transient.
//!
//! `SOAK_SECONDS` shortens the run (CI uses the full hour only if it fits; see xtask).

use controller_core::plant::Plant;
use controller_core::*;
use nalgebra::{SVector, Vector3};

/// Tracking error bound after the first 10 s, m.
const TRACKING_BOUND: f64 = 0.005;
/// Sub-task error bound after the first 10 s, rad.
const SUBTASK_BOUND: f64 = 0.02;

/// xorshift64* with a Box–Muller normal: deterministic, dependency-free noise.
struct Noise(u64);
impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

fn quantize(angle: f64) -> f64 {
    let lsb = 2.0 * std::f64::consts::PI / 16384.0;
    (angle / lsb).round() * lsb
}

#[test]
fn one_hour_at_10_khz_with_noise_and_projection() {
    let seconds: f64 = std::env::var("SOAK_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3600.0);
    let dt = 1e-4;
    let plant = Plant::<f64>::paper();
    let phi = plant.params.to_vector();
    let mut config = ControllerConfig::paper_adaptive(dt);
    let lower = ParameterVector::zeros();
    let upper = phi * 3.0;
    if let ModelKnowledge::Adaptive(a) = &mut config.model {
        a.bounds = Some(ParameterBounds { lower, upper });
    }
    let subtask = AnySubTask::JointTarget(JointTarget {
        joint: Joint::Second,
        target: 1.0,
    });
    let mut controller = Controller::new(config, subtask).expect("valid configuration");
    let circle = Circle::paper();
    let mut noise = Noise(0x9E37_79B9_7F4A_7C15);
    let mut x = SVector::<f64, 6>::from([0.1, 0.5, 1.5, 0.0, 0.0, 0.0]);
    let steps = (seconds / dt).round() as u64;
    let (mut worst_e, mut worst_ys, mut flagged) = (0.0f64, 0.0f64, 0u64);
    for k in 0..steps {
        let t = k as f64 * dt;
        let q = Vector3::new(quantize(x[0]), quantize(x[1]), quantize(x[2]));
        let qd = Vector3::new(x[3], x[4], x[5])
            + Vector3::new(noise.normal(), noise.normal(), noise.normal()) * 0.01;
        let out = controller
            .step(&q, &qd, &circle.sample(t))
            .expect("the soak never feeds bad input");
        let est = controller.parameters();
        assert!(
            est.iter()
                .zip(lower.iter().zip(upper.iter()))
                .all(|(p, (lo, hi))| p >= lo && p <= hi),
            "φ̂ left its box at t = {t}"
        );
        flagged += (out.flags.singular || out.flags.saturated) as u64;
        if t >= 10.0 {
            worst_e = worst_e.max(out.task_error.norm());
            worst_ys = worst_ys.max(out.subtask_value.abs());
        }
        let tau = out.torque;
        x = plant
            .advance(t, &x, dt, 1, |_| tau)
            .unwrap_or_else(|e| panic!("plant failed at t = {t}: {e}"));
        assert!(
            x.iter().all(|v| v.is_finite()),
            "plant state non-finite at t = {t}"
        );
    }
    println!(
        "soak {seconds} s ({steps} steps): max|e| after 10 s = {:.3} mm, max|y_s| = {:.4} rad, \
         singular/saturated steps = {flagged}, φ̂ = {:?}",
        worst_e * 1e3,
        worst_ys,
        controller.parameters().as_slice()
    );
    assert!(
        worst_e < TRACKING_BOUND,
        "tracking error {worst_e} m exceeds {TRACKING_BOUND} m"
    );
    assert!(
        worst_ys < SUBTASK_BOUND,
        "sub-task error {worst_ys} rad exceeds {SUBTASK_BOUND} rad"
    );
}
