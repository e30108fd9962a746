//! Identification of φ from measured motion and applied torque: everything that needs
//! neither θ̈ nor allocation, so that it runs on the target as well as on the host.
//!
//! | piece | where |
//! |---|---|
//! | why an update was refused | [`error`] |
//! | p = M(θ)θ̇ = Y_p φ and τ − ṗ = Y_q φ (the momentum form of eq. 1) | [`momentum_regressor`] |
//! | W(s) = λ/(s+λ), discretised for held and for sampled inputs | [`low_pass`] |
//! | W\[τ\] = Y_f φ, updated once per tick (Slotine & Li's filtered regressor) | [`filtered_regressor`] |
//! | the same in the fifteen scalars it is made of, what composite adaptation runs per tick | [`compact_filter`] |
//! | the same from block averages, once per block of servo ticks (split composite adaptation) | [`block_filter`] |
//! | recursive least squares with bounded-gain forgetting, 12×12 | [`recursive_least_squares`] |
//! | numerical rank and condition number of the stacked regressor | [`conditioning`] |
//! | the prediction-error term of composite adaptation, and its Lyapunov argument | [`composite`] |
//! | a finite Fourier series x_d(t) for exciting motion | [`excitation`] |
//!
//! # Why a filtered regressor
//!
//! The regressor of eq. (16) with r_a = θ̇ gives τ = Y(θ, θ̇, θ̇, θ̈)φ, which needs θ̈: a
//! second difference of quantised angles, useless. Filter both sides of the dynamics with
//! W(s) = λ/(s+λ) instead (Slotine & Li 1989). With p = M(θ)θ̇ = Y_p(θ, θ̇)φ and
//! Ṁ = C + Cᵀ (Ṁ − 2C is skew), eq. (1) reads
//!
//! τ = Mθ̈ + Cθ̇ + G + F_dθ̇ = ṗ − Ṁθ̇ + Cθ̇ + G + F_dθ̇ = ṗ − Cᵀθ̇ + G + F_dθ̇,
//!
//! and W\[ṗ\] = sW\[p\] = λ(p − W\[p\]) (for a filter started at W\[p\](0) = p(0)), so
//!
//! W\[τ\] = λ(Y_p φ − W\[Y_p φ\]) + W\[(−Cᵀθ̇ + G + F_dθ̇)\] = (λY_p − λW\[Y_p\] + W\[Y_q\]) φ = Y_f φ
//!
//! with Y_q φ = −Cᵀθ̇ + G + F_dθ̇. Both Y_p and Y_q are linear in φ and need only θ and θ̇.
//! −Cᵀθ̇ = −½∂(θ̇ᵀMθ̇)/∂θ does not depend on which factorisation C is used (any two differ
//! by a skew matrix that annihilates θ̇).
pub mod block_filter;
pub mod compact_filter;
pub mod composite;
pub mod conditioning;
pub mod error;
pub mod excitation;
pub mod filtered_regressor;
pub mod low_pass;
pub mod momentum_regressor;
pub mod recursive_least_squares;
