//! The baseline a user might write first: the same control law (exact-model or adaptive,
//! sub-task θ₂ → 1 with the asymptotic law 23) with nalgebra's heap-allocated dynamic
//! matrices, J⁺ from an SVD, and every matrix (P, d(J⁺)/dt, Ṗ, C, the 3×12 Y) formed.
//! No damping: valid away from singularities, which is where it is compared and timed.

use nalgebra::{DMatrix, DVector, RealField};

/// The paper's numbers (Section V) as the naive version holds them.
pub struct Naive<T: RealField + Copy> {
    /// φ (exact) or φ̂ (adaptive), 12 entries.
    pub phi: DVector<T>,
    /// Update φ̂ after each step.
    pub adaptive: bool,
    gamma: DVector<T>,
    lengths: [T; 3],
    gravity: T,
    alpha: T,
    k_r: T,
    k_s: T,
    dt: T,
    torque_limit: T,
}

fn lit<T: RealField + Copy>(v: f64) -> T {
    nalgebra::convert(v)
}

impl<T: RealField + Copy> Naive<T> {
    /// Paper gains and Γ, T_s = 100 µs, torque limit 100 N·m; `phi` the parameters.
    pub fn new(phi: &[f64; 12], adaptive: bool) -> Self {
        let g = [
            0.1, 0.75, 1.5, 0.035, 1.1, 0.05, 40.0, 30.0, 30.0, 10.0, 10.0, 10.0,
        ];
        Self {
            phi: DVector::from_iterator(12, phi.iter().map(|v| lit(*v))),
            adaptive,
            gamma: DVector::from_iterator(12, g.iter().map(|v| lit(*v))),
            lengths: [lit(0.4), lit(0.36), lit(0.30)],
            gravity: lit(9.81),
            alpha: lit(10.0),
            k_r: lit(20.0),
            k_s: lit(5.0),
            dt: lit(1e-4),
            torque_limit: lit(100.0),
        }
    }

    /// One step: τ (clipped) at (θ, θ̇) for x_d, ẋ_d, ẍ_d; updates φ̂ if adaptive.
    pub fn step(
        &mut self,
        theta: &[T; 3],
        theta_dot: &[T; 3],
        xd: &[T; 2],
        xd_dot: &[T; 2],
        xd_ddot: &[T; 2],
    ) -> DVector<T> {
        let [l1, l2, l3] = self.lengths;
        let q = DVector::from_row_slice(theta);
        let qd = DVector::from_row_slice(theta_dot);
        let (s1, c1) = q[0].sin_cos();
        let (s2, c2) = q[1].sin_cos();
        let (s3, c3) = q[2].sin_cos();
        let (s12, c12) = (q[0] + q[1]).sin_cos();
        let (s23, c23) = (q[1] + q[2]).sin_cos();
        let (s123, c123) = (q[0] + q[1] + q[2]).sin_cos();

        let x = DVector::from_row_slice(&[l1 * c1 + l2 * c12 + l3 * c123, l1 * s1 + l2 * s12 + l3 * s123]);
        let j = DMatrix::from_row_slice(
            2,
            3,
            &[
                -(l1 * s1 + l2 * s12 + l3 * s123),
                -(l2 * s12 + l3 * s123),
                -(l3 * s123),
                l1 * c1 + l2 * c12 + l3 * c123,
                l2 * c12 + l3 * c123,
                l3 * c123,
            ],
        );
        let (w1, w2, w3) = (qd[0], qd[0] + qd[1], qd[0] + qd[1] + qd[2]);
        let jdx3 = w3 * l3 * c123;
        let jdx2 = w2 * l2 * c12 + jdx3;
        let jdx1 = w1 * l1 * c1 + jdx2;
        let jdy3 = w3 * l3 * s123;
        let jdy2 = w2 * l2 * s12 + jdy3;
        let jdy1 = w1 * l1 * s1 + jdy2;
        let jd = DMatrix::from_row_slice(2, 3, &[-jdx1, -jdx2, -jdx3, -jdy1, -jdy2, -jdy3]);

        let pinv = j
            .clone()
            .svd(true, true)
            .pseudo_inverse(lit(1e-12))
            .unwrap_or_else(|_| DMatrix::zeros(3, 2));
        let identity = DMatrix::<T>::identity(3, 3);
        let p = &identity - &pinv * &j;
        let jjt_inv = (&j * j.transpose())
            .try_inverse()
            .unwrap_or_else(|| DMatrix::zeros(2, 2));
        let dpinv = -(&pinv * &jd * &pinv) + &p * jd.transpose() * &jjt_inv;
        let pdot = -(&dpinv * &j + &pinv * &jd);

        let alpha = self.alpha;
        let e = DVector::from_row_slice(xd) - &x;
        let edot = DVector::from_row_slice(xd_dot) - &j * &qd;
        let u = DVector::from_row_slice(xd_dot) + &e * alpha;
        let udot = DVector::from_row_slice(xd_ddot) + &edot * alpha;

        let ys = q[1] - T::one();
        let js = DMatrix::from_row_slice(1, 3, &[T::zero(), T::one(), T::zero()]);
        let ysdot = (&js * &qd)[0];
        let n = &p * js.transpose();
        let ndot = &pdot * js.transpose();
        let nn = n.dot(&n);
        let s = self.k_s * ys + (&js * &pinv * &u)[0];
        let sdot = self.k_s * ysdot + (&js * &dpinv * &u)[0] + (&js * &pinv * &udot)[0];
        let h = &n * (-s / nn);
        let hdot =
            (&ndot * s + &n * sdot) * (-T::one() / nn) + &n * (s * lit::<T>(2.0) * n.dot(&ndot) / (nn * nn));
        let h = h.column(0).into_owned();
        let hdot = hdot.column(0).into_owned();

        let r_a = &pinv * &u + &p * &h;
        let r_a_dot = &dpinv * &u + &pinv * &udot + &pdot * &h + &p * &hdot;
        let r = &r_a - &qd;

        let y = self.regressor(&qd, &r_a, &r_a_dot, [c1, c12, c123, c2, c23, c3, s2, s23, s3]);
        let mut tau = &y * &self.phi + &r * self.k_r + j.transpose() * &e - js.transpose().column(0) * ys;
        let lim = self.torque_limit;
        for t in tau.iter_mut() {
            if *t > lim {
                *t = lim;
            } else if *t < -lim {
                *t = -lim;
            }
        }
        if self.adaptive {
            let rate = (y.transpose() * &r).component_mul(&self.gamma);
            self.phi += rate * self.dt;
        }
        tau
    }

