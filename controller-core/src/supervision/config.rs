//! The supervisor's configuration: thresholds per joint, debounce, arming, limits. Validated
//! once at construction; every time is in seconds and converted to ticks there.

use super::observer::ObserverConfig;
use crate::error::ConfigError;
use crate::model::params::ArmGeometry;
use crate::scalar::Real;

/// How the residual is filtered and judged (see [`crate::supervision::supervisor`] for why).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ResidualConfig<T> {
    /// Bandwidth of the low-pass on r_o, rad/s. r_o passes the velocity noise at gain
    /// K_O·M; this second pole takes it down by √(K_f T/2) (×0.07 at 100 rad/s and 10 kHz).
    pub filter_bandwidth: T,
    /// Bandwidth of the baseline, rad/s: the slowly varying part of the filtered residual,
    /// which is the error of the model handed to the observer along the motion (±20 %
    /// parameters give ≈ 2.5 N·m on joint 1, varying over seconds). Events are judged on the
    /// change from it, so the thresholds need only cover noise and the fast part of the
    /// model error.
    pub baseline_bandwidth: T,
    /// |filtered residual − baseline| above this, per joint, is a detection, N·m.
    pub threshold: [T; 3],
    /// Consecutive-ish ticks over the threshold before an event (a leaky counter: +1 over,
    /// −1 under), 1..=255.
    pub debounce_ticks: u8,
    /// No residual event before this time after the start, s: the filters and the baseline
    /// settle, and the arm's start-up transient passes (with φ̂ handed to the observer, until
    /// it has converged along the path).
    pub arming_time: T,
    /// After a load change the residual is not judged for this long, s, while the payload's
    /// transient passes (the arm sags and the controller recovers; the fitted force swings
    /// 30–60° off vertical meanwhile); then the load is fitted and taken in. A collision in
    /// this window is left to the limits.
    pub load_settle_time: T,
    /// Take a detected load into the observer's model (a point mass at the tip fitted to the
    /// residual change): on for a fixed model (identified or known φ), whose residual would
    /// otherwise carry the load's gravity for good; off when the adaptive φ̂ is handed in,
    /// which learns the load itself (then the change is only taken into the baseline).
    pub load_model: bool,
    /// A residual change d is "a force at the tip" when the part of d that no tip force
    /// explains, ‖d − JᵀF̂‖ with F̂ = (JJᵀ)⁻¹Jd, is at most this fraction of ‖d‖.
    pub tip_force_fit: T,
    /// A tip force within this angle of straight down (−Z) is a load change, rad.
    pub load_cone: T,
    /// A change is on one joint alone when every other joint is below this fraction of its
    /// threshold.
    pub isolation_ratio: T,
}

/// Hard limits on the measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct LimitConfig<T> {
    /// Lower joint-angle limits, rad.
    pub lower: [T; 3],
    /// Upper joint-angle limits, rad.
    pub upper: [T; 3],
    /// Joint-speed limits, rad/s.
    pub max_speed: [T; 3],
    /// Visits a limit must be violated (leaky counter) before an event, 1..=255; each joint is
    /// visited every fourth tick. More than one, so that a single corrupt sample does not
    /// stop the arm.
    pub debounce_visits: u8,
}

/// Everything the supervisor needs; [`SupervisorConfig::paper`] for the paper's arm.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SupervisorConfig<T> {
    /// Link lengths and gravity (the same as the controller's).
    pub geometry: ArmGeometry<T>,
    /// Observer gains K_O and the servo period.
    pub observer: ObserverConfig<T>,
    /// Residual filtering, thresholds and classification.
    pub residual: ResidualConfig<T>,
    /// Joint-angle and speed limits.
    pub limits: LimitConfig<T>,
    /// A joint whose reading (θ and θ̇) repeats bit for bit this long has a frozen sensor, s;
    /// `None` turns the check off. Only for sensors with noise (a magnetic encoder's few
    /// counts, a velocity estimate): a perfect sensor of a joint at rest repeats itself. Each
    /// joint's reading is compared with its reading at the previous visit (four ticks
    /// earlier), so noise must not repeat with a period dividing four ticks.
    pub frozen_time: Option<T>,
}

