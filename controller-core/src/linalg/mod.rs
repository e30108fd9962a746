//! Small fixed-size linear algebra the control law needs: the explicit pseudo-inverse.

pub mod pseudo_inverse;
