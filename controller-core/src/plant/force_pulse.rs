//! A force pulse at the tip: a constant force over a time window (a push, a bump).

use crate::scalar::Real;
use nalgebra::Vector2;

/// A force `force` on the tip during [`time`, `time` + `duration`).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ForcePulse<T> {
    /// Start, s.
    pub time: T,
    /// Length, s.
    pub duration: T,
    /// The force on the tip, N.
    pub force: [T; 2],
}

impl<T: Real> ForcePulse<T> {
    /// The force at time `t`, N.
    pub fn force_at(&self, t: T) -> Vector2<T> {
        if t >= self.time && t < self.time + self.duration {
            let [x, z] = self.force;
            Vector2::new(x, z)
        } else {
            Vector2::zeros()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn acts_from_its_start_for_its_duration_only() {
        let p = ForcePulse {
            time: 2.0,
            duration: 0.5,
            force: [3.0, -4.0],
        };
        assert_eq!(p.force_at(1.999), Vector2::zeros());
        assert_eq!(p.force_at(2.0), Vector2::new(3.0, -4.0));
        assert_eq!(p.force_at(2.49), Vector2::new(3.0, -4.0));
        assert_eq!(p.force_at(2.5), Vector2::zeros());
    }
}
