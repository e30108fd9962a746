//! The filtered regressor as composite adaptation runs it every tick: fifteen filtered
//! scalars instead of a 3×12 matrix.
//!
//! Y_f = λY_p − λW\[Y_p\] + W\[Y_q\] (see [`super::filtered_regressor`]) has 23 structural
//! nonzeros, but they are built from few signals, and W is linear. With w = θ̇ and
//! A = c₂w₁, B = c₂w₂, C = c₂₃w₁, D = c₂₃(w₂+w₃), E = c₃(w₁+w₂), F = c₃w₃ (Y_p's entries,
//! from M = B + Σ pₖcos(qₖ)Aₖ), k₁ = s₂w₁w₁₂, k₂ = s₂₃w₁w₁₂₃, k₃ = s₃w₁₂w₁₂₃ (−Cᵀθ̇) and
//! G = g(c₁, c₁₂, c₁₂₃), writing Dx = λ(x − W\[x\]):
//!
//! | column | row 1 | row 2 | row 3 |
//! |---|---|---|---|
//! | β₁ | Dw₁ | 0 | 0 |
//! | β₂ | Dw₂ | Dw₁ + Dw₂ | 0 |
//! | β₃ | Dw₃ | Dw₃ | Dw₁ + Dw₂ + Dw₃ |
//! | p₁ | 2DA + DB | DA + W\[k₁\] | 0 |
//! | p₂ | 2DC + DD | DC + W\[k₂\] | DC + W\[k₂\] |
//! | p₃ | 2DE + DF | 2DE + DF | DE + W\[k₃\] |
//! | f_dᵢ | W\[wᵢ\] on the diagonal | | |
//! | a₁, a₂, a₃ | W\[G₁\], W\[G₂\], W\[G₃\] | W\[G₂\], W\[G₃\] | W\[G₃\] |
//!
//! So fifteen signals are filtered (w₁..w₃, A..F, k₁..k₃, G₁..G₃) and Y_f is fifteen numbers
//! ([`CompactRegressor`]); Y_f φ̂ and Y_fᵀε share the repeated entries. The discretisation is
//! [`super::filtered_regressor`]'s: the first-order hold for the signals, written as
//! z_k = v_k + c u_k, v_next = a v_k + (1 − a)(1 − c) u_k (one state per signal, no stored
//! previous input), and the exact zero-order hold for the torque the drive held.
//!
//! # Two kinds of tick
//!
//! Filtering the signals and evaluating the prediction term −κY_fᵀ(Y_fφ̂ − W\[τ\]) each cost a
//! few hundred M4F instructions (the filter more: BENCHMARKS.md), and a servo budget is set by
//! its worst tick. So they alternate: on a *filter tick*
//! (even tick count) the signals take one step of period 2T and Y_f, W\[τ\] of that tick are
//! kept ([`CompactFilter::latest`]); on the *prediction tick* after it the term is evaluated on
//! them with twice the weight (it acts for two periods). W\[τ\] moves every tick (the exact zero-
//! order hold of the torque held over each period). The first-order hold over 2T keeps
//! W\[τ\] − Y_f φ at O((2T)²): at 10 kHz and λ = 2 rad/s far below sensor noise
//! (`tests/composite.rs` checks the filter against `FilteredRegressor` at period 2T, and the
//! identity along the plant).

use super::momentum_regressor::RegressorMatrix;
use crate::error::ConfigError;
use crate::model::params::ParameterVector;
use crate::model::trig::JointTrig;
use crate::scalar::Real;
use nalgebra::Vector3;

/// The number of filtered scalar signals.
pub const SIGNALS: usize = 15;

/// Y_f in its fifteen distinct entries (the table of the module).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CompactRegressor<T> {
    /// Dw₁, Dw₂, Dw₃: the β columns.
    pub inertia: [T; 3],
    /// p₁: (row 1, row 2); row 3 is zero.
    pub coupling1: [T; 2],
    /// p₂: (row 1, rows 2 and 3).
    pub coupling2: [T; 2],
    /// p₃: (rows 1 and 2, row 3).
    pub coupling3: [T; 2],
    /// W\[w₁\], W\[w₂\], W\[w₃\]: the diagonal of the f_d columns.
    pub friction: [T; 3],
    /// W\[G₁\], W\[G₂\], W\[G₃\]: the a columns.
    pub gravity: [T; 3],
}

