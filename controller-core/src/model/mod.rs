//! The 3R arm of Section V: parameters, trigonometry, kinematics, dynamics, regressor.

pub mod dynamics;
pub mod kinematics;
pub mod params;
pub mod regressor;
pub mod trig;
