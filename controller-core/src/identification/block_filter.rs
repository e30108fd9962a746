//! The filtered regressor at a background task's rate: W\[τ\] = Y_f φ from block averages of
//! the servo ticks, for composite adaptation split between the servo tick and a slower task
//! ([`crate::control::split_composite`]).
//!
//! # Why block averages keep the identity
//!
//! The identity of [`super::filtered_regressor`] holds for W(s) = λ/(s+λ) because sW = λ(1 − W).
//! Put the moving average B\[x\](t) = (1/h)∫_{t−h}^{t} x over one block of h = N·T in front of W
//! on both sides. B is linear and commutes with d/dt, so W\[B\[ṗ\]\] = λ(B\[p\] − W\[B\[p\]\]) and
//!
//! W\[B\[τ\]\] = (λB\[Y_p\] − λW\[B\[Y_p\]\] + W\[B\[Y_q\]\]) φ:
//!
//! the same fifteen signals and the same table as [`super::compact_filter`], with each signal x
//! replaced by its block average B\[x\] and W run once per block. The servo tick only adds its
//! fifteen signals and its torque into sums; this filter takes the averages at the block's end.
//!
//! # The averages, to second order
//!
//! Both sides must average over the same span. The signals are samples of smooth functions:
//! their sum over the block's N ticks is, by the midpoint rule, the integral over the span from
//! half a period before the first tick to half a period after the last (error O(T²)). The
//! torque is held by the drive over each period, so its integral over that same span is exact:
//! the torques of the block's ticks, with the last one and the one before the first counted
//! half ([`crate::control::split_composite::CompositeBlock`]). Summing the torques of the same
//! ticks instead would shift the two sides by half a period (an O(T) mismatch). B\[x\] and B\[τ\]
//! are smooth between block ends, so W takes them with the first-order hold of
//! [`super::low_pass`] at period h: W\[B\[τ\]\] − Y_f φ stays at O(h²) (checked along the plant by
//! `tests/split_composite.rs`).

use super::compact_filter::{CompactRegressor, CompactSample, SIGNALS};
use super::low_pass::LowPass;
use crate::error::ConfigError;
use crate::scalar::Real;
use nalgebra::Vector3;

/// W\[B\[·\]\] of the fifteen signals and the torque, one step per block (see the module).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlockFilter<T> {
    /// λ, rad/s.
    bandwidth: T,
    /// a = e^{−λh}.
    decay: T,
    /// c, the weight of the newer sample of the first-order hold over h.
    current: T,
    /// (1 − a)(1 − c): the weight with which a block's average enters v.
    next: T,
    /// 1 − c: v of a filter at rest with a constant input u is (1 − c)u.
    rest: T,
    /// v of the fifteen signals (W\[x\] = v + c x).
    signals: [T; SIGNALS],
    /// v of the torque.
    torque: Vector3<T>,
    blocks: u32,
    settle_blocks: u32,
}

impl<T: Real> BlockFilter<T> {
    /// W(s) = λ/(s+λ) at `bandwidth` λ (rad/s) for blocks of `block_period` h (s), λh ∈ (0, 20].
    pub fn new(bandwidth: T, block_period: T) -> Result<Self, ConfigError> {
        let f = LowPass::new(bandwidth, block_period)?;
        let (a, c) = (f.decay(), f.current_weight());
        let settle = libm::ceil(7.0 / (bandwidth.to_f64() * block_period.to_f64()));
        Ok(Self {
            bandwidth,
            decay: a,
            current: c,
            next: f.held_weight() * (T::one() - c),
            rest: T::one() - c,
            signals: [T::zero(); SIGNALS],
            torque: Vector3::zeros(),
            blocks: 0,
            settle_blocks: if settle < 4.0e9 { settle as u32 } else { u32::MAX },
        })
    }

    /// One block: `signals` and `torque` are the block averages B\[x\] and B\[τ\] (N·m) at its end.
    /// Returns Y_f and W\[B\[τ\]\] there. The first block after a start or [`Self::reset`] starts
    /// the filter at rest (W\[x\] = x).
    pub fn step(&mut self, signals: &[T; SIGNALS], torque: &Vector3<T>) -> CompactSample<T> {
        if self.blocks == 0 {
            self.signals = signals.map(|x| self.rest * x);
            self.torque = torque * self.rest;
        }
        let (a, c, d, lam) = (self.decay, self.current, self.next, self.bandwidth);
        let mut w = [T::zero(); SIGNALS];
        for ((v, x), z) in self.signals.iter_mut().zip(signals).zip(w.iter_mut()) {
            *z = *v + c * *x;
            *v = a * *v + d * *x;
        }
        let filtered_torque = self.torque + torque * c;
        self.torque = self.torque * a + torque * d;
        self.blocks = self.blocks.saturating_add(1);
        // Dx = λ(x − W[x]) (W[ẋ] for a filter started at rest), then the module table of
        // `compact_filter`.
        let [xw1, xw2, xw3, xa, xb, xc, xd, xe, xf, _, _, _, _, _, _] = *signals;
        let [zw1, zw2, zw3, za, zb, zc, zd, ze, zf, zk1, zk2, zk3, zg1, zg2, zg3] = w;
        let rate = |x: T, z: T| lam * (x - z);
        let (da, db, dc, dd, de, df) = (
            rate(xa, za),
            rate(xb, zb),
            rate(xc, zc),
            rate(xd, zd),
            rate(xe, ze),
            rate(xf, zf),
        );
        CompactSample {
            regressor: CompactRegressor {
                inertia: [rate(xw1, zw1), rate(xw2, zw2), rate(xw3, zw3)],
                coupling1: [da + da + db, da + zk1],
                coupling2: [dc + dc + dd, dc + zk2],
                coupling3: [de + de + df, de + zk3],
                friction: [zw1, zw2, zw3],
                gravity: [zg1, zg2, zg3],
            },
            torque: filtered_torque,
        }
    }

    /// True once seven filter time constants have passed since the first block.
    pub fn settled(&self) -> bool {
        self.blocks >= self.settle_blocks
    }

    /// Blocks since the start or the last reset (saturating).
    pub fn blocks(&self) -> u32 {
        self.blocks
    }

    /// λ, rad/s.
    pub fn bandwidth(&self) -> T {
        self.bandwidth
    }

    /// Forgets everything: the next block starts the filter again.
    pub fn reset(&mut self) {
        self.blocks = 0;
    }
}
