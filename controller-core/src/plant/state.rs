//! The plant's state y = [θ, θ̇] as one vector, so that any `SVector` integrator takes it.

use crate::scalar::Real;
use nalgebra::{SVector, Vector3, Vector6};

/// y = [θ₁, θ₂, θ₃, θ̇₁, θ̇₂, θ̇₃] (rad, rad/s).
pub type JointState<T> = SVector<T, 6>;

/// y from θ and θ̇.
pub fn joint_state<T: Real>(theta: &Vector3<T>, theta_dot: &Vector3<T>) -> JointState<T> {
    Vector6::new(theta.x, theta.y, theta.z, theta_dot.x, theta_dot.y, theta_dot.z)
}

/// θ of y.
pub fn angles<T: Real>(y: &JointState<T>) -> Vector3<T> {
    Vector3::new(y.x, y.y, y.z)
}

/// θ̇ of y.
pub fn velocities<T: Real>(y: &JointState<T>) -> Vector3<T> {
    Vector3::new(y.w, y.a, y.b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_and_velocities_come_back_out() {
        let (q, v) = (Vector3::new(1.0, 2.0, 3.0), Vector3::new(4.0, 5.0, 6.0));
        let y = joint_state(&q, &v);
        assert_eq!(y, Vector6::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0));
        assert_eq!((angles(&y), velocities(&y)), (q, v));
    }
}