    /// Y of eq. (16) as a full 3×12 matrix, with M and the Christoffel C split per parameter.
    fn regressor(&self, qd: &DVector<T>, ra: &DVector<T>, v: &DVector<T>, t: [T; 9]) -> DMatrix<T> {
        let [c1, c12, c123, c2, c23, c3, s2, s23, s3] = t;
        let a = |m: [f64; 9]| DMatrix::from_row_slice(3, 3, &m.map(lit::<T>));
        let shapes = [
            a([2.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            a([2.0, 1.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0]),
            a([2.0, 2.0, 1.0, 2.0, 2.0, 1.0, 1.0, 1.0, 0.0]),
        ];
        let dirs = [
            DVector::from_row_slice(&[T::zero(), T::one(), T::zero()]),
            DVector::from_row_slice(&[T::zero(), T::one(), T::one()]),
            DVector::from_row_slice(&[T::zero(), T::zero(), T::one()]),
        ];
        let cosines = [c2, c23, c3];
        let sines = [s2, s23, s3];
        let mut y = DMatrix::<T>::zeros(3, 12);
        let g = self.gravity;
        let cols: [[T; 3]; 3] = [
            [v[0], T::zero(), T::zero()],
            [v[1], v[0] + v[1], T::zero()],
            [v[2], v[2], v[0] + v[1] + v[2]],
        ];
        for (k, c) in cols.iter().enumerate() {
            y.set_column(k, &DVector::from_row_slice(c));
        }
        for k in 0..3 {
            let aq = &shapes[k] * qd;
            let c = (&shapes[k] * dirs[k].dot(qd) + &aq * dirs[k].transpose() - &dirs[k] * aq.transpose())
                * (-lit::<T>(0.5) * sines[k]);
            y.set_column(3 + k, &(&shapes[k] * v * cosines[k] + c * ra));
        }
        for k in 0..3 {
            y[(k, 6 + k)] = qd[k];
        }
        y.set_column(9, &DVector::from_row_slice(&[g * c1, T::zero(), T::zero()]));
        y.set_column(10, &DVector::from_row_slice(&[g * c12, g * c12, T::zero()]));
        y.set_column(11, &DVector::from_row_slice(&[g * c123, g * c123, g * c123]));
        y
    }
}
