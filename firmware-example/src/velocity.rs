//! Joint velocity from angle samples: a tracking observer (a PLL on the angle), as motor
//! firmware such as ODrive's encoder estimator uses.
//!
//! Each sample the estimate is predicted, θ̂ ← θ̂ + T_s ω̂, and corrected by the residual
//! ε = θ − θ̂: θ̂ ← θ̂ + T_s k_p ε, ω̂ ← ω̂ + T_s k_i ε, with k_p = 2b and k_i = b², so both
//! continuous-time poles sit at −b (critically damped) for a bandwidth b in rad/s. Unlike a
//! raw difference (θₖ − θₖ₋₁)/T_s, quantisation noise is low-passed at b; unlike a plain
//! low-pass of that difference, the estimate has no lag on a constant-velocity ramp.

/// Why an observer could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum VelocityError {
    /// The bandwidth or sample period is not finite and positive.
    NotPositive,
    /// b·T_s > 0.5: the discrete observer would ring or go unstable; sample faster.
    TooFastForRate,
}

/// One joint's tracking observer.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct TrackingObserver {
    kp_dt: f32,
    ki_dt: f32,
    dt: f32,
    position: f32,
    velocity: f32,
}

impl TrackingObserver {
    /// An observer of bandwidth `bandwidth` (rad/s) at sample period `dt` (s).
    pub fn new(bandwidth: f32, dt: f32) -> Result<Self, VelocityError> {
        if !(bandwidth.is_finite() && dt.is_finite() && bandwidth > 0.0 && dt > 0.0) {
            return Err(VelocityError::NotPositive);
        }
        if bandwidth * dt > 0.5 {
            return Err(VelocityError::TooFastForRate);
        }
        Ok(Self {
            kp_dt: 2.0 * bandwidth * dt,
            ki_dt: bandwidth * bandwidth * dt,
            dt,
            position: 0.0,
            velocity: 0.0,
        })
    }

    /// Restarts at `position` at rest.
    pub fn reset(&mut self, position: f32) {
        self.position = position;
        self.velocity = 0.0;
    }

    /// One sample with a measurement; returns the velocity estimate, rad/s.
    pub fn update(&mut self, measured: f32) -> f32 {
        self.position += self.dt * self.velocity;
        let residual = measured - self.position;
        self.position += self.kp_dt * residual;
        self.velocity += self.ki_dt * residual;
        self.velocity
    }

    /// One sample without a measurement (a dropped frame): prediction only.
    pub fn predict(&mut self) -> f32 {
        self.position += self.dt * self.velocity;
        self.velocity
    }

    /// The velocity estimate, rad/s.
    pub fn velocity(&self) -> f32 {
        self.velocity
    }

    /// The position estimate, rad.
    pub fn position(&self) -> f32 {
        self.position
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracks_a_ramp_without_lag() {
        let dt = 1e-4;
        let mut o = TrackingObserver::new(2000.0, dt).unwrap();
        o.reset(0.0);
        let mut v = 0.0;
        for k in 0..2000 {
            v = o.update(3.0 * k as f32 * dt);
        }
        assert!((v - 3.0).abs() < 1e-3, "{v}");
    }

    #[test]
    fn rejects_a_bandwidth_too_high_for_the_rate() {
        assert_eq!(
            TrackingObserver::new(6000.0, 1e-4),
            Err(VelocityError::TooFastForRate)
        );
        assert_eq!(TrackingObserver::new(-1.0, 1e-4), Err(VelocityError::NotPositive));
    }

    #[test]
    fn quantisation_noise_is_filtered() {
        // 14-bit steps behind a 50:1 gearbox, joint at 1 rad/s.
        let q = core::f32::consts::TAU / 16384.0 / 50.0;
        let dt = 1e-4;
        let mut o = TrackingObserver::new(1000.0, dt).unwrap();
        let mut worst: f32 = 0.0;
        for k in 0..20_000 {
            let t = k as f32 * dt;
            let v = o.update(libm_floor(t / q) * q);
            if k > 5_000 {
                worst = worst.max((v - 1.0).abs());
            }
        }
        let raw_difference_noise = q / dt;
        assert!(
            worst < 0.25 * raw_difference_noise,
            "{worst} vs {raw_difference_noise}"
        );
    }

    fn libm_floor(x: f32) -> f32 {
        x.floor()
    }
}
