//! What a residual change means, decided once, on the tick a detection fires.
//!
//! The change d (filtered residual minus its baseline) is what appeared suddenly. In order:
//! 1. a joint whose reading has been frozen since before the change: its sensor is stuck, and
//!    the "torque" is the model's surprise at the frozen motion (a stuck θ₁ or θ₃ throws
//!    r_o at once, because θ̇ drops to 0 with no torque to explain it);
//! 2. d = JᵀF̂ for a force F̂ at the tip (F̂ = (JJᵀ)⁻¹Jd, least squares): straight down is a
//!    load change (a payload is a downward tip force m·g), any other direction a collision
//!    at the tip link;
//! 3. d on one joint alone, against its commanded torque: that drive does not deliver (a
//!    contact on link 1 near the base would look the same);
//! 4. otherwise a collision, named at the most distal joint that feels it.

use super::event::{EventKind, SensorFault};
use crate::joint::Joint;
use crate::model::kinematics::Kinematics;
use crate::model::params::ArmGeometry;
use crate::model::trig::JointTrig;
use crate::scalar::Real;
use nalgebra::{Vector2, Vector3};

/// The classification's constants, prepared from the configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub(crate) struct Classifier<T> {
    /// Link lengths (for J).
    pub geometry: ArmGeometry<T>,
    /// Detection thresholds, N·m.
    pub threshold: [T; 3],
    /// tip_force_fit².
    pub fit_squared: T,
    /// cos²(load_cone).
    pub cone_cos_squared: T,
    /// isolation_ratio.
    pub isolation_ratio: T,
    /// Frozen ticks that blame a joint's sensor for a residual change.
    pub frozen_evidence: u16,
}

/// What the classifier looks at.
pub(crate) struct Evidence<'a, T: Real> {
    /// d = filtered residual − baseline, N·m.
    pub change: &'a Vector3<T>,
    /// The applied torque, N·m.
    pub torque: &'a Vector3<T>,
    /// Sines and cosines at the measured θ.
    pub trig: &'a JointTrig<T>,
    /// How long each joint's reading has been frozen, ticks.
    pub frozen: &'a [u16; 3],
}

impl<T: Real> Classifier<T> {
    /// The event kind and the joint it names.
    pub(crate) fn classify(&self, e: &Evidence<'_, T>) -> (EventKind, Joint) {
        if let Some(joint) = self.frozen_joint(e.frozen) {
            return (EventKind::SensorInconsistent(SensorFault::FrozenReading), joint);
        }
        if let Some(force) = self.tip_force(e.change, e.trig) {
            let down = -force.y;
            return if down > T::zero() && down * down >= self.cone_cos_squared * force.norm_squared() {
                (EventKind::LoadChange, Joint::Third)
            } else {
                (EventKind::Collision, Joint::Third)
            };
        }
        let ratio = |j: Joint| (j.of(e.change) / j.of_array(&self.threshold)).abs();
        let top = Joint::ALL.into_iter().fold(
            Joint::First,
            |best, j| if ratio(j) > ratio(best) { j } else { best },
        );
        let alone = Joint::ALL
            .into_iter()
            .all(|j| j == top || ratio(j) <= self.isolation_ratio);
        if alone && top.of(e.change) * top.of(e.torque) < T::zero() {
            return (EventKind::SensorInconsistent(SensorFault::TorqueMismatch), top);
        }
        let half = T::lit(0.5);
        let distal = [Joint::Third, Joint::Second]
            .into_iter()
            .find(|j| ratio(*j) >= half)
            .unwrap_or(Joint::First);
        (EventKind::Collision, distal)
    }

    /// The joint frozen longest, if any is frozen long enough to be blamed.
    fn frozen_joint(&self, frozen: &[u16; 3]) -> Option<Joint> {
        let longest = Joint::ALL.into_iter().fold(Joint::First, |best, j| {
            if j.of_array(frozen) > best.of_array(frozen) {
                j
            } else {
                best
            }
        });
        (longest.of_array(frozen) >= self.frozen_evidence).then_some(longest)
    }

    /// F̂ = (JJᵀ)⁻¹Jd if d is explained by a force at the tip (to `tip_force_fit`), N.
    fn tip_force(&self, d: &Vector3<T>, trig: &JointTrig<T>) -> Option<Vector2<T>> {
        let j = Kinematics::new(&self.geometry, trig, &Vector3::zeros()).jacobian;
        let b = j * j.transpose();
        let det = b.m11 * b.m22 - b.m12 * b.m21;
        let scale = b.m11 + b.m22;
        // Near a kinematic singularity the tip force is not determined by d.
        let determined = det > T::lit(1e-6) * scale * scale;
        if !determined {
            return None;
        }
        let jd = j * d;
        let force = Vector2::new(b.m22 * jd.x - b.m12 * jd.y, b.m11 * jd.y - b.m21 * jd.x) / det;
        let unexplained = d - j.transpose() * force;
        (unexplained.norm_squared() <= self.fit_squared * d.norm_squared()).then_some(force)
    }
}