impl<T: Real> CompactRegressor<T> {
    /// Y_f φ.
    #[inline(always)]
    pub fn times(&self, phi: &ParameterVector<T>) -> Vector3<T> {
        let [d1, d2, d3] = self.inertia;
        let ([p1a, p1b], [p2a, p2b], [p3a, p3b]) = (self.coupling1, self.coupling2, self.coupling3);
        let ([f1, f2, f3], [g1, g2, g3]) = (self.friction, self.gravity);
        let x: [T; 12] = (*phi).into();
        let [b1, b2, b3, q1, q2, q3, fd1, fd2, fd3, a1, a2, a3] = x;
        let g3a3 = g3 * a3;
        // The terms rows 1 and 2 share.
        let shared = b3 * d3 + q3 * p3a + a2 * g2 + g3a3;
        let row1 = shared + b1 * d1 + b2 * d2 + q1 * p1a + q2 * p2a + fd1 * f1 + a1 * g1;
        let row2 = shared + b2 * (d1 + d2) + q1 * p1b + q2 * p2b + fd2 * f2;
        let row3 = b3 * (d1 + d2 + d3) + q2 * p2b + q3 * p3b + fd3 * f3 + g3a3;
        Vector3::new(row1, row2, row3)
    }

    /// Y_fᵀ e.
    #[inline(always)]
    pub fn transpose_times(&self, e: &Vector3<T>) -> ParameterVector<T> {
        let [d1, d2, d3] = self.inertia;
        let ([p1a, p1b], [p2a, p2b], [p3a, p3b]) = (self.coupling1, self.coupling2, self.coupling3);
        let ([f1, f2, f3], [g1, g2, g3]) = (self.friction, self.gravity);
        let (e1, e2, e3) = (e.x, e.y, e.z);
        let e12 = e1 + e2;
        let e23 = e2 + e3;
        let e123 = e12 + e3;
        ParameterVector::from([
            d1 * e1,
            d2 * e1 + (d1 + d2) * e2,
            d3 * e12 + (d1 + d2 + d3) * e3,
            p1a * e1 + p1b * e2,
            p2a * e1 + p2b * e23,
            p3a * e12 + p3b * e3,
            f1 * e1,
            f2 * e2,
            f3 * e3,
            g1 * e1,
            g2 * e12,
            g3 * e123,
        ])
    }

    /// The 3×12 matrix (for logs and tests; the law never forms it).
    pub fn matrix(&self) -> RegressorMatrix<T> {
        let z = T::zero();
        let [d1, d2, d3] = self.inertia;
        let ([p1a, p1b], [p2a, p2b], [p3a, p3b]) = (self.coupling1, self.coupling2, self.coupling3);
        let ([f1, f2, f3], [g1, g2, g3]) = (self.friction, self.gravity);
        RegressorMatrix::from_row_slice(&[
            d1,
            d2,
            d3,
            p1a,
            p2a,
            p3a,
            f1,
            z,
            z,
            g1,
            g2,
            g3, //
            z,
            d1 + d2,
            d3,
            p1b,
            p2b,
            p3a,
            z,
            f2,
            z,
            z,
            g2,
            g3, //
            z,
            z,
            d1 + d2 + d3,
            z,
            p2b,
            p3b,
            z,
            z,
            f3,
            z,
            z,
            g3,
        ])
    }
}

/// The fifteen input signals (w₁..w₃, A..F, k₁..k₃, G₁..G₃) at (θ, θ̇).
#[inline(always)]
pub(crate) fn inputs<T: Real>(trig: &JointTrig<T>, w: &Vector3<T>, g: T) -> [T; SIGNALS] {
    let (w1, w2, w3) = (w.x, w.y, w.z);
    let w12 = w1 + w2;
    let w123 = w12 + w3;
    [
        w1,
        w2,
        w3,
        trig.c2 * w1,
        trig.c2 * w2,
        trig.c23 * w1,
        trig.c23 * (w2 + w3),
        trig.c3 * w12,
        trig.c3 * w3,
        trig.s2 * w1 * w12,
        trig.s23 * w1 * w123,
        trig.s3 * w12 * w123,
        g * trig.c1,
        g * trig.c12,
        g * trig.c123,
    ]
}

