//! The joints of the 3R arm: one numbering for the whole code base.
//!
//! Code names a joint by the [`Joint`] enum, so that no index can be out of range. People and
//! files number joints 1..=3 as the paper does ([`Joint::number`]); arrays are indexed 0..=2
//! ([`Joint::index`]). Those two conversions are the only places either number appears.

use crate::scalar::Real;
use core::fmt;
use nalgebra::{Matrix2x3, Vector2, Vector3};

/// A joint of the 3R arm.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Joint {
    /// Joint 1 (shoulder).
    First,
    /// Joint 2 (elbow).
    Second,
    /// Joint 3 (wrist).
    Third,
}

impl Joint {
    /// The three joints, base to tip.
    pub const ALL: [Joint; 3] = [Joint::First, Joint::Second, Joint::Third];

    /// 0, 1 or 2: the position of this joint's entry in a `[T; 3]` or a `Vector3`.
    #[inline(always)]
    pub const fn index(self) -> usize {
        match self {
            Joint::First => 0,
            Joint::Second => 1,
            Joint::Third => 2,
        }
    }

    /// 1, 2 or 3: the paper's (and a person's) number of this joint.
    #[inline(always)]
    pub const fn number(self) -> u8 {
        match self {
            Joint::First => 1,
            Joint::Second => 2,
            Joint::Third => 3,
        }
    }

    /// The joint at array position `index` (0..=2), if any.
    pub const fn from_index(index: usize) -> Option<Joint> {
        match index {
            0 => Some(Joint::First),
            1 => Some(Joint::Second),
            2 => Some(Joint::Third),
            _ => None,
        }
    }

    /// The joint a person numbers `number` (1..=3), if any.
    pub const fn from_number(number: u8) -> Option<Joint> {
        match number {
            1 => Some(Joint::First),
            2 => Some(Joint::Second),
            3 => Some(Joint::Third),
            _ => None,
        }
    }

    /// This joint's entry of a per-joint array.
    #[inline(always)]
    pub fn of_array<T: Copy>(self, values: &[T; 3]) -> T {
        match self {
            Joint::First => values[0],
            Joint::Second => values[1],
            Joint::Third => values[2],
        }
    }

    /// The other two joints, in increasing order.
    #[inline(always)]
    pub const fn others(self) -> (Joint, Joint) {
        match self {
            Joint::First => (Joint::Second, Joint::Third),
            Joint::Second => (Joint::First, Joint::Third),
            Joint::Third => (Joint::First, Joint::Second),
        }
    }

    /// The vector with `along` at this joint and `others` at [`Joint::others`], in order.
    #[inline(always)]
    pub fn assemble<T: Real>(self, along: T, (a, b): (T, T)) -> Vector3<T> {
        match self {
            Joint::First => Vector3::new(along, a, b),
            Joint::Second => Vector3::new(a, along, b),
            Joint::Third => Vector3::new(a, b, along),
        }
    }

    /// The unit vector eᵢ of this joint.
    pub fn unit<T: Real>(self) -> Vector3<T> {
        match self {
            Joint::First => Vector3::x(),
            Joint::Second => Vector3::y(),
            Joint::Third => Vector3::z(),
        }
    }

    /// Column i of a 2×3 matrix (J or J̇: what J eᵢ selects).
    #[inline(always)]
    pub fn column_of<T: Real>(self, m: &Matrix2x3<T>) -> Vector2<T> {
        match self {
            Joint::First => Vector2::new(m.m11, m.m21),
            Joint::Second => Vector2::new(m.m12, m.m22),
            Joint::Third => Vector2::new(m.m13, m.m23),
        }
    }

    /// v with `delta` added to component i.
    #[inline(always)]
    pub fn add_to<T: Real>(self, v: &Vector3<T>, delta: T) -> Vector3<T> {
        let mut out = *v;
        match self {
            Joint::First => out.x += delta,
            Joint::Second => out.y += delta,
            Joint::Third => out.z += delta,
        }
        out
    }

    /// Component i of v (θᵢ of θ).
    #[inline(always)]
    pub fn of<T: Real>(self, v: &Vector3<T>) -> T {
        match self {
            Joint::First => v.x,
            Joint::Second => v.y,
            Joint::Third => v.z,
        }
    }
}

impl fmt::Display for Joint {
    /// "joint 1", "joint 2", "joint 3".
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "joint {}", self.number())
    }
}

/// A joint chosen at run time (the [`Joint`] value) or at compile time (the zero-sized
/// [`First`], [`Second`], [`Third`]), for types such as [`crate::JointTarget`] whose code is
/// cheaper when the joint is a constant.
pub trait JointSelector: Copy {
    /// The joint.
    fn joint(self) -> Joint;
}

impl JointSelector for Joint {
    #[inline(always)]
    fn joint(self) -> Joint {
        self
    }
}

macro_rules! fixed_joint {
    ($name:ident, $doc:literal) => {
        #[doc = $doc]
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
        #[cfg_attr(feature = "defmt", derive(defmt::Format))]
        pub struct $name;

        impl JointSelector for $name {
            #[inline(always)]
            fn joint(self) -> Joint {
                Joint::$name
            }
        }
    };
}

fixed_joint!(First, "[`Joint::First`] as a type.");
fixed_joint!(Second, "[`Joint::Second`] as a type.");
fixed_joint!(Third, "[`Joint::Third`] as a type.");

/// In files a joint is its number, 1..=3.
#[cfg(feature = "serde")]
impl serde::Serialize for Joint {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_u8(self.number())
    }
}

#[cfg(feature = "serde")]
impl<'de> serde::Deserialize<'de> for Joint {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let number = u8::deserialize(deserializer)?;
        Joint::from_number(number).ok_or_else(|| {
            serde::de::Error::invalid_value(
                serde::de::Unexpected::Unsigned(number.into()),
                &"a joint number 1, 2 or 3",
            )
        })
    }
}

#[cfg(test)]
#[allow(clippy::indexing_slicing)]
mod tests {
    use super::*;

    #[test]
    fn index_and_number_are_inverse_and_agree_with_the_vector_components() {
        for (i, joint) in Joint::ALL.into_iter().enumerate() {
            assert_eq!(joint.index(), i);
            assert_eq!(usize::from(joint.number()), i + 1);
            assert_eq!(Joint::from_index(i), Some(joint));
            assert_eq!(Joint::from_number(joint.number()), Some(joint));
            let v = Vector3::new(10.0, 20.0, 30.0);
            assert_eq!(joint.of(&v), v[i]);
            assert_eq!(joint.of_array(&[10.0, 20.0, 30.0]), v[i]);
            assert_eq!(joint.unit::<f64>()[i], 1.0);
        }
        for joint in Joint::ALL {
            let (a, b) = joint.others();
            assert!(a < b && a != joint && b != joint);
            let v = joint.assemble(1.0, (2.0, 3.0));
            assert_eq!((joint.of(&v), a.of(&v), b.of(&v)), (1.0, 2.0, 3.0));
        }
        assert_eq!(Joint::from_index(3), None);
        assert_eq!(Joint::from_number(0), None);
        assert_eq!(Joint::from_number(4), None);
    }
}
