//! The Dormand–Prince 5(4) pair with error control, for continuous-time runs (the law inside
//! the ODE, φ̂ part of the state). Fixed-step RK4 (sampled data) is `controller_core::plant`'s.
//!
//! Generic over the state dimension, with a right-hand side that may fail (the controller
//! evaluated inside the RHS can refuse a state), so that a diverging run stops with a message
//! instead of integrating NaN.

use nalgebra::SVector;

/// Why an adaptive integration stopped.
#[derive(Debug, Clone, PartialEq)]
pub enum OdeError<E> {
    /// The right-hand side refused a state.
    Rhs(E),
    /// The step size fell below the minimum (stiffness or a discontinuity the method cannot
    /// resolve), at time `t`.
    StepTooSmall {
        /// Time reached, s.
        t: f64,
    },
}

/// Counters of an adaptive integration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct OdeStats {
    /// Accepted steps.
    pub accepted: u64,
    /// Rejected steps.
    pub rejected: u64,
    /// Right-hand side evaluations.
    pub evaluations: u64,
}

// Dormand–Prince 5(4) tableau (Hairer, Nørsett & Wanner, Solving ODEs I, Table 5.2).
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const B1: f64 = 35.0 / 384.0;
const B3: f64 = 500.0 / 1113.0;
const B4: f64 = 125.0 / 192.0;
const B5: f64 = -2187.0 / 6784.0;
const B6: f64 = 11.0 / 84.0;
// Error coefficients: 5th-order weights minus the embedded 4th-order ones.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

/// Dormand–Prince 5(4) with first-same-as-last and a standard step-size controller.
///
/// The error of each step is measured as the RMS over components of
/// errᵢ / (atol + rtol·max(|yᵢ|, |y_newᵢ|)); a step is accepted when that is ≤ 1.
#[derive(Debug, Clone)]
pub struct Dopri5<const N: usize> {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// Largest step allowed, s.
    pub max_step: f64,
    /// Smallest step allowed before giving up, s.
    pub min_step: f64,
    h: f64,
    fsal: Option<(f64, SVector<f64, N>)>,
    /// Counters.
    pub stats: OdeStats,
}

impl<const N: usize> Dopri5<N> {
    /// A fresh integrator with the given tolerances (initial step 1e-4 s).
    pub fn new(rtol: f64, atol: f64) -> Self {
        Self {
            rtol,
            atol,
            max_step: 1e-2,
            min_step: 1e-12,
            h: 1e-4,
            fsal: None,
            stats: OdeStats::default(),
        }
    }

