//! How well a motion determines φ: numerical rank and condition number of the stacked
//! regressor A = [Y_f(t₁); Y_f(t₂); …], from the 12×12 information matrix AᵀA accumulated
//! sample by sample (fixed memory, whatever the length of the motion).
//!
//! The singular values of A are the square roots of the eigenvalues of AᵀA, found by
//! nalgebra's symmetric eigen-decomposition with an iteration cap (bounded work; `None` if
//! it did not converge). Squaring doubles the exponent of the condition number, so in `f32`
//! this is reliable up to cond(A) ≈ 10³; use `f64` for analysis.
//!
//! Two numbers, because the raw condition number depends on the units of φ (kg·m² next to
//! N·m·s/rad): `condition_number` of A itself — the figure an excitation design minimises —
//! and `scaled_condition_number` of A with every column scaled to unit norm, which reflects
//! only how close columns are to being combinations of each other. The rank is counted on
//! the scaled matrix; a column that is identically zero (a_i when g = 0, f_di when joint i
//! never moves) is rank-deficient.

use super::momentum_regressor::RegressorMatrix;
use crate::model::params::{ParameterVector, PARAMETER_COUNT};
use crate::scalar::{all_finite, Real};
use nalgebra::{SMatrix, SymmetricEigen, Vector3};

/// Σ Yᵀ diag(w) Y over the samples added so far.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InformationMatrix<T: Real> {
    sum: SMatrix<T, PARAMETER_COUNT, PARAMETER_COUNT>,
    samples: u32,
}

/// The conditioning of a stacked regressor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Conditioning<T: Real> {
    /// σ₁ ≥ … ≥ σ₁₂ of the stacked regressor A.
    pub singular_values: [T; PARAMETER_COUNT],
    /// σ₁/σ₁₂ of A (∞ if σ₁₂ = 0).
    pub condition_number: T,
    /// σ₁/σ₁₂ of A with unit-norm columns (∞ if a column is zero).
    pub scaled_condition_number: T,
    /// Singular values of the column-scaled A above `relative_tolerance` × the largest.
    pub rank: usize,
    /// The unit direction of φ the motion determines worst (right singular vector of the
    /// smallest singular value of the column-scaled A, mapped back to φ's units).
    pub weakest_direction: ParameterVector<T>,
}

impl<T: Real> Default for InformationMatrix<T> {
    fn default() -> Self {
        Self {
            sum: SMatrix::zeros(),
            samples: 0,
        }
    }
}

impl<T: Real> InformationMatrix<T> {
    /// Adds one sample's rows Yᵀ Y. Non-finite rows are skipped (returns false).
    pub fn add(&mut self, regressor: &RegressorMatrix<T>) -> bool {
        self.add_weighted(regressor, &Vector3::repeat(T::one()))
    }

    /// Adds Yᵀ diag(w) Y (w: the weight of each joint's row, e.g. 1/σᵢ²).
    pub fn add_weighted(&mut self, regressor: &RegressorMatrix<T>, weights: &Vector3<T>) -> bool {
        if !all_finite(regressor.iter().chain(weights.iter()).copied()) {
            return false;
        }
        let weighted = SMatrix::<T, 3, 3>::from_diagonal(weights) * regressor;
        self.sum += regressor.tr_mul(&weighted);
        self.samples = self.samples.saturating_add(1);
        true
    }

    /// AᵀA (symmetric, 12×12).
    pub fn matrix(&self) -> &SMatrix<T, PARAMETER_COUNT, PARAMETER_COUNT> {
        &self.sum
    }

    /// Samples added.
    pub fn samples(&self) -> u32 {
        self.samples
    }

    /// Singular values, condition numbers, rank and weakest direction; `None` if the
    /// eigen-decomposition did not converge within `max_iterations`.
    pub fn analyse(&self, relative_tolerance: T, max_iterations: usize) -> Option<Conditioning<T>> {
        let eps = T::default_epsilon();
        let raw = SymmetricEigen::try_new(self.sum, eps, max_iterations)?;
        let singular = |e: &SymmetricEigen<T, nalgebra::Const<PARAMETER_COUNT>>| {
            let mut s = [T::zero(); PARAMETER_COUNT];
            for (out, l) in s.iter_mut().zip(e.eigenvalues.iter()) {
                *out = if *l > T::zero() { l.sqrt() } else { T::zero() };
            }
            s.sort_unstable_by(|a, b| b.partial_cmp(a).unwrap_or(core::cmp::Ordering::Equal));
            s
        };
        let singular_values = singular(&raw);
        let ratio = |s: &[T; PARAMETER_COUNT]| {
            let (first, last) = (s.first().copied(), s.last().copied());
            match (first, last) {
                (Some(a), Some(b)) if b > T::zero() => a / b,
                _ => T::one() / T::zero(),
            }
        };
        // Column scaling D = diag(AᵀA)^(−1/2); zero columns stay zero.
        let scale = self.sum.diagonal().map(|d| {
            if d > T::zero() {
                T::one() / d.sqrt()
            } else {
                T::zero()
            }
        });
        let d = SMatrix::<T, PARAMETER_COUNT, PARAMETER_COUNT>::from_diagonal(&scale);
        let scaled_matrix = d * self.sum * d;
        let scaled = SymmetricEigen::try_new(scaled_matrix, eps, max_iterations)?;
        let scaled_values = singular(&scaled);
        let largest = scaled_values.first().copied().unwrap_or(T::zero());
        let rank = scaled_values
            .iter()
            .filter(|s| **s > relative_tolerance * largest)
            .count();
        // The eigenvector of the smallest eigenvalue, back in φ's units (D v), normalised; a
        // zero column is its own weakest direction.
        let back = d + SMatrix::<T, PARAMETER_COUNT, PARAMETER_COUNT>::from_diagonal(&scale.map(|x| {
            if x > T::zero() {
                T::zero()
            } else {
                T::one()
            }
        }));
        let mut weakest = ParameterVector::zeros();
        let mut smallest = T::one() / T::zero();
        for (l, v) in scaled.eigenvalues.iter().zip(scaled.eigenvectors.column_iter()) {
            if *l < smallest {
                smallest = *l;
                weakest = back * v;
            }
        }
        let norm = weakest.norm();
        if norm > T::zero() {
            weakest /= norm;
        }
        Some(Conditioning {
            singular_values,
            condition_number: ratio(&singular_values),
            scaled_condition_number: ratio(&scaled_values),
            rank,
            weakest_direction: weakest,
        })
    }
}
