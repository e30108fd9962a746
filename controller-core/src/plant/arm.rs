//! The simulated arm: eq. (1) with the *true* parameters and the faults of the world,
//! M θ̈ + C θ̇ + G + F_d θ̇ = τ_d + Jᵀ F,
//! where τ_d is the torque the drives deliver (the commanded τ, less a torque loss) and F the
//! force on the tip (a wall, a push). Nothing here is known to the controller.

use super::error::PlantError;
use super::force_pulse::ForcePulse;
use super::integrator::rk4_step;
use super::payload::with_tip_payload;
use super::state::{angles, joint_state, velocities, JointState};
use super::torque_loss::TorqueLoss;
use super::wall::{Contact, Wall};
use crate::model::dynamics::{forward_dynamics, kinetic_energy, potential_energy};
use crate::model::kinematics::Kinematics;
use crate::model::params::{ArmGeometry, DynamicParameters};
use crate::model::trig::JointTrig;
use crate::scalar::Real;
use nalgebra::{Vector2, Vector3};

/// The faults the world imposes on the arm (none by default).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PlantFaults<T> {
    /// A wall the tip may hit.
    pub wall: Option<Wall<T>>,
    /// A push on the tip.
    pub force_pulse: Option<ForcePulse<T>>,
    /// A drive that delivers only part of its torque.
    pub torque_loss: Option<TorqueLoss<T>>,
}

impl<T> Default for PlantFaults<T> {
    fn default() -> Self {
        Self {
            wall: None,
            force_pulse: None,
            torque_loss: None,
        }
    }
}

/// The true arm.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Plant<T> {
    /// Link lengths and g.
    pub geometry: ArmGeometry<T>,
    /// The true lumped parameters φ (friction included).
    pub params: DynamicParameters<T>,
    /// What goes wrong, and when.
    pub faults: PlantFaults<T>,
}

/// What the arm and its surroundings do at one instant: what a metric or a figure needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantReport<T> {
    /// The true tip position x = f(θ), m.
    pub tip_position: Vector2<T>,
    /// ẋ = J θ̇, m/s.
    pub tip_velocity: Vector2<T>,
    /// The wall's push and how deep the tip is in it.
    pub contact: Contact<T>,
    /// Every force on the tip (wall and push), N.
    pub external_force: Vector2<T>,
    /// τ_d, the torque the drives deliver, N·m.
    pub delivered_torque: Vector3<T>,
}

impl<T: Real> Plant<T> {
    /// The arm with `params`, no faults.
    pub fn new(geometry: ArmGeometry<T>, params: DynamicParameters<T>) -> Self {
        Self {
            geometry,
            params,
            faults: PlantFaults::default(),
        }
    }

    /// The paper's arm (Section V's lumped parameters, vertical plane).
    pub fn paper() -> Self {
        Self::new(ArmGeometry::paper(), DynamicParameters::paper())
    }

    /// Puts a point mass `mass` (kg) at the tip of link 3 (see [`with_tip_payload`]).
    pub fn add_tip_payload(&mut self, mass: T) {
        self.params = with_tip_payload(&self.params, self.geometry.link_lengths, mass);
    }

    fn delivered(&self, t: T, commanded: &Vector3<T>) -> Vector3<T> {
        match &self.faults.torque_loss {
            Some(loss) => loss.delivered(t, commanded),
            None => *commanded,
        }
    }

    fn has_tip_forces(&self) -> bool {
        self.faults.wall.is_some() || self.faults.force_pulse.is_some()
    }

    /// x, ẋ, J, the wall's contact and the sum of the tip forces.
    fn tip(
        &self,
        t: T,
        trig: &JointTrig<T>,
        theta_dot: &Vector3<T>,
    ) -> (Kinematics<T>, Vector2<T>, Contact<T>, Vector2<T>) {
        let kin = Kinematics::new(&self.geometry, trig, theta_dot);
        let velocity = kin.jacobian * theta_dot;
        let contact = match &self.faults.wall {
            Some(wall) => wall.contact(t, &kin.position, &velocity),
            None => Contact::none(),
        };
        let push = match &self.faults.force_pulse {
            Some(pulse) => pulse.force_at(t),
            None => Vector2::zeros(),
        };
        (kin, velocity, contact, contact.force + push)
    }

    /// θ̈ at time t under the commanded torque (eq. 1 with τ_d + JᵀF on the right).
    pub fn acceleration(
        &self,
        t: T,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        commanded: &Vector3<T>,
    ) -> Result<Vector3<T>, PlantError> {
        let trig = JointTrig::new(theta);
        let mut torque = self.delivered(t, commanded);
        if self.has_tip_forces() {
            let (kin, _, _, force) = self.tip(t, &trig, theta_dot);
            torque += kin.jacobian.tr_mul(&force);
        }
        let acc = forward_dynamics(&self.geometry, &self.params, &trig, theta_dot, &torque)
            .ok_or(PlantError::NotPositiveDefinite)?;
        if acc.iter().all(|a| a.finite()) {
            Ok(acc)
        } else {
            Err(PlantError::NotFinite)
        }
    }

    /// ẏ = [θ̇, θ̈] at time t under the commanded torque.
    pub fn derivative(
        &self,
        t: T,
        y: &JointState<T>,
        commanded: &Vector3<T>,
    ) -> Result<JointState<T>, PlantError> {
        let theta_dot = velocities(y);
        let acc = self.acceleration(t, &angles(y), &theta_dot, commanded)?;
        Ok(joint_state(&theta_dot, &acc))
    }

    /// y at t + `dt` from y at `t`, by `substeps` RK4 steps, with the commanded torque a
    /// function of the state (constant for an ideal drive; a motor's back-EMF makes it depend
    /// on θ̇). An error leaves the caller's state as it was.
    pub fn advance(
        &self,
        t: T,
        y: &JointState<T>,
        dt: T,
        substeps: u32,
        torque: impl Fn(&JointState<T>) -> Vector3<T>,
    ) -> Result<JointState<T>, PlantError> {
        let mut f = |t: T, y: &JointState<T>| self.derivative(t, y, &torque(y));
        // h from dt itself: t + dt − t is not dt in f32 once t is large.
        let n = substeps.max(1);
        let h = dt / T::lit(f64::from(n));
        let (mut next, mut time) = (*y, t);
        for _ in 0..n {
            next = rk4_step(&mut f, time, &next, h)?;
            time += h;
        }
        if next.iter().all(|v| v.finite()) {
            Ok(next)
        } else {
            Err(PlantError::NotFinite)
        }
    }

    /// The tip, the contact and the torque delivered at time t (for logs and metrics).
    pub fn report(
        &self,
        t: T,
        theta: &Vector3<T>,
        theta_dot: &Vector3<T>,
        commanded: &Vector3<T>,
    ) -> PlantReport<T> {
        let (kin, tip_velocity, contact, external_force) = self.tip(t, &JointTrig::new(theta), theta_dot);
        PlantReport {
            tip_position: kin.position,
            tip_velocity,
            contact,
            external_force,
            delivered_torque: self.delivered(t, commanded),
        }
    }

    /// The arm's mechanical energy ½θ̇ᵀMθ̇ + U(θ), J (the wall's spring not included).
    pub fn energy(&self, theta: &Vector3<T>, theta_dot: &Vector3<T>) -> T {
        let trig = JointTrig::new(theta);
        kinetic_energy(&self.params, &trig, theta_dot) + potential_energy(&self.geometry, &self.params, &trig)
    }
}
