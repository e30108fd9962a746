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
use nalgebra::{Matrix3, Matrix4, Vector3};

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

/// The velocity the fast mode is fed back through: a tracking observer of bandwidth b on the
/// sampled angle (θ̂ ← θ̂ + T_s ω̂, then ε = θ − θ̂, θ̂ += 2b T_s ε, ω̂ += b² T_s ε: the
/// firmware's `TrackingObserver`). Its lag is what makes a 500 rad/s observer unstable at
/// 10 kHz although the loop gain alone passes.
///
/// For the fast mode λ θ̈ = −K ω̂ under a zero-order hold, in the scaled state
/// (E = (θ − θ̂)/T_s, θ̇, ω̂) just before sample k and with a = T_s K/λ, c = b T_s:
///
/// ```text
/// ω̂' = c² E + (1 − c²) ω̂
/// θ̇' = θ̇ − a ω̂'                       (τₖ acts at once; one sample later with
/// E'  = E + θ̇ − a ω̂'/2 − ω̂ − 2c(E − ω̂)    ActuationDelay::OneSample)
/// ```
///
/// The mode is stable iff the roots of that map's characteristic polynomial lie inside the
/// unit circle (Schur–Cohn test: bounded work, no eigenvalue iteration). The slow terms
/// (α, k_s, the adaptation) and any drive damping are left out, as in [`check_sampled_data`].
pub fn observer_mode_stable<T: Real>(a: T, c: T, delay: ActuationDelay) -> bool {
    if !(a.finite() && c.finite() && a > T::zero() && c > T::zero()) {
        return false;
    }
    let (one, two, half) = (T::one(), T::lit(2.0), T::lit(0.5));
    let c2 = c * c;
    // Rows act on (E, θ̇, ω̂, u) with u the torque (scaled) still to be applied.
    let m = match delay {
        ActuationDelay::None => Matrix4::new(
            one - two * c - half * a * c2,
            one,
            -one + two * c - half * a * (one - c2),
            T::zero(),
            -a * c2,
            one,
            -a * (one - c2),
            T::zero(),
            c2,
            T::zero(),
            one - c2,
            T::zero(),
            T::zero(),
            T::zero(),
            T::zero(),
            T::zero(),
        ),
        ActuationDelay::OneSample => Matrix4::new(
            one - two * c,
            one,
            two * c - one,
            -half,
            T::zero(),
            one,
            T::zero(),
            -one,
            c2,
            T::zero(),
            one - c2,
            T::zero(),
            a * c2,
            T::zero(),
            a * (one - c2),
            T::zero(),
        ),
    };
    schur_stable(&characteristic_polynomial(&m))
}

