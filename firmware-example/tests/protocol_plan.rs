//! The commanded trajectory: the blend meets its boundary conditions, its derivatives are
//! the derivatives of its position (central differences), a switch is C², and every plan
//! the checks accept stays within the limits they promise.

use controller_core::{ArmGeometry, Circle, DesiredSample, Trajectory};
use firmware_example::protocol::messages::{Reason, TrajectorySpec};
use firmware_example::protocol::plan::{plan, Blend, PlanLimits};
use nalgebra::Vector2;
use proptest::prelude::*;

fn limits() -> PlanLimits {
    PlanLimits::new(&ArmGeometry::paper(), 0.02, 1.0, 10.0, 0.05)
}

fn sample_state() -> impl Strategy<Value = DesiredSample<f32>> {
    (
        0.3f32..0.8,
        0.2f32..0.7,
        -0.3f32..0.3,
        -0.3f32..0.3,
        -2.0f32..2.0,
        -2.0f32..2.0,
    )
        .prop_map(|(x, z, vx, vz, ax, az)| DesiredSample {
            position: Vector2::new(x, z),
            velocity: Vector2::new(vx, vz),
            acceleration: Vector2::new(ax, az),
        })
}

fn close(a: Vector2<f32>, b: Vector2<f32>, tol: f32) -> bool {
    (a - b).norm() <= tol * (1.0 + b.norm())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    #[test]
    fn a_blend_starts_at_the_state_and_ends_at_rest(from in sample_state(), tx in 0.3f32..0.8, tz in 0.2f32..0.7, d in 0.2f32..5.0) {
        let b = Blend::new(&from, [tx, tz], d);
        let s0 = b.sample(0.0);
        prop_assert!(close(s0.position, from.position, 1e-6));
        prop_assert!(close(s0.velocity, from.velocity, 1e-5));
        prop_assert!(close(s0.acceleration, from.acceleration, 1e-4));
        let end = Vector2::new(tx, tz);
        let s1 = b.sample(d * (1.0 - 1e-6));
        prop_assert!(close(s1.position, end, 1e-5));
        prop_assert!(s1.velocity.norm() < 1e-3 && s1.acceleration.norm() < 1e-2);
        let after = b.sample(d + 1.0);
        prop_assert_eq!(after, DesiredSample::hold(end));
    }

    #[test]
    fn blend_derivatives_are_central_differences(from in sample_state(), tx in 0.3f32..0.8, tz in 0.2f32..0.7, d in 0.5f32..5.0, s in 0.05f32..0.95) {
        let b = Blend::new(&from, [tx, tz], d);
        let t = s * d;
        let h = 1e-3 * d;
        let (m, c, p) = (b.sample(t - h), b.sample(t), b.sample(t + h));
        let v = (p.position - m.position) / (2.0 * h);
        let a = (p.velocity - m.velocity) / (2.0 * h);
        // f32 differences: rounding of x over h dominates (≈ 1e-7 · |x| / h).
        let scale_v = 1.0 + (from.velocity.norm() + 1.0 / d);
        let scale_a = 1.0 + (from.acceleration.norm() + 1.0 / (d * d));
        prop_assert!((v - c.velocity).norm() < 2e-3 * scale_v, "v {} vs {}", v, c.velocity);
        prop_assert!((a - c.acceleration).norm() < 2e-2 * scale_a, "a {} vs {}", a, c.acceleration);
    }

    /// Whatever the checks accept stays within the reach, speed and acceleration limits at
    /// every sampled instant, blend and path.
    #[test]
    fn accepted_plans_keep_their_promises(
        from in sample_state(),
        cx in 0.2f32..0.9, cz in -0.3f32..0.8, r in 0.0f32..0.3, w in -10.0f32..10.0, k in 0.05f32..5.0, lead in 0.0f32..4.0,
        circle in any::<bool>(),
    ) {
        let spec = if circle {
            TrajectorySpec::Circle { center: [cx, cz], radius: r, angular_rate: w, ramp_rate: k, lead_in: lead }
        } else {
            TrajectorySpec::MoveTo { target: [cx, cz], duration: lead }
        };
        let l = limits();
        if let Ok(p) = plan(&spec, &from, &l) {
            let mut worst = (0.0f32, 0.0f32);
            for i in 0..4000 {
                let t = i as f32 * 0.003;
                let s = p.sample(t);
                let d = s.position.norm();
                prop_assert!(d >= l.reach[0] - 1e-5 && d <= l.reach[1] + 1e-5, "t = {t}: |x| = {d}");
                worst.0 = worst.0.max(s.velocity.norm());
                worst.1 = worst.1.max(s.acceleration.norm());
            }
            // The start velocity may itself exceed nothing: it is the state in force.
            let v_limit = l.max_speed.max(from.velocity.norm()) * 1.001;
            let a_limit = l.max_acceleration.max(from.acceleration.norm()) * 1.001;
            prop_assert!(worst.0 <= v_limit, "speed {} > {}", worst.0, v_limit);
            prop_assert!(worst.1 <= a_limit, "acceleration {} > {}", worst.1, a_limit);
        }
    }
}

/// The circle's speed and acceleration bounds hold and are not loose: at the fastest rate
/// the checks allow, the sampled peaks reach a good part of the limits.
#[test]
fn the_circle_bounds_hold_and_are_reasonably_tight() {
    let l = limits();
    let from = DesiredSample::hold(Vector2::new(0.5, 0.5));
    for (r, k) in [(0.1f32, 0.3f32), (0.05, 3.0), (0.2, 0.05), (0.01, 1.0)] {
        let spec = |w: f32| TrajectorySpec::Circle {
            center: [0.5, 0.5],
            radius: r,
            angular_rate: w,
            ramp_rate: k,
            lead_in: 0.0,
        };
        let Err(refusal) = plan(&spec(1e3), &from, &l) else {
            panic!("1000 rad/s accepted")
        };
        let Reason::OutOfRange { max: w, .. } = refusal.reason else {
            panic!("{refusal}")
        };
        assert!(plan(&spec(w), &from, &l).is_ok());
        let c = Circle {
            center: [0.5f32, 0.5],
            radius: r,
            angular_rate: w,
            ramp_rate: k,
        };
        let (mut v, mut a) = (0.0f32, 0.0f32);
        for i in 0..200_000 {
            let s = c.sample(i as f32 * 1e-4);
            v = v.max(s.velocity.norm());
            a = a.max(s.acceleration.norm());
        }
        eprintln!(
            "R = {r} m, k = {k}: fastest ω = {w:.3} rad/s, peak speed {v:.3} m/s (limit 1), peak acceleration {a:.3} m/s² (limit 10)"
        );
        assert!(v <= l.max_speed && a <= l.max_acceleration);
        assert!(
            v > 0.7 * l.max_speed || a > 0.7 * l.max_acceleration,
            "bounds too loose"
        );
    }
}
