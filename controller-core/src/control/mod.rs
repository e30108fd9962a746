//! The control laws: configuration, the pure law, and the stateful per-tick controller.
//!
//! | module | what |
//! |---|---|
//! | [`config`] | the numbers: gains, geometry, limits (validated once) |
//! | [`law`] | the law top to bottom: (9)–(17), (34) |
//! | [`null_space`] | r_a of (13) with h of (23) or Remark 4, and ṙ_a (the augmented-Jacobian form) |
//! | [`adaptation`] | φ known (17) or adapted by (35): the parameter laws |
//! | [`split_composite`] | composite adaptation split: sums in the servo tick, the update in a background task |
//! | [`controller`] | `Controller<T, L, N>`: validate, evaluate, clip, update, once per tick |
//! | [`any`] | the structural choices as values, for files and command lines |

pub mod adaptation;
pub mod any;
pub mod config;
pub mod controller;
pub mod law;
pub mod null_space;
pub mod split_composite;