/// Y_f and W\[τ\] at one filter tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CompactSample<T> {
    /// Y_f.
    pub regressor: CompactRegressor<T>,
    /// W\[τ\], N·m.
    pub torque: Vector3<T>,
}

impl<T: Real> CompactSample<T> {
    /// Composite adaptation's prediction term on this sample, `weight`·Y_fᵀ(Y_fφ̂ − W\[τ\]):
    /// −κY_fᵀ(Y_fφ̂ − W\[τ\]) for `weight` = −κ, times the periods it stands for.
    #[inline(always)]
    pub fn prediction_term(&self, estimate: &ParameterVector<T>, weight: T) -> ParameterVector<T> {
        let error = (self.regressor.times(estimate) - self.torque) * weight;
        self.regressor.transpose_times(&error)
    }
}

/// W\[τ\] = Y_f φ per tick, in fifteen filtered signals (see the module).
///
/// A tick is [`Self::stage`] (or [`Self::prediction_term`], which stages) then
/// [`Self::commit`]: staging writes the next state to spare buffers, committing makes it
/// current, so a caller whose own update can still fail after staging leaves the filter as it
/// was by not committing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CompactFilter<T> {
    /// g, m/s².
    gravity: T,
    /// λ, rad/s.
    bandwidth: T,
    /// a₂ = e^{−2λT}: the signals' decay per filter tick.
    decay: T,
    /// c₂, the weight of the newer sample of the first-order hold over 2T.
    current: T,
    /// (1 − a₂)(1 − c₂): the weight with which a filter tick's input enters v.
    next: T,
    /// 1 − c₂: v of a filter at rest with a constant input u is (1 − c₂)u.
    rest: T,
    /// λ(1 − c₂): Dx = λ(x − W\[x\]) = λ(1 − c₂)x − λv.
    rate_weight: T,
    /// a = e^{−λT}: W\[τ\]'s decay per tick.
    torque_decay: T,
    /// 1 − a: the zero-order hold's weight.
    held: T,
    /// v of the signals, two buffers; `signal_flip` says which is current.
    signals_even: [T; SIGNALS],
    signals_odd: [T; SIGNALS],
    signal_flip: bool,
    /// W\[τ\] at this tick, two buffers; `torque_flip` says which is current.
    torque_even: Vector3<T>,
    torque_odd: Vector3<T>,
    torque_flip: bool,
    /// Y_f and W\[τ\] of the last filter tick.
    latest: CompactSample<T>,
    samples: u32,
    settle_samples: u32,
}

impl<T: Real> CompactFilter<T> {
    /// W(s) = λ/(s+λ) at `bandwidth` λ (rad/s) for servo ticks of `sample_period` T (s),
    /// 2λT ∈ (0, 20] (the signals are filtered at 2T), for an arm in gravity `gravity` (m/s²).
    pub fn new(gravity: T, bandwidth: T, sample_period: T) -> Result<Self, ConfigError> {
        if !gravity.finite() {
            return Err(ConfigError::NotFinite("geometry.gravity"));
        }
        let tick = super::low_pass::LowPass::new(bandwidth, sample_period)?;
        let f = super::low_pass::LowPass::new(bandwidth, sample_period + sample_period)?;
        let (a, c) = (f.decay(), f.current_weight());
        let settle = libm::ceil(7.0 / (bandwidth.to_f64() * sample_period.to_f64()));
        Ok(Self {
            gravity,
            bandwidth,
            decay: a,
            current: c,
            next: f.held_weight() * (T::one() - c),
            rest: T::one() - c,
            rate_weight: bandwidth * (T::one() - c),
            torque_decay: tick.decay(),
            held: tick.held_weight(),
            settle_samples: if settle < 4.0e9 { settle as u32 } else { u32::MAX },
            ..Self::unprepared()
        })
    }

