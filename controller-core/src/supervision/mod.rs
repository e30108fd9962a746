//! Supervision (issue 11): detect collisions and sensor faults from the model, and stop the
//! arm in a defined way.
//!
//! | job | where |
//! |---|---|
//! | residual r_o ≈ τ_ext: the generalized-momentum observer | [`observer`] |

pub mod observer;

pub use observer::{MomentumObserver, ObserverConfig};