impl<T: Real> SupervisorConfig<T> {
    /// The paper's arm at `sample_period`, with the numbers measured on its circle at 10 kHz
    /// (14-bit angles, σ_θ̇ = 0.01 rad/s; `tests/supervisor_closed_loop.rs`): K_O = 100 and a
    /// 100 rad/s filter (noise + ±20 % model error on the change: ≤ 0.50, 0.28, 0.09 N·m over
    /// 20 s) and thresholds about twice that; limits well outside the paper's path.
    pub fn paper(sample_period: T) -> Self {
        Self {
            geometry: ArmGeometry::paper(),
            observer: ObserverConfig {
                gain: [T::lit(100.0); 3],
                sample_period,
            },
            residual: ResidualConfig {
                filter_bandwidth: T::lit(100.0),
                baseline_bandwidth: T::lit(2.0),
                threshold: [T::lit(1.0), T::lit(0.6), T::lit(0.2)],
                debounce_ticks: 10,
                arming_time: T::lit(2.0),
                load_settle_time: T::lit(0.3),
                load_model: true,
                tip_force_fit: T::lit(0.15),
                load_cone: T::lit(0.5),
                isolation_ratio: T::lit(0.5),
            },
            limits: LimitConfig {
                lower: [T::lit(-3.0), T::lit(-2.8), T::lit(-2.8)],
                upper: [T::lit(3.0), T::lit(2.8), T::lit(2.8)],
                max_speed: [T::lit(4.0); 3],
                debounce_visits: 3,
            },
            frozen_time: Some(T::lit(0.01)),
        }
    }

    /// Checks every field once; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.geometry.validate()?;
        self.observer.validate()?;
        let positive = |v: T, name: &'static str| {
            if v.finite() && v > T::zero() {
                Ok(())
            } else {
                Err(ConfigError::NotPositive(name))
            }
        };
        let not_negative = |v: T, name: &'static str| {
            if v.finite() && v >= T::zero() {
                Ok(())
            } else {
                Err(ConfigError::Negative(name))
            }
        };
        let r = &self.residual;
        positive(r.filter_bandwidth, "residual.filter_bandwidth")?;
        positive(r.baseline_bandwidth, "residual.baseline_bandwidth")?;
        if r.baseline_bandwidth >= r.filter_bandwidth {
            return Err(ConfigError::Inconsistent("residual.baseline_bandwidth"));
        }
        for t in r.threshold {
            positive(t, "residual.threshold")?;
        }
        if r.debounce_ticks == 0 {
            return Err(ConfigError::NotPositive("residual.debounce_ticks"));
        }
        not_negative(r.arming_time, "residual.arming_time")?;
        not_negative(r.load_settle_time, "residual.load_settle_time")?;
        positive(r.tip_force_fit, "residual.tip_force_fit")?;
        positive(r.load_cone, "residual.load_cone")?;
        if r.load_cone.to_f64() >= core::f64::consts::FRAC_PI_2 {
            return Err(ConfigError::Inconsistent("residual.load_cone"));
        }
        positive(r.isolation_ratio, "residual.isolation_ratio")?;
        let l = &self.limits;
        for ((lo, hi), v) in l.lower.iter().zip(l.upper.iter()).zip(l.max_speed.iter()) {
            if !(lo.finite() && hi.finite()) {
                return Err(ConfigError::NotFinite("limits.lower/upper"));
            }
            if lo >= hi {
                return Err(ConfigError::Inconsistent("limits.lower"));
            }
            positive(*v, "limits.max_speed")?;
        }
        if l.debounce_visits == 0 {
            return Err(ConfigError::NotPositive("limits.debounce_visits"));
        }
        if let Some(t) = self.frozen_time {
            positive(t, "frozen_time")?;
        }
        Ok(())
    }
}
