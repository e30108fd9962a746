//! The joint pose that puts the tool at a point with one joint angle given: where to start
//! an emulated or simulated arm on its path at any clock time (the redundancy of the 3R arm
//! is taken up by fixing θ₂, as the paper's sub-task does).

use controller_core::{ArmGeometry, Real};
use nalgebra::Vector2;

/// θ with θ₂ = `theta2` and x(θ) = `point` (the kinematics (47)), taking the elbow branch
/// whose θ₃ is nearer `theta3_near`; `None` if the point is out of reach.
pub fn pose_with_theta2<T: Real>(
    geometry: &ArmGeometry<T>,
    point: Vector2<T>,
    theta2: T,
    theta3_near: T,
) -> Option<[T; 3]> {
    let [l1, l2, l3] = geometry.link_lengths;
    let polar = |r: T, angle: T| {
        let (s, c) = angle.sin_cos();
        Vector2::new(r * c, r * s)
    };
    let arg = |v: Vector2<T>| v.y.atan2(v.x);
    let wrap = |v: T| {
        let (s, c) = v.sin_cos();
        s.atan2(c)
    };
    // x = R(θ₁)(a + l₃ e(ψ)) with a = l₁ e(0) + l₂ e(θ₂) and ψ = θ₂ + θ₃, so
    // |x|² = |a|² + l₃² + 2 l₃ |a| cos(ψ − arg a).
    let a = polar(l1, T::zero()) + polar(l2, theta2);
    let cos = (point.norm_squared() - a.norm_squared() - l3 * l3) / (T::lit(2.0) * l3 * a.norm());
    if !cos.finite() || cos.abs() > T::one() {
        return None;
    }
    let spread = cos.acos();
    let near = |psi: T| wrap(psi - theta2 - theta3_near).abs();
    let (plus, minus) = (arg(a) + spread, arg(a) - spread);
    let psi = if near(plus) <= near(minus) { plus } else { minus };
    let b = a + polar(l3, psi);
    Some([wrap(arg(point) - arg(b)), theta2, wrap(psi - theta2)])
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller_core::model::kinematics::Kinematics;
    use controller_core::model::trig::JointTrig;
    use nalgebra::Vector3;

    #[test]
    fn the_pose_reaches_the_point_with_the_given_theta2() {
        let g = ArmGeometry::<f64>::paper();
        for (x, y) in [(0.6, 0.5), (0.5, 0.6), (0.4, 0.5), (0.55, 0.42)] {
            let q = pose_with_theta2(&g, Vector2::new(x, y), 1.0, 1.0).unwrap();
            let reached = Kinematics::new(&g, &JointTrig::new(&Vector3::from(q)), &Vector3::zeros()).position;
            assert!((reached - Vector2::new(x, y)).norm() < 1e-12, "{q:?}");
            assert_eq!(q[1], 1.0);
            assert!(q[2] > 0.0, "the elbow branch near θ₃ = 1: {q:?}");
        }
        assert!(pose_with_theta2(&g, Vector2::new(5.0, 0.0), 1.0, 1.0).is_none());
    }
}
