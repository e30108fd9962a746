//! Joint velocity from angle samples: a tracking observer (a PLL on the angle), as motor
//! firmware such as ODrive's encoder estimator uses.
//!
//! Each sample the estimate is predicted, θ̂ ← θ̂ + T_s ω̂, and corrected by the residual
//! ε = θ − θ̂: θ̂ ← θ̂ + T_s k_p ε, ω̂ ← ω̂ + T_s k_i ε, with k_p = 2b and k_i = b², so both
//! continuous-time poles sit at −b (critically damped) for a bandwidth b in rad/s. Unlike a
//! raw difference (θₖ − θₖ₋₁)/T_s, quantisation noise is low-passed at b; unlike a plain
//! low-pass of that difference, the estimate has no lag on a constant-velocity ramp.
//!
//! Two details of the f32 arithmetic, both for the supervisor's frozen-reading check (a
//! stuck sensor repeats its reading bit for bit, θ̇ included):
//! - The state is kept relative to the last measurement (d = θ̂ − θ), not as θ̂ itself. Near
//!   θ ≈ 3 rad an absolute θ̂ sits on a grid of 2.4·10⁻⁷ rad, where T_s ω̂ of a slow joint
//!   rounds away: with a constant input, θ̂ then hovers one step off θ and ω̂ cycles with a
//!   period of ≈ 36 ticks and ±1.3·10⁻³ rad/s, for good (one start in five, measured). Relative
//!   to θ the error decays to exactly zero.
//! - [`on_grid`] puts an estimate on a grid of 2⁻²⁰ rad/s (≈ 1 µrad/s for |ω̂| < 4 rad/s, at
//!   most 2⁻¹⁶ below 100 rad/s: far below what 14-bit angles resolve), so once the decaying
//!   value is below half a step it reads exactly 0 — within 10 ms after the input froze (at
//!   up to 3 rad/s, 2500 rad/s bandwidth), instead of ≈ 55 ms of denormal tail. The servo
//!   loop hands the supervisor θ̇ on this grid.

/// Adding and subtracting this rounds |x| < 4 to a multiple of 2⁻²⁰ (1.5·2³: the sum stays in
/// [8, 16), where f32 steps are 2⁻²⁰).
const GRID: f32 = 12.0;

/// `velocity` rounded to a multiple of 2⁻²⁰ rad/s (coarser above 4 rad/s: 2⁻¹⁶ up to
/// 100 rad/s); exactly 0 below 2⁻²¹ rad/s.
#[inline(always)]
pub fn on_grid(velocity: f32) -> f32 {
    (velocity + GRID) - GRID
}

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
    /// k_p T_s − 1: the factor from the residual to the new d.
    kp_dt_minus_one: f32,
    ki_dt: f32,
    dt: f32,
    /// The last measurement θ, rad.
    measured: f32,
    /// d = θ̂ − θ (θ the last measurement), rad.
    offset: f32,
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
            kp_dt_minus_one: 2.0 * bandwidth * dt - 1.0,
            ki_dt: bandwidth * bandwidth * dt,
            dt,
            measured: 0.0,
            offset: 0.0,
            velocity: 0.0,
        })
    }

    /// Restarts at `position` at rest.
    pub fn reset(&mut self, position: f32) {
        self.measured = position;
        self.offset = 0.0;
        self.velocity = 0.0;
    }

    /// One sample with a measurement; returns the velocity estimate, rad/s.
    #[inline(always)]
    pub fn update(&mut self, measured: f32) -> f32 {
        // ε = θ − (θ̂ + T_s ω̂), with θ̂ = θ_last + d; then θ̂ ← θ̂ + k_p T_s ε, i.e. the new
        // d = θ̂ − θ = (k_p T_s − 1) ε.
        let residual = (measured - self.measured) - self.offset - self.dt * self.velocity;
        self.measured = measured;
        self.offset = self.kp_dt_minus_one * residual;
        self.velocity += self.ki_dt * residual;
        self.velocity()
    }

    /// One sample without a measurement (a dropped frame): prediction only.
    #[inline(always)]
    pub fn predict(&mut self) -> f32 {
        self.offset += self.dt * self.velocity;
        self.velocity()
    }

    /// The velocity estimate, rad/s.
    #[inline(always)]
    pub fn velocity(&self) -> f32 {
        self.velocity
    }

    /// The last measurement, rad (the joint's last good angle).
    #[inline(always)]
    pub fn measured(&self) -> f32 {
        self.measured
    }

    /// The position estimate, rad.
    pub fn position(&self) -> f32 {
        self.measured + self.offset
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

    #[test]
    fn a_frozen_input_gives_a_reading_on_the_grid_that_repeats_bit_for_bit_within_10_ms() {
        // What the supervisor's frozen-reading check needs: the joint moving at up to
        // 3 rad/s, then its angle frozen at one of 2000 angles across ±3 rad. The estimate
        // reads exactly 0 within 100 ticks (measured: at most 97), and stays there. Without
        // the output grid this fails (the tail is denormal for ≈ 55 ms); with the absolute
        // form θ̂ ← θ̂ + T_s ω̂ one start in five never settled (measured once: a limit
        // cycle of one f32 step in θ̂).
        let dt = 1e-4;
        let mut worst = 0;
        for i in 0..2000 {
            let frozen = -3.0 + 6.0 * i as f32 / 2000.0 + 1.23e-4;
            for rate in [0.0f32, 0.01, -0.3, 1.0, 3.0] {
                let mut o = TrackingObserver::new(2500.0, dt).unwrap();
                o.reset(frozen - 200.0 * dt * rate);
                for k in 0..200 {
                    o.update(frozen - (200 - k) as f32 * dt * rate);
                }
                let settled = (0..1000).position(|_| on_grid(o.update(frozen)).to_bits() == 0);
                let settled = settled.expect("the reading settles");
                worst = worst.max(settled);
                for _ in 0..1000 {
                    assert_eq!(on_grid(o.update(frozen)).to_bits(), 0);
                }
            }
        }
        assert!(worst <= 100, "{worst} ticks");
    }
}
