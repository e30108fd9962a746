//! The true arm's parameters as a scenario or parameter file writes them. The arm itself is
//! `controller_core::plant::Plant`, the one the firmware's emulated rig and the tests run.

use controller_core::stability::JointRange;
use controller_core::{ArmGeometry, DynamicParameters, PhysicalParameters};
use serde::{Deserialize, Serialize};

/// Arm parameters as a user writes them: link lengths `l`, gravity `g`, viscous friction
/// `fd`, and either physical link data (`m`, `lc`, `I`) or lumped parameters (`beta`, `p`,
/// `a`), but not both.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmParams {
    /// Link lengths l₁..l₃, m.
    pub l: [f64; 3],
    /// Gravitational acceleration along −Z, m/s² (0 for a horizontal arm).
    pub g: f64,
    /// Viscous friction f_d1..f_d3, N·m·s/rad (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fd: Option<[f64; 3]>,
    /// Link masses, kg (physical form).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub m: Option<[f64; 3]>,
    /// Centre-of-mass distances from each joint, m (physical form).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lc: Option<[f64; 3]>,
    /// Inertias about each centre of mass, kg·m² (physical form).
    #[serde(default, rename = "I", skip_serializing_if = "Option::is_none")]
    pub inertia: Option<[f64; 3]>,
    /// β₁..β₃, kg·m² (lumped form).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beta: Option<[f64; 3]>,
    /// p₁..p₃, kg·m² (lumped form).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p: Option<[f64; 3]>,
    /// Gravity moments a₁..a₃, kg·m (lumped form).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a: Option<[f64; 3]>,
}

impl ArmParams {
    /// The paper's printed lumped numbers (Section V) in the vertical plane.
    pub fn paper() -> Self {
        let d = DynamicParameters::<f64>::paper();
        let geo = ArmGeometry::<f64>::paper();
        Self {
            l: geo.link_lengths,
            g: geo.gravity,
            fd: Some(d.friction),
            m: None,
            lc: None,
            inertia: None,
            beta: Some(d.beta),
            p: Some(d.p),
            a: Some(d.gravity_moment),
        }
    }

    /// Geometry and lumped parameters; the error names the offending field(s).
    pub fn resolve(&self) -> Result<(ArmGeometry<f64>, DynamicParameters<f64>), String> {
        let friction = self.fd.unwrap_or([0.0; 3]);
        let physical = [self.m.is_some(), self.lc.is_some(), self.inertia.is_some()];
        let lumped = [self.beta.is_some(), self.p.is_some(), self.a.is_some()];
        let finite3 = |v: &[f64; 3], name: &str| -> Result<(), String> {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(format!("`{name}`: expected 3 finite numbers, got {v:?}"))
            }
        };
        finite3(&self.l, "l")?;
        finite3(&friction, "fd")?;
        if self.l.iter().any(|&x| x <= 0.0) {
            return Err(format!(
                "`l`: expected 3 positive link lengths in m, got {:?}",
                self.l
            ));
        }
        if !(self.g.is_finite() && self.g >= 0.0) {
            return Err(format!(
                "`g`: expected a finite, non-negative number in m/s², got {}",
                self.g
            ));
        }
        let geometry = ArmGeometry {
            link_lengths: self.l,
            gravity: self.g,
        };
        let (geometry, params) = match (physical, lumped) {
            ([true, true, true], [false, false, false]) => {
                let (m, lc, i) = (
                    self.m.unwrap_or_default(),
                    self.lc.unwrap_or_default(),
                    self.inertia.unwrap_or_default(),
                );
                finite3(&m, "m")?;
                finite3(&lc, "lc")?;
                finite3(&i, "I")?;
                if m.iter().chain(&i).any(|&x| x < 0.0) {
                    return Err("`m`, `I`: masses and inertias must not be negative".into());
                }
                PhysicalParameters {
                    mass: m,
                    com_distance: lc,
                    com_inertia: i,
                    length: self.l,
                    gravity: self.g,
                }
                .to_lumped(friction)
            }
            ([false, false, false], [true, true, true]) => {
                let (beta, p, a) = (
                    self.beta.unwrap_or_default(),
                    self.p.unwrap_or_default(),
                    self.a.unwrap_or_default(),
                );
                finite3(&beta, "beta")?;
                finite3(&p, "p")?;
                finite3(&a, "a")?;
                (
                    geometry,
                    DynamicParameters {
                        beta,
                        p,
                        friction,
                        gravity_moment: a,
                    },
                )
            }
            _ => {
                return Err(
                    "expected either all of the physical fields `m`, `lc`, `I` or all of the lumped \
                     fields `beta`, `p`, `a` (and not both)"
                        .into(),
                )
            }
        };
        if let Some(lambda) = min_inertia_eigenvalue(&params) {
            if lambda <= 0.0 {
                return Err(format!(
                    "the inertia matrix M(θ) is not positive definite for these parameters \
                     (smallest eigenvalue over the joint space ≤ {lambda:.3e} kg·m²)"
                ));
            }
        }
        Ok((geometry, params))
    }
}

/// The smallest eigenvalue of M(θ) over a grid of the joint space (M depends on θ₂, θ₃ only).
pub fn min_inertia_eigenvalue(params: &DynamicParameters<f64>) -> Option<f64> {
    // The core's bounded grid search (the same one the start-up stability check uses);
    // it returns 0 where M is not positive definite somewhere on the grid.
    let lambda = controller_core::stability::min_inertia_eigenvalue(params, &JointRange::full());
    lambda.is_finite().then_some(lambda)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_parameters_resolve_and_are_positive_definite() {
        let (geo, p) = ArmParams::paper().resolve().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(geo.link_lengths, [0.4, 0.36, 0.30]);
        let lambda = min_inertia_eigenvalue(&p).unwrap_or(f64::NAN);
        assert!(lambda > 0.0 && lambda < 0.01, "λ_min = {lambda}");
    }

    #[test]
    fn mixed_or_incomplete_parameter_forms_are_refused() {
        let mut a = ArmParams::paper();
        a.m = Some([1.0; 3]);
        assert!(a
            .resolve()
            .is_err_and(|e| e.contains("either all of the physical")));
        let mut b = ArmParams::paper();
        b.p = None;
        assert!(b.resolve().is_err());
        let mut c = ArmParams::paper();
        c.l = [0.4, -0.1, 0.3];
        assert!(c.resolve().is_err_and(|e| e.contains("`l`")));
        let mut d = ArmParams::paper();
        d.beta = Some([0.01, 0.01, 0.01]);
        assert!(d.resolve().is_err_and(|e| e.contains("positive definite")));
    }
}
