//! Far outside normal operation — joint speeds of tens of rad/s near a singularity or a
//! degenerate sub-task — the demanded torque reaches 10³–10⁷ N·m, and in f32 its large,
//! cancelling terms round so badly that a small component can change sign. A clipped joint
//! must never be pushed the wrong way at full torque: `Controller::saturate` keeps τ's
//! direction beyond an overload of 8 and refuses (`StepError::Overload`) where f32 no longer
//! resolves the direction. Measured here against the f64 law at 200 000 such states.

use controller_core::*;
use nalgebra::{Vector2, Vector3};

const LIMIT: f64 = 20.0;

fn spec<T: Real>(target: f64) -> ControllerSpec<T> {
    let mut s = ControllerSpec::<T>::paper_adaptive(T::lit(1e-4));
    s.config.torque_limit = [T::lit(LIMIT); 3];
    if let ModelKnowledge::Adaptive(a) = &mut s.model {
        a.initial_estimate = DynamicParameters::<T>::paper().to_vector();
    }
    s.null_space = NullSpaceChoice::Asymptotic {
        subtask: AnySubTask::JointTarget(JointTarget {
            joint: Joint::First,
            target: T::lit(target),
        }),
    };
    s
}

/// xorshift64: deterministic states without a dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The f64 step and the f32 step (or its error) at one state.
type Pair = (StepOutput<f64>, Result<StepOutput<f32>, StepError>);

/// [`Pair`] at one state; `None` if the f64 law refuses it.
fn both(q: [f64; 3], qd: [f64; 3], target: f64) -> Option<Pair> {
    let d64 = DesiredSample {
        position: Vector2::new(0.5, 0.5),
        velocity: Vector2::new(0.1, 0.0),
        acceleration: Vector2::zeros(),
    };
    let d32 = DesiredSample {
        position: Vector2::new(0.5f32, 0.5),
        velocity: Vector2::new(0.1, 0.0),
        acceleration: Vector2::zeros(),
    };
    let mut c64 = AnyController::new(spec::<f64>(target)).ok()?;
    let mut c32 = AnyController::new(spec::<f32>(target)).ok()?;
    let a = c64.step(&Vector3::from(q), &Vector3::from(qd), &d64).ok()?;
    let before = *c32.parameters();
    let b = c32.step(
        &Vector3::from(q.map(|v| v as f32)),
        &Vector3::from(qd.map(|v| v as f32)),
        &d32,
    );
    if b.is_err() {
        assert_eq!(*c32.parameters(), before, "a refused step changed φ̂");
    }
    Some((a, b))
}

#[test]
fn no_clipped_joint_is_pushed_the_wrong_way() {
    let mut rng = Rng(7);
    let (mut states, mut refused, mut worst_flip) = (0u32, 0u32, 0.0f64);
    // The state the review found (−20 N·m in f32 against +20 in f64 on joint 3) first.
    let mut cases = vec![([2.0259, -0.12855, 0.03], [-7.02, -0.69, -24.4], 0.3)];
    for _ in 0..200_000 {
        let s = 0.3 * (rng.next() - 0.5);
        let q = [rng.next() * 6.0 - 3.0, s, s * (rng.next() * 2.0 - 1.0)];
        let qd = [0, 1, 2].map(|_| (rng.next() - 0.5) * 200.0);
        cases.push((q, qd, rng.next() * 4.0 - 2.0));
    }
    for (q, qd, target) in cases {
        let Some((a, b)) = both(q, qd, target) else {
            continue;
        };
        states += 1;
        let Ok(b) = b else {
            refused += 1;
            continue;
        };
        for i in 0..3 {
            let (x, y) = (a.torque[i], f64::from(b.torque[i]));
            assert!(y.abs() <= LIMIT * (1.0 + 1e-6));
            if x * y < 0.0 {
                worst_flip = worst_flip.max(x.abs().min(y.abs()));
            }
        }
    }
    println!(
        "{states} states: {refused} refused in f32 (overload beyond 839), worst wrong-way torque {worst_flip:.3} N·m"
    );
    assert!(states > 150_000 && refused > 0);
    assert!(
        worst_flip <= 1.0,
        "a joint is pushed the wrong way with {worst_flip} N·m"
    );
}

#[test]
fn moderate_saturation_clips_each_joint_and_large_overloads_keep_the_direction() {
    let c = AnyController::new(spec::<f64>(0.3)).expect("valid");
    let (plain, saturated) = c.saturate(&Vector3::new(150.0, -3.0, 25.0)).expect("resolved");
    assert!(saturated);
    assert_eq!(
        plain,
        Vector3::new(LIMIT, -3.0, LIMIT),
        "overload √Σ(τᵢ/Lᵢ)² = 7.6: a plain clip"
    );
    let demand = Vector3::new(1e4, -30.0, 100.0);
    let (kept, _) = c.saturate(&demand).expect("resolved");
    let scale = 8.0 / (demand / LIMIT).norm();
    assert!(
        (kept - Vector3::new(LIMIT, -30.0 * scale, 100.0 * scale)).amax() < 1e-12,
        "{kept}"
    );
    // Continuous at the switch: an overload of 8 gives the same τ either way.
    let at = |f: f64| {
        c.saturate(&Vector3::new(f * LIMIT, -50.0, 3.0))
            .expect("resolved")
            .0
    };
    assert!((at(8.0 + 1e-9) - at(8.0)).amax() < 1e-6);
    // Not finite: refused as such.
    assert_eq!(
        c.saturate(&Vector3::new(f64::NAN, 0.0, 0.0)),
        Err(StepError::Numerical)
    );
    assert_eq!(
        c.saturate(&Vector3::new(0.0, f64::INFINITY, 0.0)),
        Err(StepError::Numerical)
    );
    // Not finite: refused as such.
    assert_eq!(
        c.saturate(&Vector3::new(f64::NAN, 0.0, 0.0)),
        Err(StepError::Numerical)
    );
    assert_eq!(
        c.saturate(&Vector3::new(0.0, f64::INFINITY, 0.0)),
        Err(StepError::Numerical)
    );
    // Beyond what the type resolves: refused, for f32 at 839 times the limit.
    let c32 = AnyController::new(spec::<f32>(0.3)).expect("valid");
    assert!(c32.saturate(&Vector3::new(800.0 * 20.0, 1.0, 1.0)).is_ok());
    assert_eq!(
        c32.saturate(&Vector3::new(900.0 * 20.0, 1.0, 1.0)),
        Err(StepError::Overload)
    );
    assert!(
        c.saturate(&Vector3::new(1e7 * 20.0, 1.0, 1.0)).is_ok(),
        "f64 resolves it"
    );
}
