//! A stiff wall the tip may hit: a spring–damper normal to a half-plane that only pushes.
//!
//! The wall is the half-plane behind the line through `point` with unit `normal` pointing out
//! of the wall into free space. With the tip at x the penetration is d = max(0, −nᵀ(x − p)) and
//! its rate ḋ = −nᵀẋ; the wall pushes along n with λ = max(0, k d + c ḋ). The clip at zero makes
//! it unilateral: a tip leaving faster than the spring relaxes is not pulled back.

use crate::scalar::Real;
use nalgebra::Vector2;

/// The wall's parameters (SI units).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Wall<T> {
    /// The wall exists from this time on, s.
    pub time: T,
    /// A point on the wall's surface, m.
    pub point: [T; 2],
    /// Unit normal out of the wall into free space.
    pub normal: [T; 2],
    /// k, N/m.
    pub stiffness: T,
    /// c, N·s/m.
    pub damping: T,
}

/// What the wall does to the tip at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact<T> {
    /// The force on the tip, N (zero without contact).
    pub force: Vector2<T>,
    /// How deep the tip is in the wall, m (zero outside it or before the wall exists).
    pub penetration: T,
}

impl<T: Real> Contact<T> {
    /// No contact.
    pub fn none() -> Self {
        Self {
            force: Vector2::zeros(),
            penetration: T::zero(),
        }
    }
}

impl<T: Real> Wall<T> {
    /// The contact at time `t` of a tip at `position` moving with `velocity`.
    pub fn contact(&self, t: T, position: &Vector2<T>, velocity: &Vector2<T>) -> Contact<T> {
        if t < self.time {
            return Contact::none();
        }
        let ([px, pz], [nx, nz]) = (self.point, self.normal);
        let normal = Vector2::new(nx, nz);
        let depth = -normal.dot(&(position - Vector2::new(px, pz)));
        if depth > T::zero() {
            let rate = -normal.dot(velocity);
            let push = self.stiffness * depth + self.damping * rate;
            let magnitude = if push > T::zero() { push } else { T::zero() };
            Contact {
                force: normal * magnitude,
                penetration: depth,
            }
        } else {
            Contact::none()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall() -> Wall<f64> {
        // The plane X = 0.6 m, free space at X < 0.6 (normal −X).
        Wall {
            time: 1.0,
            point: [0.6, 0.3],
            normal: [-1.0, 0.0],
            stiffness: 1e4,
            damping: 20.0,
        }
    }

    #[test]
    fn pushes_out_along_the_normal_by_stiffness_times_depth_plus_damping_times_rate() {
        let c = wall().contact(2.0, &Vector2::new(0.602, -1.0), &Vector2::new(0.1, 0.5));
        assert!((c.penetration - 0.002).abs() < 1e-15);
        // k d + c ḋ = 1e4·0.002 + 20·0.1 = 22 N along −X.
        assert!(
            (c.force - Vector2::new(-22.0, 0.0)).norm() < 1e-12,
            "{:?}",
            c.force
        );
    }

    #[test]
    fn nothing_in_free_space_or_before_the_wall_exists() {
        let w = wall();
        let v = Vector2::new(1.0, 0.0);
        assert_eq!(w.contact(2.0, &Vector2::new(0.59, 0.0), &v), Contact::none());
        assert_eq!(w.contact(0.5, &Vector2::new(0.65, 0.0), &v), Contact::none());
    }

    #[test]
    fn only_pushes_even_when_the_tip_leaves_fast() {
        // Leaving at 2 m/s from 1 mm deep: k d + c ḋ = 10 − 40 < 0, so no pull.
        let c = wall().contact(2.0, &Vector2::new(0.601, 0.0), &Vector2::new(-2.0, 0.0));
        assert_eq!(c.force, Vector2::zeros());
        assert!(c.penetration > 0.0);
    }

    #[test]
    fn an_oblique_wall_pushes_along_its_own_normal() {
        let s = core::f64::consts::FRAC_1_SQRT_2;
        let w = Wall {
            normal: [s, s],
            damping: 0.0,
            ..wall()
        };
        let n = Vector2::new(s, s);
        // 3 mm behind the surface along −n.
        let x = Vector2::new(0.6, 0.3) - n * 0.003;
        let c = w.contact(1.0, &x, &Vector2::zeros());
        assert!((c.penetration - 0.003).abs() < 1e-15);
        assert!((c.force - n * 30.0).norm() < 1e-12);
    }
}
