//! The host benchmark's naive baseline computes the same τ and φ̂ update as the core, so
//! the criterion comparison is like for like.

#[path = "../benches/naive.rs"]
mod naive;

use controller_core::DynamicParameters;
use cortex_m_bench::{adaptive_estimate, StepKind, REQUIRED_STATES, STATES};
use naive::Naive;

fn phi(kind: StepKind) -> [f64; 12] {
    let v = match kind {
        StepKind::Exact => DynamicParameters::<f64>::paper().to_vector(),
        _ => adaptive_estimate::<f64>(),
    };
    v.into()
}

#[test]
fn naive_step_equals_the_core_step() {
    for kind in [StepKind::Exact, StepKind::Adaptive] {
        for s in STATES.iter().take(REQUIRED_STATES) {
            let mut core = kind.controller::<f64>().unwrap();
            let mut naive = Naive::<f64>::new(&phi(kind), kind == StepKind::Adaptive);
            let d = s.desired::<f64>();
            for _ in 0..3 {
                let tc = core.step(&s.theta(), &s.theta_dot(), &d).unwrap().torque;
                let tn = naive.step(
                    &s.theta,
                    &s.theta_dot,
                    &d.position.into(),
                    &d.velocity.into(),
                    &d.acceleration.into(),
                );
                let err = (tc - nalgebra::Vector3::new(tn[0], tn[1], tn[2])).amax() / tc.amax();
                assert!(err < 1e-9, "{kind:?} at {s:?}: τ differs by {err:e} (relative)");
            }
            let phi_err = (core.parameters()
                - nalgebra::SVector::<f64, 12>::from_iterator(naive.phi.iter().copied()))
            .amax();
            assert!(phi_err < 1e-12, "{kind:?}: φ̂ differs by {phi_err:e}");
        }
    }
}
