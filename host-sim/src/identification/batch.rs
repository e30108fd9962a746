//! Batch identification from a log: W\[τ\] = Y_f φ stacked over every row, solved by weighted
//! least squares with Huber weights (iteratively reweighted), with standard deviations that
//! allow for the filter's correlation of neighbouring rows.
//!
//! - **Rows.** `controller_core::identification::FilteredRegressor` runs over the log exactly
//!   as the firmware would, with `TorqueInput::Sampled` (a log is slower than the servo tick:
//!   τ is taken as linear between rows). The first seven time constants are dropped.
//! - **Weights.** Joint i's equations get 1/σᵢ², σᵢ the robust scale (1.4826 × median
//!   absolute residual) of its residuals; Huber's ψ with k = 1.345 then down-weights rows
//!   whose standardised residual exceeds k (a glitch in the log cannot pull φ̂).
//! - **Solve.** Normal equations with the columns scaled to unit norm, through a symmetric
//!   eigen-decomposition; directions below the rank tolerance are left at zero and the
//!   parameters in them reported as not identifiable.
//! - **Standard deviations.** Filtered residuals are correlated over ~1/λ, so the textbook
//!   σ²(AᵀWA)⁻¹ is too optimistic. The covariance is the sandwich H⁻¹SH⁻¹ with H = AᵀWA and S
//!   from sums of the score Σ YᵀWr over consecutive blocks of `block_seconds` (batch means),
//!   which is consistent for any correlation shorter than a block.

use super::log::Log;
use controller_core::identification::conditioning::{Conditioning, InformationMatrix};
use controller_core::identification::filtered_regressor::{FilteredRegressor, TorqueInput};
use controller_core::identification::momentum_regressor::RegressorMatrix;
use controller_core::{ArmGeometry, ParameterVector, PARAMETER_COUNT};
use nalgebra::{SMatrix, SymmetricEigen, Vector3};

type Square = SMatrix<f64, PARAMETER_COUNT, PARAMETER_COUNT>;

/// One settled log row: (t, Y_f, W\[τ\]).
pub type FilteredRow = (f64, RegressorMatrix<f64>, Vector3<f64>);

/// Settings of [`identify`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatchOptions {
    /// Link lengths and g (known).
    pub geometry: ArmGeometry<f64>,
    /// λ of W(s) = λ/(s+λ), rad/s.
    pub filter_bandwidth: f64,
    /// Half-width, s, of a centred moving average of the measured θ̇ before filtering (0:
    /// none). Offline only: the window needs rows from the future.
    pub velocity_window: f64,
    /// Huber's k (in robust standard deviations).
    pub huber_k: f64,
    /// Reweighting iterations at most.
    pub max_iterations: usize,
    /// Block length of the covariance estimate, s.
    pub block_seconds: f64,
    /// Singular values of the column-scaled regressor below this × the largest count as zero.
    pub rank_tolerance: f64,
}

impl Default for BatchOptions {
    fn default() -> Self {
        Self {
            geometry: ArmGeometry::paper(),
            filter_bandwidth: 2.0,
            velocity_window: 0.01,
            huber_k: 1.345,
            max_iterations: 30,
            block_seconds: 2.0,
            rank_tolerance: 1e-6,
        }
    }
}

/// The result of [`identify`].
#[derive(Debug, Clone, PartialEq)]
pub struct BatchResult {
    /// φ̂ in the order of φ.
    pub estimate: [f64; PARAMETER_COUNT],
    /// Standard deviation of each φ̂ᵢ (∞ where not identifiable).
    pub std: [f64; PARAMETER_COUNT],
    /// Whether each φᵢ is identifiable from this log.
    pub identifiable: [bool; PARAMETER_COUNT],
    /// Conditioning of the weighted stacked regressor.
    pub conditioning: Conditioning<f64>,
    /// Robust scale of each joint's equation error, N·m.
    pub joint_error_scale: [f64; 3],
    /// RMS residual per joint, N·m.
    pub residual_rms: [f64; 3],
    /// Stacked equations used (3 per row).
    pub equations: usize,
    /// Equations Huber down-weighted in the last iteration.
    pub downweighted: usize,
    /// Reweighting iterations done.
    pub iterations: usize,
}

/// θ̇ averaged over rows i − h ..= i + h (the window shrinks symmetrically at the ends, so
/// the average stays centred: zero phase, an O(h²T²θ⃛) bias, noise variance / (2h + 1)).
pub fn smoothed_velocity(dtheta: &[[f64; 3]], half_width: usize) -> Vec<[f64; 3]> {
    let n = dtheta.len();
    (0..n)
        .map(|i| {
            let h = half_width.min(i).min(n - 1 - i);
            let mut s = [0.0; 3];
            for row in &dtheta[i - h..=i + h] {
                for j in 0..3 {
                    s[j] += row[j];
                }
            }
            s.map(|x| x / (2 * h + 1) as f64)
        })
        .collect()
}

