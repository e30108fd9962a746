//! Parameters of the 3R arm: the known geometry and the lumped dynamic parameter vector φ.

use crate::error::ConfigError;
use crate::scalar::Real;
use nalgebra::SVector;

/// Number of lumped dynamic parameters, φ ∈ R¹² (eq. 46 extended by gravity, see the notes).
pub const PARAMETER_COUNT: usize = 12;

/// The parameter vector φ = [β₁ β₂ β₃ p₁ p₂ p₃ f_d1 f_d2 f_d3 a₁ a₂ a₃] (eq. 46 + gravity).
pub type ParameterVector<T> = SVector<T, PARAMETER_COUNT>;

/// What the controller knows exactly: link lengths (eq. 47) and the gravity constant.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct ArmGeometry<T> {
    /// Link lengths l₁, l₂, l₃ in m.
    pub link_lengths: [T; 3],
    /// Gravitational acceleration in m/s², acting along −Z (0 for a horizontal arm).
    pub gravity: T,
}

impl<T: Real> ArmGeometry<T> {
    /// The paper's arm (Section V): l = (0.4, 0.36, 0.30) m, g = 9.81 m/s².
    pub fn paper() -> Self {
        Self {
            link_lengths: [T::lit(0.4), T::lit(0.36), T::lit(0.30)],
            gravity: T::lit(9.81),
        }
    }

    /// Lengths must be positive and finite, gravity finite and non-negative.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for l in self.link_lengths {
            if !(l.finite() && l > T::zero()) {
                return Err(ConfigError::NotPositive("geometry.link_lengths"));
            }
        }
        if !(self.gravity.finite() && self.gravity >= T::zero()) {
            return Err(ConfigError::Negative("geometry.gravity"));
        }
        Ok(())
    }
}

/// The lumped dynamic parameters of the 3R arm (Section V, corrected M: see the notes).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct DynamicParameters<T> {
    /// β₁, β₂, β₃ in kg·m².
    pub beta: [T; 3],
    /// p₁, p₂, p₃ in kg·m².
    pub p: [T; 3],
    /// Viscous friction f_d1..f_d3 in N·m·s/rad (F_d = diag f_d).
    pub friction: [T; 3],
    /// Gravity moments a₁, a₂, a₃ in kg·m (G = g·[…], see `dynamics::gravity`).
    pub gravity_moment: [T; 3],
}

impl<T: Real> DynamicParameters<T> {
    /// The paper's printed numbers (Section V) with the gravity lumps of its masses and
    /// mid-point centres of mass (a = 2.56, 1.188, 0.30 kg·m).
    pub fn paper() -> Self {
        Self {
            beta: [T::lit(1.1956), T::lit(0.3946), T::lit(0.0512)],
            p: [T::lit(0.4752), T::lit(0.1280), T::lit(0.1152)],
            friction: [T::lit(5.3), T::lit(2.4), T::lit(1.1)],
            gravity_moment: [T::lit(2.56), T::lit(1.188), T::lit(0.30)],
        }
    }

    /// φ in the order of eq. (46) followed by a₁..a₃.
    pub fn to_vector(&self) -> ParameterVector<T> {
        let [b1, b2, b3] = self.beta;
        let [p1, p2, p3] = self.p;
        let [f1, f2, f3] = self.friction;
        let [a1, a2, a3] = self.gravity_moment;
        ParameterVector::from([b1, b2, b3, p1, p2, p3, f1, f2, f3, a1, a2, a3])
    }

    /// Inverse of [`Self::to_vector`].
    pub fn from_vector(phi: &ParameterVector<T>) -> Self {
        let [b1, b2, b3, p1, p2, p3, f1, f2, f3, a1, a2, a3]: [T; PARAMETER_COUNT] = (*phi).into();
        Self {
            beta: [b1, b2, b3],
            p: [p1, p2, p3],
            friction: [f1, f2, f3],
            gravity_moment: [a1, a2, a3],
        }
    }
}

/// Physical link data, as from CAD: per link its mass, the distance of its centre of mass
/// from its joint along the link, its inertia about the centre of mass (axis parallel to
/// the joint axes) and its length.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct PhysicalParameters<T> {
    /// Link masses m₁..m₃ in kg.
    pub mass: [T; 3],
    /// Centre-of-mass distances lc₁..lc₃ from each joint in m.
    pub com_distance: [T; 3],
    /// Inertias I₁..I₃ about each centre of mass in kg·m².
    pub com_inertia: [T; 3],
    /// Link lengths l₁..l₃ in m.
    pub length: [T; 3],
    /// Gravitational acceleration in m/s².
    pub gravity: T,
}

impl<T: Real> PhysicalParameters<T> {
    /// The lumped parameters (map in the notes; derived from the Lagrangian of the arm).
    /// Friction is not a rigid-body quantity and is passed in.
    pub fn to_lumped(&self, friction: [T; 3]) -> (ArmGeometry<T>, DynamicParameters<T>) {
        let [m1, m2, m3] = self.mass;
        let [c1, c2, c3] = self.com_distance;
        let [i1, i2, i3] = self.com_inertia;
        let [l1, l2, _] = self.length;
        let beta = [
            i1 + i2 + i3 + m1 * c1 * c1 + m2 * (l1 * l1 + c2 * c2) + m3 * (l1 * l1 + l2 * l2 + c3 * c3),
            i2 + i3 + m2 * c2 * c2 + m3 * (l2 * l2 + c3 * c3),
            i3 + m3 * c3 * c3,
        ];
        let p = [l1 * (m2 * c2 + m3 * l2), m3 * l1 * c3, m3 * l2 * c3];
        let gravity_moment = [m1 * c1 + (m2 + m3) * l1, m2 * c2 + m3 * l2, m3 * c3];
        (
            ArmGeometry {
                link_lengths: self.length,
                gravity: self.gravity,
            },
            DynamicParameters {
                beta,
                p,
                friction,
                gravity_moment,
            },
        )
    }
}