    /// A filter that does nothing useful until replaced by [`Self::new`]'s (a law holds one
    /// before it knows its sample period).
    pub(crate) fn unprepared() -> Self {
        let zero = T::zero();
        let regressor = CompactRegressor {
            inertia: [zero; 3],
            coupling1: [zero; 2],
            coupling2: [zero; 2],
            coupling3: [zero; 2],
            friction: [zero; 3],
            gravity: [zero; 3],
        };
        Self {
            gravity: zero,
            bandwidth: zero,
            decay: zero,
            current: zero,
            next: zero,
            rest: zero,
            rate_weight: zero,
            torque_decay: zero,
            held: zero,
            signals_even: [zero; SIGNALS],
            signals_odd: [zero; SIGNALS],
            signal_flip: false,
            torque_even: Vector3::zeros(),
            torque_odd: Vector3::zeros(),
            torque_flip: false,
            latest: CompactSample {
                regressor,
                torque: Vector3::zeros(),
            },
            samples: 0,
            settle_samples: u32::MAX,
        }
    }

    /// Whether this tick (the next to be staged) is a filter tick (see the module).
    #[inline(always)]
    pub fn is_filter_tick(&self) -> bool {
        self.samples & 1 == 0
    }

    /// Stages this tick from the sines and cosines of the measured θ, the measured θ̇, and the
    /// torque (N·m, after clipping) the drive holds from now to the next tick. On a filter
    /// tick Y_f and W\[τ\] of this tick become [`Self::latest`]. The first tick starts the filter
    /// at rest (W\[x\] = x, W\[τ\] = τ).
    #[inline(always)]
    pub fn stage(&mut self, trig: &JointTrig<T>, velocity: &Vector3<T>, held_torque: &Vector3<T>) {
        let (read, write) = if self.torque_flip {
            (&mut self.torque_odd, &mut self.torque_even)
        } else {
            (&mut self.torque_even, &mut self.torque_odd)
        };
        if self.samples == 0 {
            *read = *held_torque;
        }
        let torque = *read;
        *write = torque * self.torque_decay + held_torque * self.held;
        if self.is_filter_tick() {
            self.latest = CompactSample {
                regressor: self.stage_signals(trig, velocity),
                torque,
            };
        }
    }

