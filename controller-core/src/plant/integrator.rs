//! Classical fourth-order Runge–Kutta, fixed step, for any state `SVector<T, N>`.
//!
//! The right-hand side may refuse a state (the plant does when M is not positive definite
//! or a result is not finite; a closed loop does when the controller refuses its input), so
//! an integration stops with that error instead of carrying NaN forward.

use crate::scalar::Real;
use nalgebra::SVector;

/// One RK4 step of size `h` from (t, y) (global error O(h⁴)).
pub fn rk4_step<T: Real, const N: usize, E>(
    f: &mut impl FnMut(T, &SVector<T, N>) -> Result<SVector<T, N>, E>,
    t: T,
    y: &SVector<T, N>,
    h: T,
) -> Result<SVector<T, N>, E> {
    let half = T::lit(0.5) * h;
    let k1 = f(t, y)?;
    let k2 = f(t + half, &(y + k1 * half))?;
    let k3 = f(t + half, &(y + k2 * half))?;
    let k4 = f(t + h, &(y + k3 * h))?;
    Ok(y + (k1 + (k2 + k3) * T::lit(2.0) + k4) * (h / T::lit(6.0)))
}

/// `substeps` equal RK4 steps from t0 to t1 (at least one).
pub fn rk4_interval<T: Real, const N: usize, E>(
    f: &mut impl FnMut(T, &SVector<T, N>) -> Result<SVector<T, N>, E>,
    t0: T,
    y: &SVector<T, N>,
    t1: T,
    substeps: u32,
) -> Result<SVector<T, N>, E> {
    let n = substeps.max(1);
    let h = (t1 - t0) / T::lit(f64::from(n));
    let mut y = *y;
    for i in 0..n {
        y = rk4_step(f, t0 + T::lit(f64::from(i)) * h, &y, h)?;
    }
    Ok(y)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic, clippy::indexing_slicing)]
mod tests {
    use super::*;
    use core::convert::Infallible;
    use nalgebra::Vector2;

    // Damped oscillator ÿ + 2ζωẏ + ω²y = 0, y(0) = 1, ẏ(0) = 0, with a closed-form solution.
    const OMEGA: f64 = 3.0;
    const ZETA: f64 = 0.1;

    fn rhs(_t: f64, y: &Vector2<f64>) -> Result<Vector2<f64>, Infallible> {
        Ok(Vector2::new(
            y[1],
            -2.0 * ZETA * OMEGA * y[1] - OMEGA * OMEGA * y[0],
        ))
    }

    fn exact(t: f64) -> Vector2<f64> {
        let wd = OMEGA * (1.0 - ZETA * ZETA).sqrt();
        let s = ZETA * OMEGA;
        let a = s / wd;
        let (sin, cos) = ((wd * t).sin(), (wd * t).cos());
        let e = (-s * t).exp();
        Vector2::new(
            e * (cos + a * sin),
            e * (-s * (cos + a * sin) + (-sin + a * cos) * wd),
        )
    }

    #[test]
    fn the_reference_solution_satisfies_the_ode() {
        for t in [0.0, 0.7, 2.3] {
            let h = 1e-6;
            let d = (exact(t + h) - exact(t - h)) / (2.0 * h);
            let f = rhs(t, &exact(t)).unwrap_or_else(|e| match e {});
            assert!((d - f).norm() < 1e-6, "t = {t}: {d} vs {f}");
        }
    }

    fn error(n: u32) -> f64 {
        let y0 = Vector2::new(1.0, 0.0);
        let y = rk4_interval(&mut rhs, 0.0, &y0, 5.0, n).unwrap_or_else(|e| match e {});
        (y - exact(5.0)).norm()
    }

    #[test]
    fn converges_with_order_four() {
        let mut previous = error(100);
        for n in [200, 400, 800] {
            let e = error(n);
            let order = (previous / e).log2();
            assert!((3.8..4.2).contains(&order), "n = {n}: observed order {order}");
            previous = e;
        }
    }

    #[test]
    fn stage_times_reach_the_rhs() {
        // ẏ = 3t² integrates to t³ exactly (RK4 is exact for cubics in t).
        let mut f = |t: f64, _y: &SVector<f64, 1>| -> Result<SVector<f64, 1>, Infallible> {
            Ok(SVector::<f64, 1>::new(3.0 * t * t))
        };
        let y = rk4_interval(&mut f, 1.0, &SVector::<f64, 1>::new(1.0), 2.0, 3).unwrap();
        assert!((y[0] - 8.0).abs() < 1e-12, "{}", y[0]);
    }

    #[test]
    fn a_refused_state_stops_the_integration() {
        let mut calls = 0;
        let mut f = |t: f64, y: &Vector2<f64>| {
            calls += 1;
            if t > 1.0 {
                Err("refused")
            } else {
                Ok(*y)
            }
        };
        let r = rk4_interval(&mut f, 0.0, &Vector2::new(1.0, 0.0), 2.0, 10);
        assert_eq!(r, Err("refused"));
        assert!(calls > 0);
    }
}