/// The largest per-sample gain a = T_s K/λ for which [`observer_mode_stable`] holds with
/// observer c = b T_s (bisection over (0, 2]; the stable set is an interval from 0, which the
/// tests check by scanning).
pub fn observer_gain_limit<T: Real>(c: T, delay: ActuationDelay) -> T {
    let (mut lo, mut hi) = (T::zero(), T::lit(2.0));
    if observer_mode_stable(hi, c, delay) {
        return hi;
    }
    for _ in 0..40 {
        let mid = (lo + hi) * T::lit(0.5);
        if observer_mode_stable(mid, c, delay) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// [`check_sampled_data`] with the velocity observer of bandwidth `observer_bandwidth` (rad/s)
/// in the loop: `limit` becomes the largest stable loop gain for c = b T_s, and
/// `max_stable_period` the largest T_s (the observer's c moves with it) that passes.
pub fn check_sampled_data_with_observer<T: Real>(
    config: &ControllerConfig<T>,
    nominal: &DynamicParameters<T>,
    range: &JointRange<T>,
    delay: ActuationDelay,
    margin: T,
    observer_bandwidth: T,
) -> SampledDataReport<T> {
    let base = check_sampled_data(config, nominal, range, delay, margin);
    let margin = if margin.finite() && margin >= T::one() {
        margin
    } else {
        T::one()
    };
    let b = observer_bandwidth;
    let lambda = base.min_inertia_eigenvalue;
    let limit = observer_gain_limit(b * config.sample_period, delay);
    let stable = base.stable && base.loop_gain * margin < limit;
    // Largest T_s with T_s K margin/λ below the limit at c = b T_s: bisection under the
    // observer-free bound.
    let k_max = if base.sample_period > T::zero() {
        base.loop_gain * lambda / base.sample_period
    } else {
        T::zero()
    };
    let passes = |t: T| observer_mode_stable(t * k_max * margin / lambda, b * t, delay);
    let (mut lo, mut hi) = (T::zero(), base.max_stable_period);
    if lambda > T::zero() && k_max > T::zero() && b > T::zero() {
        for _ in 0..40 {
            let mid = (lo + hi) * T::lit(0.5);
            if passes(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
    }
    SampledDataReport {
        limit,
        max_stable_period: lo,
        stable,
        ..base
    }
}

/// Coefficients c₀..c₄ (c₄ = 1) of det(zI − A), by Faddeev–LeVerrier (four steps).
fn characteristic_polynomial<T: Real>(a: &Matrix4<T>) -> [T; 5] {
    let mut c = [T::zero(), T::zero(), T::zero(), T::zero(), T::one()];
    let mut m = Matrix4::<T>::zeros();
    let mut prev = T::one();
    for (k, slot) in (1..=4).zip([3usize, 2, 1, 0]) {
        m = a * m + Matrix4::identity() * prev;
        let next = -(a * m).trace() / T::lit(k as f64);
        if let Some(s) = c.get_mut(slot) {
            *s = next;
        }
        prev = next;
    }
    c
}

/// Schur–Cohn–Jury: all roots of Σ cᵢ zⁱ strictly inside the unit circle. Each step needs
/// |c₀| < |cₙ| and reduces the degree by one with dᵢ = cₙ cᵢ₊₁ − c₀ cₙ₋₁₋ᵢ.
fn schur_stable<T: Real>(coefficients: &[T; 5]) -> bool {
    let mut p = *coefficients;
    for n in (1..=4usize).rev() {
        let (Some(&first), Some(&last)) = (p.first(), p.get(n)) else {
            return false;
        };
        if !first.finite() || !last.finite() || first.abs() >= last.abs() {
            return false;
        }
        let mut next = [T::zero(); 5];
        for (i, slot) in next.iter_mut().enumerate().take(n) {
            let up = p.get(i + 1).copied().unwrap_or_else(T::zero);
            let mirror = p.get(n - 1 - i).copied().unwrap_or_else(T::zero);
            *slot = last * up - first * mirror;
        }
        p = next;
    }
    true
}

#[cfg(test)]
#[allow(clippy::indexing_slicing)]
mod observer_tests {
    use super::*;

    /// The spectral radius of the loop, estimated by iterating its recurrences themselves
    /// (not the matrix): the mean growth per step over the last 10 000 of 30 000 steps.
    fn growth_rate(a: f64, c: f64, delay: ActuationDelay) -> f64 {
        let (mut e, mut v, mut w, mut u) = (0.3f64, 1.0f64, -0.2f64, 0.1f64);
        let mut log_growth = 0.0;
        for k in 0..30_000 {
            let w1 = c * c * e + (1.0 - c * c) * w;
            let applied = match delay {
                ActuationDelay::None => a * w1,
                ActuationDelay::OneSample => u,
            };
            let e1 = e + v - applied / 2.0 - w - 2.0 * c * (e - w);
            v -= applied;
            u = a * w1;
            e = e1;
            w = w1;
            let n = (e * e + v * v + w * w + u * u).sqrt();
            (e, v, w, u) = (e / n, v / n, w / n, u / n);
            if k >= 20_000 {
                log_growth += n.ln();
            }
        }
        (log_growth / 10_000.0).exp()
    }

    #[test]
    fn the_schur_test_agrees_with_iterating_the_loop() {
        for delay in [ActuationDelay::None, ActuationDelay::OneSample] {
            for &c in &[0.02, 0.05, 0.1, 0.25, 0.5] {
                let limit: f64 = observer_gain_limit(c, delay);
                assert!(limit > 0.0 && limit <= 2.0);
                // Inside the limit the loop decays, outside it grows; and the stable set is
                // an interval from 0.
                assert!(growth_rate(0.8 * limit, c, delay) < 1.0, "{c} {limit}");
                if limit < 2.0 {
                    assert!(growth_rate(1.25 * limit, c, delay) > 1.0, "{c} {limit}");
                }
                for i in 1..200 {
                    let a = limit * f64::from(i) / 200.0;
                    assert!(observer_mode_stable(a, c, delay), "a = {a}, c = {c}");
                }
            }
        }
    }

    #[test]
    fn a_fast_observer_recovers_the_loop_gain_bound_and_a_slow_one_shrinks_it() {
        let fast: f64 = observer_gain_limit(0.5, ActuationDelay::None);
        let slow: f64 = observer_gain_limit(0.05, ActuationDelay::None);
        let delayed: f64 = observer_gain_limit(0.5, ActuationDelay::OneSample);
        eprintln!("limit of a: c = 0.5 {fast}, c = 0.05 {slow}, c = 0.5 one sample late {delayed}");
        assert!(slow < fast && delayed < fast);
    }
}