    /// A filter tick's signals: Y_f now, v of the next filter tick to the spare buffer.
    #[inline(always)]
    fn stage_signals(&mut self, trig: &JointTrig<T>, velocity: &Vector3<T>) -> CompactRegressor<T> {
        let (w1, w2, w3) = (velocity.x, velocity.y, velocity.z);
        let w12 = w1 + w2;
        let w123 = w12 + w3;
        let g = self.gravity;
        let (read, write) = if self.signal_flip {
            (&mut self.signals_odd, &mut self.signals_even)
        } else {
            (&mut self.signals_even, &mut self.signals_odd)
        };
        if self.samples == 0 {
            *read = inputs(trig, velocity, g).map(|x| self.rest * x);
        }
        let (a, c, d, lam, rw) = (
            self.decay,
            self.current,
            self.next,
            self.bandwidth,
            self.rate_weight,
        );
        // Signal by signal, so that few values are live at once: the next filter tick's
        // v = a v + (1 − a)(1 − c) u, and this tick's W[x] = v + c x or Dx = λ(x − W[x]) =
        // λ(1 − c)x − λv.
        let [vw1, vw2, vw3, va, vb, vc, vd, ve, vf, vk1, vk2, vk3, vg1, vg2, vg3] = &*read;
        let [nw1, nw2, nw3, na, nb, nc, nd, ne, nf, nk1, nk2, nk3, ng1, ng2, ng3] = write;
        let signal = |v: &T, next: &mut T, u: T| {
            *next = a * *v + d * u;
            *v
        };
        let filtered = |v: T, u: T| v + c * u;
        let rate = |v: T, u: T| rw * u - lam * v;
        let zw1 = filtered(signal(vw1, nw1, w1), w1);
        let zw2 = filtered(signal(vw2, nw2, w2), w2);
        let zw3 = filtered(signal(vw3, nw3, w3), w3);
        let inertia = [lam * (w1 - zw1), lam * (w2 - zw2), lam * (w3 - zw3)];
        let (ua, ub) = (trig.c2 * w1, trig.c2 * w2);
        let (da, db) = (rate(signal(va, na, ua), ua), rate(signal(vb, nb, ub), ub));
        let uk1 = trig.s2 * w1 * w12;
        let coupling1 = [da + da + db, da + filtered(signal(vk1, nk1, uk1), uk1)];
        let (uc, ud) = (trig.c23 * w1, trig.c23 * (w2 + w3));
        let (dc, dd) = (rate(signal(vc, nc, uc), uc), rate(signal(vd, nd, ud), ud));
        let uk2 = trig.s23 * w1 * w123;
        let coupling2 = [dc + dc + dd, dc + filtered(signal(vk2, nk2, uk2), uk2)];
        let (ue, uf) = (trig.c3 * w12, trig.c3 * w3);
        let (de, df) = (rate(signal(ve, ne, ue), ue), rate(signal(vf, nf, uf), uf));
        let uk3 = trig.s3 * w12 * w123;
        let coupling3 = [de + de + df, de + filtered(signal(vk3, nk3, uk3), uk3)];
        let (ug1, ug2, ug3) = (g * trig.c1, g * trig.c12, g * trig.c123);
        let gravity = [
            filtered(signal(vg1, ng1, ug1), ug1),
            filtered(signal(vg2, ng2, ug2), ug2),
            filtered(signal(vg3, ng3, ug3), ug3),
        ];
        CompactRegressor {
            inertia,
            coupling1,
            coupling2,
            coupling3,
            friction: [zw1, zw2, zw3],
            gravity,
        }
    }

    /// Makes the staged state current: the tick is done.
    #[inline(always)]
    pub fn commit(&mut self) {
        self.signal_flip ^= self.is_filter_tick();
        self.torque_flip = !self.torque_flip;
        self.samples = self.samples.saturating_add(1);
    }

    /// Stages this tick ([`Self::stage`]) and returns composite adaptation's prediction term:
    /// on a prediction tick of a settled filter −2κ Y_fᵀ(Y_f φ̂ − W\[τ\]) on [`Self::latest`]
    /// (`weight` = −κ; twice, for the two periods it stands for), zero otherwise. Not inlined:
    /// in a call of its own the filter does not compete for registers with the rest of the
    /// controller step (measured: fewer instructions per step than inlined).
    #[inline(never)]
    pub fn prediction_term(
        &mut self,
        trig: &JointTrig<T>,
        velocity: &Vector3<T>,
        held_torque: &Vector3<T>,
        estimate: &ParameterVector<T>,
        weight: T,
    ) -> ParameterVector<T> {
        let filter_tick = self.is_filter_tick();
        self.stage(trig, velocity, held_torque);
        if filter_tick || !self.settled() {
            return ParameterVector::zeros();
        }
        self.latest.prediction_term(estimate, weight + weight)
    }

    /// Y_f and W\[τ\] of the last staged filter tick.
    pub fn latest(&self) -> &CompactSample<T> {
        &self.latest
    }

    /// W\[τ\] now (at the tick about to be staged), N·m.
    pub fn filtered_torque(&self) -> &Vector3<T> {
        if self.torque_flip {
            &self.torque_odd
        } else {
            &self.torque_even
        }
    }

    /// True once seven filter time constants have passed since the first tick.
    #[inline(always)]
    pub fn settled(&self) -> bool {
        self.samples >= self.settle_samples
    }

    /// Ticks since the start (saturating).
    pub fn samples(&self) -> u32 {
        self.samples
    }

    /// λ, rad/s.
    pub fn bandwidth(&self) -> T {
        self.bandwidth
    }

    /// Forgets everything: the next tick starts the filter again.
    pub fn reset(&mut self) {
        self.samples = 0;
        self.signal_flip = false;
        self.torque_flip = false;
    }
}