    /// Advances `y` from `t0` to exactly `t1` with as many adaptive steps as needed.
    pub fn advance<E>(
        &mut self,
        f: &mut impl FnMut(f64, &SVector<f64, N>) -> Result<SVector<f64, N>, E>,
        t0: f64,
        y: &mut SVector<f64, N>,
        t1: f64,
    ) -> Result<(), OdeError<E>> {
        let mut t = t0;
        while t < t1 {
            let remaining = t1 - t;
            let last = self.h >= remaining * (1.0 - 1e-12);
            let h = if last { remaining } else { self.h.min(remaining) };
            let k1 = match self.fsal {
                Some((tf, k)) if tf == t => k,
                _ => {
                    self.stats.evaluations += 1;
                    f(t, y).map_err(OdeError::Rhs)?
                }
            };
            let (y_new, k7, err) = self.try_step(f, t, y, &k1, h).map_err(OdeError::Rhs)?;
            let factor = if err == 0.0 {
                5.0
            } else {
                (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
            };
            if err <= 1.0 && err.is_finite() {
                t = if last { t1 } else { t + h };
                *y = y_new;
                self.fsal = Some((t, k7));
                self.stats.accepted += 1;
                // A clipped last step says nothing about the step the error allows.
                if !last || factor < 1.0 {
                    self.h = (h * factor).min(self.max_step);
                }
            } else {
                self.stats.rejected += 1;
                self.fsal = Some((t, k1));
                self.h = h * if err.is_finite() { factor.min(1.0) } else { 0.2 };
                if self.h < self.min_step {
                    return Err(OdeError::StepTooSmall { t });
                }
            }
        }
        Ok(())
    }

    #[allow(clippy::type_complexity)]
    fn try_step<E>(
        &mut self,
        f: &mut impl FnMut(f64, &SVector<f64, N>) -> Result<SVector<f64, N>, E>,
        t: f64,
        y: &SVector<f64, N>,
        k1: &SVector<f64, N>,
        h: f64,
    ) -> Result<(SVector<f64, N>, SVector<f64, N>, f64), E> {
        self.stats.evaluations += 6;
        let k2 = f(t + C2 * h, &(y + k1 * (A21 * h)))?;
        let k3 = f(t + C3 * h, &(y + (k1 * A31 + k2 * A32) * h))?;
        let k4 = f(t + C4 * h, &(y + (k1 * A41 + k2 * A42 + k3 * A43) * h))?;
        let k5 = f(t + C5 * h, &(y + (k1 * A51 + k2 * A52 + k3 * A53 + k4 * A54) * h))?;
        let k6 = f(
            t + h,
            &(y + (k1 * A61 + k2 * A62 + k3 * A63 + k4 * A64 + k5 * A65) * h),
        )?;
        let y_new = y + (k1 * B1 + k3 * B3 + k4 * B4 + k5 * B5 + k6 * B6) * h;
        let k7 = f(t + h, &y_new)?;
        let e = (k1 * E1 + k3 * E3 + k4 * E4 + k5 * E5 + k6 * E6 + k7 * E7) * h;
        let mut sum = 0.0;
        for i in 0..N {
            let scale = self.atol + self.rtol * y[i].abs().max(y_new[i].abs());
            let q = e[i] / scale;
            sum += q * q;
        }
        let err = (sum / N as f64).sqrt();
        Ok((y_new, k7, err))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;
    use std::convert::Infallible;

    /// Damped oscillator ÿ + 2ζωẏ + ω²y = 0 with a closed-form solution.
    const OMEGA: f64 = 3.0;
    const ZETA: f64 = 0.1;

    fn rhs(_t: f64, y: &Vector2<f64>) -> Result<Vector2<f64>, Infallible> {
        Ok(Vector2::new(
            y[1],
            -2.0 * ZETA * OMEGA * y[1] - OMEGA * OMEGA * y[0],
        ))
    }

    fn exact(t: f64) -> Vector2<f64> {
        // y(0) = 1, ẏ(0) = 0.
        let wd = OMEGA * (1.0 - ZETA * ZETA).sqrt();
        let s = ZETA * OMEGA;
        let a = s / wd;
        let e = (-s * t).exp();
        let y = e * ((wd * t).cos() + a * (wd * t).sin());
        let yd =
            e * (-s * ((wd * t).cos() + a * (wd * t).sin()) + (-(wd * t).sin() + a * (wd * t).cos()) * wd);
        Vector2::new(y, yd)
    }

    #[test]
    fn exact_solution_satisfies_the_ode() {
        // Guards the reference itself: finite-difference derivative of the closed form.
        for &t in &[0.0, 0.7, 2.3] {
            let h = 1e-6;
            let d = (exact(t + h) - exact(t - h)) / (2.0 * h);
            let f = rhs(t, &exact(t)).unwrap_or_else(|e| match e {});
            assert!((d - f).norm() < 1e-6, "t = {t}: {d} vs {f}");
        }
    }

    #[test]
    fn dopri5_meets_its_tolerance_and_converges_as_tolerance_shrinks() {
        let mut errors = Vec::new();
        for tol in [1e-5, 1e-7, 1e-9, 1e-11] {
            let mut ode = Dopri5::<2>::new(tol, tol);
            ode.max_step = 1.0;
            let mut y = Vector2::new(1.0, 0.0);
            // Several output intervals, as in the simulator (CSV grid).
            let mut t = 0.0;
            for i in 1..=50 {
                let t1 = i as f64 * 0.1;
                ode.advance(&mut rhs, t, &mut y, t1).unwrap_or_else(|e| match e {
                    OdeError::Rhs(e) => match e {},
                    OdeError::StepTooSmall { t } => panic!("step too small at {t}"),
                });
                t = t1;
            }
            let err = (y - exact(5.0)).norm();
            assert!(err < 100.0 * tol, "tol {tol}: error {err}");
            errors.push((tol, err, ode.stats));
        }
        for w in errors.windows(2) {
            assert!(w[1].1 < w[0].1, "error must shrink with tolerance: {errors:?}");
        }
    }

    #[test]
    fn dopri5_fixed_step_order_is_five() {
        // With a huge tolerance and a max step, every step is accepted at h = max_step: the
        // error ratio for halved steps shows the order of the propagated 5th-order solution.
        let run = |h: f64| {
            let mut ode = Dopri5::<2>::new(1e3, 1e3);
            ode.max_step = h;
            ode.h = h;
            let mut y = Vector2::new(1.0, 0.0);
            ode.advance(&mut rhs, 0.0, &mut y, 5.0)
                .unwrap_or_else(|_| panic!("failed"));
            (y - exact(5.0)).norm()
        };
        let (e1, e2, e3) = (run(0.05), run(0.025), run(0.0125));
        for (a, b) in [(e1, e2), (e2, e3)] {
            let order = (a / b).log2();
            assert!(
                (4.7..5.4).contains(&order),
                "observed order {order} ({e1}, {e2}, {e3})"
            );
        }
    }

    #[test]
    fn rhs_error_stops_the_integration() {
        let mut calls = 0;
        let mut f = |t: f64, y: &Vector2<f64>| {
            calls += 1;
            if t > 1.0 {
                Err("refused")
            } else {
                Ok(*y)
            }
        };
        let mut ode = Dopri5::<2>::new(1e-8, 1e-8);
        let mut y = Vector2::new(1.0, 0.0);
        assert_eq!(
            ode.advance(&mut f, 0.0, &mut y, 2.0),
            Err(OdeError::Rhs("refused"))
        );
        assert!(calls > 0);
    }
}