/// (Y_f, W\[τ\]) for every row of `log` once the filter has settled.
pub fn filtered_rows(
    log: &Log,
    geometry: &ArmGeometry<f64>,
    bandwidth: f64,
) -> Result<Vec<FilteredRow>, String> {
    filtered_rows_smoothed(log, geometry, bandwidth, 0)
}

/// [`filtered_rows`] with θ̇ smoothed over ±`smoothing` rows first ([`smoothed_velocity`]).
pub fn filtered_rows_smoothed(
    log: &Log,
    geometry: &ArmGeometry<f64>,
    bandwidth: f64,
    smoothing: usize,
) -> Result<Vec<FilteredRow>, String> {
    let mut f = FilteredRegressor::new(*geometry, bandwidth, log.period, TorqueInput::Sampled)
        .map_err(|e| format!("filter: {e}"))?;
    let dtheta = smoothed_velocity(&log.dtheta, smoothing);
    let mut rows = Vec::with_capacity(log.t.len());
    for (((t, theta), rate), tau) in log.t.iter().zip(&log.theta).zip(&dtheta).zip(&log.tau) {
        f.update(
            &Vector3::from(*theta),
            &Vector3::from(*rate),
            &Vector3::from(*tau),
        )
        .map_err(|e| format!("row at t = {t} s: {e}"))?;
        if f.settled() {
            rows.push((*t, *f.regressor(), *f.filtered_torque()));
        }
    }
    if rows.len() < PARAMETER_COUNT {
        return Err(format!(
            "the log is too short for the filter to settle: {} rows, {} needed before the first usable one",
            log.t.len(),
            log.t.len() - rows.len()
        ));
    }
    Ok(rows)
}

/// The median of `v` (which it reorders).
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Solves H x = b on the well-determined subspace of H (columns scaled to unit diagonal):
/// returns x, the pseudo-inverse of H and which parameters lie in the null space.
fn solve(
    h: &Square,
    b: &ParameterVector<f64>,
    tolerance: f64,
) -> Result<(ParameterVector<f64>, Square, [bool; PARAMETER_COUNT]), String> {
    let d = h.diagonal().map(|x| if x > 0.0 { 1.0 / x.sqrt() } else { 0.0 });
    let dm = Square::from_diagonal(&d);
    let scaled = dm * h * dm;
    let eig = SymmetricEigen::try_new(scaled, 1e-15, 10_000).ok_or("eigen-decomposition did not converge")?;
    let largest = eig.eigenvalues.amax();
    let mut inverse = Square::zeros();
    let mut null = [false; PARAMETER_COUNT];
    for (l, v) in eig.eigenvalues.iter().zip(eig.eigenvectors.column_iter()) {
        // Singular values of the scaled regressor are √l: compare those with the tolerance.
        if *l > (tolerance * tolerance) * largest && *l > 0.0 {
            inverse += v * v.transpose() / *l;
        } else {
            for (flag, c) in null.iter_mut().zip(v.iter()) {
                *flag |= c.abs() > 0.1;
            }
        }
    }
    let inverse = dm * inverse * dm;
    Ok((inverse * b, inverse, null.map(|n| !n)))
}

