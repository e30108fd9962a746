//! A drive that loses torque: from a time on, one joint receives only a fraction of what is
//! commanded (a winding or a phase lost, a current limit set wrong, a slipping gear).

use crate::joint::Joint;
use crate::scalar::Real;
use nalgebra::Vector3;

/// Joint `joint` delivers `fraction` of its commanded torque from `time` on.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct TorqueLoss<T> {
    /// The joint whose drive fails.
    pub joint: Joint,
    /// From when, s.
    pub time: T,
    /// Delivered / commanded (0: no torque at all, 1: no fault).
    pub fraction: T,
}

impl<T: Real> TorqueLoss<T> {
    /// The torque the joints receive at time `t` when `commanded` is asked for.
    pub fn delivered(&self, t: T, commanded: &Vector3<T>) -> Vector3<T> {
        let mut out = *commanded;
        if t >= self.time {
            match self.joint {
                Joint::First => out.x *= self.fraction,
                Joint::Second => out.y *= self.fraction,
                Joint::Third => out.z *= self.fraction,
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scales_only_the_named_joint_and_only_from_its_time() {
        let tau = Vector3::new(10.0, -20.0, 30.0);
        for joint in Joint::ALL {
            let loss = TorqueLoss {
                joint,
                time: 1.0,
                fraction: 0.3,
            };
            assert_eq!(loss.delivered(0.9, &tau), tau);
            let got = loss.delivered(1.0, &tau);
            for other in Joint::ALL {
                let want = other.of(&tau) * if other == joint { 0.3 } else { 1.0 };
                assert_eq!(other.of(&got), want, "{joint}, {other}");
            }
        }
    }
}
