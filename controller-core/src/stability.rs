//! A sampled-data stability check of the gains against the sample period, for start-up.
//!
//! The paper's analysis is continuous-time. A digital controller holds τ over each period
//! T_s, and the fastest closed-loop mode is the velocity loop M θ̈ ≈ −K_r θ̇ + (slow terms):
//! under a zero-order hold with τ applied at the sample it was computed from, the error
//! of that mode is multiplied by the eigenvalues of I − T_s M⁻¹K_r every period (the
//! forward-Euler map of the fast mode). They lie in (−1, 1) iff T_s λ_max(M⁻¹K_r) < 2, and
//! λ_max(M⁻¹K_r) ≤ max K_r / λ_min(M). With one period of computational delay the bound
//! halves (z² − z + a = 0 is stable iff a < 1). The adaptation (35), discretised by
//! forward Euler, is far slower for any Γ of practical size and is not the binding limit.
//!
//! λ_min(M) depends on θ₂ and θ₃ only; it is found over a grid of the joint ranges the
//! arm can reach, by bisection on Sylvester's criterion — bounded work, no iteration to
//! convergence, no trigonometry beyond one `sin_cos` per grid line.

use crate::control::config::ControllerConfig;
use crate::model::dynamics::inertia;
use crate::model::params::DynamicParameters;
use crate::model::trig::JointTrig;
use crate::scalar::Real;
use nalgebra::{Matrix3, Vector3};

/// When τ is applied relative to the sample it was computed from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ActuationDelay {
    /// τₖ applied at sample k (computation much shorter than the period): T_s a < 2.
    None,
    /// τₖ applied at sample k+1 (computed during the period): T_s a < 1.
    OneSample,
}

/// Where the check looks for the smallest inertia eigenvalue.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct JointRange<T> {
    /// [min, max] of θ₂ in rad.
    pub theta2: [T; 2],
    /// [min, max] of θ₃ in rad.
    pub theta3: [T; 2],
}

impl<T: Real> JointRange<T> {
    /// All of joint space (θ₂, θ₃ ∈ [−π, π]).
    pub fn full() -> Self {
        let pi = T::pi();
        Self {
            theta2: [-pi, pi],
            theta3: [-pi, pi],
        }
    }
}

/// The outcome of [`check_sampled_data`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SampledDataReport<T> {
    /// T_s checked, s.
    pub sample_period: T,
    /// The smallest eigenvalue of M found over the range, kg·m².
    pub min_inertia_eigenvalue: T,
    /// a = T_s · max K_r / λ_min(M): the fast mode's per-sample gain.
    pub loop_gain: T,
    /// The bound a must stay under (2 or 1, see [`ActuationDelay`]).
    pub limit: T,
    /// The largest T_s that passes, s.
    pub max_stable_period: T,
    /// `loop_gain · margin < limit`.
    pub stable: bool,
}

/// Grid lines per joint for the λ_min search (5.6° steps over a full turn).
pub const GRID_LINES: usize = 64;

/// Checks the configured K_r and sample period against the inertia of `nominal` over
/// `range`. `margin` ≥ 1 demands `loop_gain · margin < limit` (1.25 is a sensible default:
/// it covers the grid's resolution and a 20 % error in the nominal inertia).
pub fn check_sampled_data<T: Real>(
    config: &ControllerConfig<T>,
    nominal: &DynamicParameters<T>,
    range: &JointRange<T>,
    delay: ActuationDelay,
    margin: T,
) -> SampledDataReport<T> {
    let lambda = min_inertia_eigenvalue(nominal, range);
    let k_max = config.gains.k_r.iter().fold(T::zero(), |a, &k| a.max(k));
    let limit = match delay {
        ActuationDelay::None => T::lit(2.0),
        ActuationDelay::OneSample => T::one(),
    };
    let loop_gain = config.sample_period * k_max / lambda;
    let margin = if margin.finite() && margin >= T::one() {
        margin
    } else {
        T::one()
    };
    let stable = lambda > T::zero() && loop_gain.finite() && loop_gain * margin < limit;
    SampledDataReport {
        sample_period: config.sample_period,
        min_inertia_eigenvalue: lambda,
        loop_gain,
        limit,
        max_stable_period: if lambda > T::zero() {
            limit * lambda / (k_max * margin)
        } else {
            T::zero()
        },
        stable,
    }
}

/// min over the grid of λ_min(M(θ₂, θ₃)); 0 if M fails to be positive definite anywhere.
pub fn min_inertia_eigenvalue<T: Real>(params: &DynamicParameters<T>, range: &JointRange<T>) -> T {
    let steps = T::lit((GRID_LINES - 1) as f64);
    let mut lowest = T::max_value().unwrap_or_else(T::one);
    for i in 0..GRID_LINES {
        let t2 = range.theta2[0] + (range.theta2[1] - range.theta2[0]) * T::lit(i as f64) / steps;
        for j in 0..GRID_LINES {
            let t3 = range.theta3[0] + (range.theta3[1] - range.theta3[0]) * T::lit(j as f64) / steps;
            let trig = JointTrig::new(&Vector3::new(T::zero(), t2, t3));
            let m = inertia(params, &trig);
            lowest = lowest.min(smallest_eigenvalue(&m));
        }
    }
    lowest.max(T::zero())
}

/// λ_min of a symmetric 3×3 matrix by 48 bisection steps on Sylvester's criterion
/// (M − λI positive definite ⇔ its leading minors are positive); 0 if M is not positive
/// definite. Bracket: 0 ≤ λ_min ≤ min diagonal entry.
pub fn smallest_eigenvalue<T: Real>(m: &Matrix3<T>) -> T {
    let positive_definite = |shift: T| {
        let a = m - Matrix3::identity() * shift;
        let d1 = a.m11;
        let d2 = a.m11 * a.m22 - a.m12 * a.m21;
        d1 > T::zero() && d2 > T::zero() && a.determinant() > T::zero()
    };
    if !positive_definite(T::zero()) {
        return T::zero();
    }
    let mut lo = T::zero();
    let mut hi = m.m11.min(m.m22).min(m.m33);
    for _ in 0..48 {
        let mid = (lo + hi) * T::lit(0.5);
        if positive_definite(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}