/// Weighted, Huber-robust least squares on the filtered rows of `log` (see the module).
pub fn identify(log: &Log, options: &BatchOptions) -> Result<BatchResult, String> {
    let half_width = (options.velocity_window / log.period).round() as usize;
    let rows = filtered_rows_smoothed(log, &options.geometry, options.filter_bandwidth, half_width)?;
    let n = rows.len();
    // Per equation: Huber weight times the joint's 1/σ².
    let mut huber = vec![[1.0f64; 3]; n];
    let mut scale = [1.0f64; 3];
    let mut estimate = ParameterVector::zeros();
    let mut identifiable = [true; PARAMETER_COUNT];
    let mut iterations = 0;
    let mut downweighted = 0;
    for iteration in 0..options.max_iterations.max(1) {
        iterations = iteration + 1;
        let mut h = Square::zeros();
        let mut b = ParameterVector::zeros();
        for ((_, y, w), hw) in rows.iter().zip(&huber) {
            let weights = Vector3::new(
                hw[0] / (scale[0] * scale[0]),
                hw[1] / (scale[1] * scale[1]),
                hw[2] / (scale[2] * scale[2]),
            );
            let wy = SMatrix::<f64, 3, 3>::from_diagonal(&weights) * y;
            h += y.tr_mul(&wy);
            b += wy.tr_mul(w);
        }
        let (x, _, ok) = solve(&h, &b, options.rank_tolerance)?;
        let change = (x - estimate).norm() / x.norm().max(1e-300);
        estimate = x;
        identifiable = ok;
        // New scales and Huber weights from the residuals.
        let residuals: Vec<Vector3<f64>> = rows.iter().map(|(_, y, w)| w - y * estimate).collect();
        for (j, s) in scale.iter_mut().enumerate() {
            let mut abs: Vec<f64> = residuals.iter().map(|r| r[j].abs()).collect();
            *s = (1.4826 * median(&mut abs)).max(1e-12);
        }
        downweighted = 0;
        for (hw, r) in huber.iter_mut().zip(&residuals) {
            for j in 0..3 {
                let u = (r[j] / scale[j]).abs();
                hw[j] = if u <= options.huber_k {
                    1.0
                } else {
                    options.huber_k / u
                };
                downweighted += usize::from(u > options.huber_k);
            }
        }
        if iteration > 0 && change < 1e-10 {
            break;
        }
    }
    // Sandwich covariance with block sums of the score gⱼ = Yⱼᵀ Wⱼ rⱼ.
    let block = ((options.block_seconds / log.period).round() as usize).clamp(1, n);
    let mut s = Square::zeros();
    let mut info = InformationMatrix::default();
    let mut sum_sq = [0.0f64; 3];
    let mut score = ParameterVector::zeros();
    let mut h = Square::zeros();
    for (k, ((_, y, w), hw)) in rows.iter().zip(&huber).enumerate() {
        let weights = Vector3::new(
            hw[0] / (scale[0] * scale[0]),
            hw[1] / (scale[1] * scale[1]),
            hw[2] / (scale[2] * scale[2]),
        );
        let r = w - y * estimate;
        for j in 0..3 {
            sum_sq[j] += r[j] * r[j];
        }
        score += y.tr_mul(&r.component_mul(&weights));
        h += y.tr_mul(&(SMatrix::<f64, 3, 3>::from_diagonal(&weights) * y));
        info.add_weighted(y, &weights);
        if (k + 1) % block == 0 || k + 1 == n {
            s += score * score.transpose();
            score = ParameterVector::zeros();
        }
    }
    let (_, hinv, _) = solve(&h, &ParameterVector::zeros(), options.rank_tolerance)?;
    let covariance = hinv * s * hinv;
    let conditioning = info
        .analyse(options.rank_tolerance, 10_000)
        .ok_or("eigen-decomposition of the information matrix did not converge")?;
    let mut std = [f64::INFINITY; PARAMETER_COUNT];
    for (i, sd) in std.iter_mut().enumerate() {
        if identifiable[i] {
            *sd = covariance[(i, i)].max(0.0).sqrt();
        }
    }
    Ok(BatchResult {
        estimate: estimate.into(),
        std,
        identifiable,
        conditioning,
        joint_error_scale: scale,
        residual_rms: sum_sq.map(|x| (x / n as f64).sqrt()),
        equations: 3 * n,
        downweighted,
        iterations,
    })
}

