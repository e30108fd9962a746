//! The one simulated arm that host-sim, the firmware's emulated rig and the tests all run:
//! eq. (1) with the true parameters, viscous friction, a tip payload, the faults of the world
//! (a wall, a push, a drive losing torque) and RK4 sub-stepping over a servo period.
//!
//! | file | what |
//! |---|---|
//! | [`arm`] | [`Plant`]: M θ̈ + C θ̇ + G + F_d θ̇ = τ_d + Jᵀ F, its state derivative, RK4 over a period, what it reports |
//! | [`state`] | y = [θ, θ̇] as one `SVector` |
//! | [`integrator`] | classical RK4 over any `SVector<T, N>` with a right-hand side that may refuse |
//! | [`payload`] | a point mass at the tip as a change of the lumps |
//! | [`wall`] | a unilateral spring–damper wall |
//! | [`force_pulse`] | a force on the tip over a time window |
//! | [`torque_loss`] | one drive delivering a fraction of its torque |
//! | [`error`] | why a state was refused |
//!
//! Generic over [`Real`](crate::Real): the emulated Cortex-M4F runs it in f32. Continuous-time
//! integrators (host-sim's Dormand–Prince) take [`Plant::derivative`] or
//! [`Plant::acceleration`].

pub mod arm;
pub mod error;
pub mod force_pulse;
pub mod integrator;
pub mod payload;
pub mod state;
pub mod torque_loss;
pub mod wall;

pub use arm::{Plant, PlantFaults, PlantReport};
pub use error::PlantError;
pub use force_pulse::ForcePulse;
pub use integrator::{rk4_interval, rk4_step};
pub use payload::with_tip_payload;
pub use state::{angles, joint_state, velocities, JointState};
pub use torque_loss::TorqueLoss;
pub use wall::{Contact, Wall};
