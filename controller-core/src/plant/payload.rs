//! A payload: a point mass at the tip of link 3, as a change of the lumped parameters.
//!
//! In the lumped map of `PhysicalParameters::to_lumped` link 3 enters only through its mass
//! m₃, its first moment m₃lc₃ and its inertia about joint 3, I₃ + m₃lc₃². A point mass m at the
//! tip (distance l₃ from joint 3) adds m, m·l₃ and m·l₃² to those three, so every lump that
//! contains them grows linearly in m:
//!
//! β₁ += m(l₁² + l₂² + l₃²), β₂ += m(l₂² + l₃²), β₃ += m l₃²,
//! p₁ += m l₁l₂, p₂ += m l₁l₃, p₃ += m l₂l₃,
//! a₁ += m l₁, a₂ += m l₂, a₃ += m l₃; friction is unchanged.
//!
//! (The same increments follow from the tip's kinetic energy ½m‖ẋ‖² with
//! ‖x‖² = Σl² + 2l₁l₂c₂ + 2l₁l₃c₂₃ + 2l₂l₃c₃; the tests compare with `to_lumped` of the
//! merged link.)

use crate::model::params::DynamicParameters;
use crate::scalar::Real;

/// φ of the arm with a point mass `mass` (kg) added at the tip of link 3. A negative mass
/// removes one (a dropped load), as long as M stays positive definite.
pub fn with_tip_payload<T: Real>(
    params: &DynamicParameters<T>,
    link_lengths: [T; 3],
    mass: T,
) -> DynamicParameters<T> {
    let [l1, l2, l3] = link_lengths;
    let mut p = *params;
    let [b1, b2, b3] = &mut p.beta;
    *b1 += mass * (l1 * l1 + l2 * l2 + l3 * l3);
    *b2 += mass * (l2 * l2 + l3 * l3);
    *b3 += mass * l3 * l3;
    let [p1, p2, p3] = &mut p.p;
    *p1 += mass * l1 * l2;
    *p2 += mass * l1 * l3;
    *p3 += mass * l2 * l3;
    let [a1, a2, a3] = &mut p.gravity_moment;
    *a1 += mass * l1;
    *a2 += mass * l2;
    *a3 += mass * l3;
    p
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::params::PhysicalParameters;

    /// Link 3 of `body` with a point mass m at its tip merged in: mass m₃ + m, the combined
    /// centre of mass, and the inertia about it by the parallel-axis theorem.
    fn merged(body: &PhysicalParameters<f64>, m: f64) -> PhysicalParameters<f64> {
        let l3 = body.length[2];
        let (m3, c3, i3) = (body.mass[2], body.com_distance[2], body.com_inertia[2]);
        let c = (m3 * c3 + m * l3) / (m3 + m);
        let mut out = *body;
        out.mass[2] = m3 + m;
        out.com_distance[2] = c;
        out.com_inertia[2] = i3 + m3 * (c3 - c).powi(2) + m * (l3 - c).powi(2);
        out
    }

    #[test]
    fn the_lumps_change_as_the_physical_map_of_the_merged_link_says() {
        let l = [0.4, 0.36, 0.30];
        let friction = [5.3, 2.4, 1.1];
        // An arbitrary arm, and the paper's masses with slender rods centred on their links.
        let arbitrary = PhysicalParameters::<f64> {
            mass: [3.0, 2.2, 1.3],
            com_distance: [0.2, 0.17, 0.12],
            com_inertia: [0.05, 0.03, 0.01],
            length: l,
            gravity: 9.81,
        };
        let m = [3.6, 2.6, 2.0];
        let rods = PhysicalParameters::<f64> {
            mass: m,
            com_distance: l.map(|x| x / 2.0),
            com_inertia: [
                m[0] * l[0] * l[0] / 12.0,
                m[1] * l[1] * l[1] / 12.0,
                m[2] * l[2] * l[2] / 12.0,
            ],
            length: l,
            gravity: 9.81,
        };
        for body in [arbitrary, rods] {
            for mass in [0.25, 1.0, 1.5, 3.0] {
                let (_, base) = body.to_lumped(friction);
                let want = merged(&body, mass).to_lumped(friction).1.to_vector();
                let got = with_tip_payload(&base, l, mass).to_vector();
                assert!((got - want).amax() < 1e-12, "m = {mass}: {got} vs {want}");
                assert!((got - base.to_vector()).amax() > 0.3 * mass);
            }
        }
    }

    #[test]
    fn a_kilogram_doubles_the_papers_a3() {
        // a₃ = m₃lc₃ = 0.3 kg·m in the paper; 1 kg at l₃ = 0.3 m adds 0.3.
        let p = DynamicParameters::<f64>::paper();
        let q = with_tip_payload(&p, [0.4, 0.36, 0.30], 1.0);
        assert!((q.gravity_moment[2] - 0.6).abs() < 1e-12);
        assert_eq!(q.friction, p.friction);
    }

    #[test]
    fn removing_the_mass_again_restores_the_arm() {
        let p = DynamicParameters::<f64>::paper();
        let l = [0.4, 0.36, 0.30];
        let back = with_tip_payload(&with_tip_payload(&p, l, 1.0), l, -1.0);
        assert!((back.to_vector() - p.to_vector()).amax() < 1e-15);
    }
}
