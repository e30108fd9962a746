//! The sampled-data check with the velocity observer, predicted against
//! measured: the real servo loop at 10 kHz on the host rig with a drive that is nearly an
//! ideal torque source (R = 50 Ω: back-EMF damping 0.18 instead of 18 N·m·s/rad), tracking
//! the circle with the sub-task on. Measured: the smallest observer bandwidth b that tracks
//! (bisection; a run tracks if it ends armed with max|e| 10–20 s < 2 mm). Predicted:
//! `observer_gain_limit` at the smallest λ_min(M) met along the stable run's path.

use controller_core::model::dynamics::inertia;
use controller_core::model::trig::JointTrig;
use controller_core::stability::{observer_gain_limit, smallest_eigenvalue, ActuationDelay};
use controller_core::{Circle, DynamicParameters, Trajectory};
use firmware_example::board;
use firmware_example::sim::{sim_encoders, sim_motors, Rig};
use firmware_example::{ServoLoop, State};
use nalgebra::Vector3;

const RATE_HZ: f32 = 10_000.0;

/// (tracks, smallest λ_min(M) along the path after 10 s).
fn run(bandwidth: f32) -> (bool, f64) {
    let mut m = board::motor();
    m.winding_resistance = 50.0;
    m.bus_voltage = 2400.0;
    let mut config = board::servo_config(RATE_HZ, u32::MAX, ActuationDelay::None);
    config.velocity_bandwidth = bandwidth;
    // The loop's own stability is measured here: the supervisor would stop a run near the
    // boundary (over-speed) before the tracking error shows it, and these noise-free
    // encoders would look frozen to it.
    config.supervision = None;
    let mut rig = Rig::paper_at(board::HOME);
    let mut servo = ServoLoop::new(
        config,
        board::adaptation(),
        board::null_space(),
        board::trajectory(),
        sim_encoders(board::encoder()),
        sim_motors(m, 60_000),
    )
    .expect("valid configuration");
    rig.sense(servo.encoders_mut());
    servo.arm(Some(board::HOME)).expect("arms");
    let params = DynamicParameters::<f64>::paper();
    let circle = Circle::<f64>::paper();
    let (mut worst, mut lambda) = (0.0f64, f64::INFINITY);
    for k in 0..200_000u32 {
        if servo.tick().is_err() {
            return (false, lambda);
        }
        assert!(rig.actuate(servo.motors_mut(), 1e-4));
        rig.sense(servo.encoders_mut());
        if k >= 100_000 {
            let trig = JointTrig::new(&rig.theta());
            let x = controller_core::model::kinematics::Kinematics::new(
                &rig.plant.geometry,
                &trig,
                &Vector3::zeros(),
            )
            .position;
            worst = worst.max((circle.sample(f64::from(k + 1) * 1e-4).position - x).norm());
            if k % 10 == 0 {
                lambda = lambda.min(smallest_eigenvalue(&inertia(&params, &trig)));
            }
        }
    }
    (servo.state() == State::Armed && worst < 2e-3, lambda)
}

#[test]
fn the_observer_aware_check_predicts_the_slowest_observer_that_tracks() {
    let (mut unstable, mut stable) = (400.0f32, 2500.0f32);
    assert!(!run(unstable).0, "b = {unstable} tracks");
    let (ok, lambda) = run(stable);
    assert!(ok, "b = {stable} does not track");
    while stable - unstable > 10.0 {
        let mid = 0.5 * (stable + unstable);
        if run(mid).0 {
            stable = mid;
        } else {
            unstable = mid;
        }
    }
    let k_r = 20.0;
    let a = 1e-4 * k_r / lambda;
    // The smallest c with a < observer_gain_limit(c): bisection.
    let (mut lo, mut hi) = (1e-4f64, 0.5f64);
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if a < observer_gain_limit(mid, ActuationDelay::None) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let predicted = hi / 1e-4;
    eprintln!(
        "observer at 10 kHz, stiff drive: measured slowest tracking b = {unstable:.0}..{stable:.0} rad/s; \
         predicted {predicted:.0} rad/s (λ_min on the path {lambda:.5} kg·m², a = {a:.3}; \
         continuous-time limit K_r/(2 λ_min) = {:.0} rad/s)",
        k_r / (2.0 * lambda)
    );
    // The prediction must see the HIL's finding (500 rad/s unstable) and stay within a
    // factor 1.5 of the measured boundary.
    assert!(predicted > 500.0);
    assert!(predicted < 1.5 * f64::from(stable) && predicted > f64::from(unstable) / 1.5);
}