/// Filtered torque prediction of φ on a log: per joint the RMS of W\[τ\] − Y_f φ and of W\[τ\].
pub fn prediction_error(
    log: &Log,
    geometry: &ArmGeometry<f64>,
    bandwidth: f64,
    phi: &[f64; PARAMETER_COUNT],
) -> Result<([f64; 3], [f64; 3]), String> {
    let rows = filtered_rows(log, geometry, bandwidth)?;
    let phi = ParameterVector::from(*phi);
    let (mut err, mut pow) = ([0.0f64; 3], [0.0f64; 3]);
    for (_, y, w) in &rows {
        let e = w - y * phi;
        for j in 0..3 {
            err[j] += e[j] * e[j];
            pow[j] += w[j] * w[j];
        }
    }
    let n = rows.len() as f64;
    Ok((err.map(|x| (x / n).sqrt()), pow.map(|x| (x / n).sqrt())))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identification::log;
    use crate::scenario::{load, Scenario};
    use controller_core::DynamicParameters;

    /// Runs `s`, writes its CSV to a scratch folder and reads it back as a log.
    fn run_log(s: &Scenario, tag: &str) -> Log {
        let dir = std::env::temp_dir().join(format!("host-sim-batch-{tag}-{}", std::process::id()));
        crate::runner::run_and_write(s, &dir, false).unwrap_or_else(|e| panic!("{e}"));
        let log = log::read(&dir.join(format!("{}.csv", s.name))).unwrap_or_else(|e| panic!("{e}"));
        let _ = std::fs::remove_dir_all(&dir);
        log
    }

    fn excite(duration: f64, seed: u64) -> Scenario {
        let mut s = load("excite").unwrap_or_else(|e| panic!("{e}"));
        s.duration = duration;
        if let Some(n) = &mut s.noise {
            n.seed = seed;
        }
        s
    }

    fn relative_errors(r: &BatchResult) -> Vec<f64> {
        let truth = DynamicParameters::<f64>::paper().to_vector();
        (0..12).map(|i| (r.estimate[i] - truth[i]) / truth[i]).collect()
    }

    #[test]
    fn sixty_noisy_seconds_give_every_parameter_within_two_percent() {
        let log = run_log(&excite(60.0, 3), "sixty");
        assert_eq!(log.state, log::StateColumns::Measured);
        let r = identify(&log, &BatchOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        let errors = relative_errors(&r);
        println!(
            "60 s, HIL noise (seed 3): worst error {:.2} %, cond {:.1}",
            100.0 * errors.iter().fold(0.0f64, |a, e| a.max(e.abs())),
            r.conditioning.condition_number
        );
        assert!(errors.iter().all(|e| e.abs() < 0.02), "{errors:?}");
        assert_eq!(r.conditioning.rank, 12);
        assert!(r.identifiable.iter().all(|x| *x));
    }

    #[test]
    fn huber_weights_keep_a_burst_of_bad_log_rows_from_moving_the_estimate() {
        let mut s = excite(20.0, 1);
        s.noise = None;
        let mut log = run_log(&s, "huber");
        // 50 ms of torque rows 20 N·m off on joint 2 (a logging glitch).
        for k in 8000..8050 {
            log.tau[k][1] += 20.0;
        }
        let worst = |r: &BatchResult| relative_errors(r).iter().fold(0.0f64, |a, e| a.max(e.abs()));
        let robust = identify(&log, &BatchOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        let plain = identify(
            &log,
            &BatchOptions {
                huber_k: f64::INFINITY,
                ..BatchOptions::default()
            },
        )
        .unwrap_or_else(|e| panic!("{e}"));
        println!(
            "bad rows: worst error {:.3} % with Huber, {:.3} % without",
            100.0 * worst(&robust),
            100.0 * worst(&plain)
        );
        assert!(worst(&robust) < 2e-3, "{}", worst(&robust));
        assert!(worst(&plain) > 5.0 * worst(&robust));
    }

    #[test]
    fn standard_deviations_describe_the_spread_over_noise_seeds() {
        let truth = DynamicParameters::<f64>::paper().to_vector();
        let mut z = Vec::new();
        for seed in 1..=4 {
            let r = identify(
                &run_log(&excite(60.0, 10 + seed), "spread"),
                &BatchOptions::default(),
            )
            .unwrap_or_else(|e| panic!("{e}"));
            z.extend((0..12).map(|i| (r.estimate[i] - truth[i]) / r.std[i]));
        }
        let rms = (z.iter().map(|x| x * x).sum::<f64>() / z.len() as f64).sqrt();
        println!("RMS of (φ̂ − φ)/σ over 4 seeds × 12 parameters (60 s each): {rms:.2}");
        // 1 if σ were exact and φ̂ unbiased; the velocity noise's bias on the inertial lumps
        // (about one σ, see IDENTIFICATION.md) adds to it. 20 s runs (8 blocks for 12
        // parameters) give 1.8: too few blocks for the covariance.
        assert!((0.5..2.0).contains(&rms), "{rms}: {z:?}");
    }

    #[test]
    fn a_horizontal_arm_reports_the_gravity_lumps_as_not_identifiable() {
        let mut s = excite(15.0, 1);
        s.plant.g = 0.0;
        let log = run_log(&s, "horizontal");
        let mut geometry = ArmGeometry::paper();
        geometry.gravity = 0.0;
        let r = identify(
            &log,
            &BatchOptions {
                geometry,
                ..BatchOptions::default()
            },
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.conditioning.rank, 9);
        assert_eq!(
            r.identifiable,
            [true, true, true, true, true, true, true, true, true, false, false, false]
        );
        assert!(r.std[9..].iter().all(|s| s.is_infinite()));
        let errors = relative_errors(&r);
        assert!(errors[..9].iter().all(|e| e.abs() < 0.02), "{errors:?}");
    }
}
