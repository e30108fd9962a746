//! Monte-Carlo robustness sweep: parameter errors, initial states, measurement noise and
//! encoder quantisation drawn from stated distributions, runs in parallel.

use crate::output::Metrics;
use crate::plant::min_inertia_eigenvalue;
use crate::scenario::{NoiseSpec, Scenario, SimulationSpec};
use crate::sim::{run, Outcome, RunOptions};
use crate::supervision::{SupervisorModel, SupervisorSpec};
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;

/// The distributions a sweep draws from (all independent).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct SweepSpec {
    /// Number of runs.
    pub runs: usize,
    /// Seed of run 0 (run i uses seed + i).
    pub seed: u64,
    /// Each true lumped parameter (β, p, f_d, a) is the nominal one times 1 + U(−d, d);
    /// draws whose M(θ) is not positive definite everywhere are redrawn.
    pub parameter_spread: f64,
    /// θᵢ(0) = nominal + U(−d, d), rad.
    pub initial_angle_spread: f64,
    /// θ̇ᵢ(0) = U(−d, d), rad/s.
    pub initial_velocity_spread: f64,
    /// White Gaussian noise on measured θ, standard deviation in rad (before quantisation).
    pub theta_std: f64,
    /// White Gaussian noise on measured θ̇, standard deviation in rad/s.
    pub dtheta_std: f64,
    /// Encoder resolution, bits per turn.
    pub encoder_bits: u32,
    /// Servo rate of the sampled-data runs, Hz.
    pub rate_hz: f64,
    /// Simulated time per run, s.
    pub duration: f64,
    /// Run the supervisor (`[supervisor] enabled = true`, reactions on) handed the base
    /// scenario's nominal φ, and count its events (all are false alarms: no fault is injected).
    pub supervisor: bool,
}

impl Default for SweepSpec {
    fn default() -> Self {
        Self {
            runs: 100,
            seed: 1,
            parameter_spread: 0.2,
            initial_angle_spread: 0.05,
            initial_velocity_spread: 0.1,
            theta_std: 1e-4,
            dtheta_std: 1e-2,
            encoder_bits: 14,
            rate_hz: 10_000.0,
            duration: 50.0,
            supervisor: false,
        }
    }
}

/// One run of the sweep.
#[derive(Debug, Clone, Serialize)]
pub struct SweepRun {
    /// Run index.
    pub index: usize,
    /// True φ drawn for this run.
    pub true_phi: [f64; 12],
    /// θ(0).
    pub theta0: [f64; 3],
    /// θ̇(0).
    pub dtheta0: [f64; 3],
    /// The run's metrics.
    pub metrics: Metrics,
}

/// Draws run `index`'s scenario from `base` and `spec`.
pub fn draw(base: &Scenario, spec: &SweepSpec, index: usize) -> Result<Scenario, String> {
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(spec.seed.wrapping_add(index as u64));
    let (_, nominal) = base.plant.resolve()?;
    let mut s = base.clone();
    s.name = format!("{}-sweep{index}", base.name);
    s.duration = spec.duration;
    s.simulation = SimulationSpec::Sampled {
        max_substep: 1e-4,
        delay_samples: 0,
    };
    s.controller.config.sample_period = 1.0 / spec.rate_hz;
    let d = spec.parameter_spread;
    let factor = |rng: &mut rand::rngs::Xoshiro256PlusPlus| {
        if d > 0.0 {
            1.0 + rng.random_range(-d..d)
        } else {
            1.0
        }
    };
    let mut drawn = None;
    for _ in 0..100 {
        let mut p = nominal;
        for v in p
            .beta
            .iter_mut()
            .chain(&mut p.p)
            .chain(&mut p.friction)
            .chain(&mut p.gravity_moment)
        {
            *v *= factor(&mut rng);
        }
        if min_inertia_eigenvalue(&p).is_some_and(|l| l > 0.0) {
            drawn = Some(p);
            break;
        }
    }
    let p = drawn.ok_or("no physically valid parameter draw in 100 tries: reduce the spread")?;
    if spec.supervisor {
        let sup = s.supervisor.get_or_insert_with(SupervisorSpec::default);
        sup.enabled = true;
    }
    if let Some(sup) = s.supervisor.as_mut().filter(|s| s.enabled) {
        // The supervisor knows the nominal arm, not the drawn one.
        if sup.model == SupervisorModel::Identified && sup.parameters.is_none() {
            sup.parameters = Some(nominal.to_vector().into());
        }
    }
    s.plant.m = None;
    s.plant.lc = None;
    s.plant.inertia = None;
    s.plant.beta = Some(p.beta);
    s.plant.p = Some(p.p);
    s.plant.fd = Some(p.friction);
    s.plant.a = Some(p.gravity_moment);
    let uniform = |rng: &mut rand::rngs::Xoshiro256PlusPlus, w: f64| {
        if w > 0.0 {
            rng.random_range(-w..w)
        } else {
            0.0
        }
    };
    for (i, th) in s.initial.theta.iter_mut().enumerate() {
        *th += uniform(&mut rng, spec.initial_angle_spread);
        s.initial.dtheta[i] = uniform(&mut rng, spec.initial_velocity_spread);
    }
    s.noise = Some(NoiseSpec {
        theta_std: spec.theta_std,
        dtheta_std: spec.dtheta_std,
        encoder_bits: Some(spec.encoder_bits),
        seed: spec
            .seed
            .wrapping_add(index as u64)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15),
    });
    Ok(s)
}

/// Runs the sweep in parallel; `progress` is called once per finished run.
pub fn sweep(
    base: &Scenario,
    spec: &SweepSpec,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<SweepRun>, String> {
    let mut runs: Vec<SweepRun> = (0..spec.runs)
        .into_par_iter()
        .map(|i| {
            let s = draw(base, spec, i)?;
            let r = run(&s, RunOptions::default())?;
            let built = s.build().map_err(|(f, m)| format!("{f}: {m}"))?;
            let out = SweepRun {
                index: i,
                true_phi: built.plant.params.to_vector().into(),
                theta0: s.initial.theta,
                dtheta0: s.initial.dtheta,
                metrics: Metrics::from_run(&s.name, &r),
            };
            progress();
            Ok(out)
        })
        .collect::<Result<_, String>>()?;
    runs.sort_by_key(|r| r.index);
    Ok(runs)
}

/// Median, 95th percentile and maximum of a sample (NaN for an empty one).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Spread {
    /// 50th percentile.
    pub median: f64,
    /// 95th percentile (nearest rank).
    pub p95: f64,
    /// Largest value.
    pub max: f64,
}

impl Spread {
    /// Of `values` (non-finite values count as +∞).
    pub fn of(values: &[f64]) -> Self {
        let mut v: Vec<f64> = values
            .iter()
            .map(|x| if x.is_finite() { *x } else { f64::INFINITY })
            .collect();
        v.sort_by(f64::total_cmp);
        let rank = |q: f64| {
            if v.is_empty() {
                f64::NAN
            } else {
                let i = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
                v[i]
            }
        };
        Self {
            median: rank(0.5),
            p95: rank(0.95),
            max: v.last().copied().unwrap_or(f64::NAN),
        }
    }
}

/// The sweep's summary.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// What was drawn.
    pub spec: SweepSpec,
    /// Runs that stopped early.
    pub failed: usize,
    /// ‖e(end)‖, m.
    pub e_final_m: Spread,
    /// max ‖e‖ over [10 s, end], m (a run that ended before 10 s counts as +∞).
    pub max_e_after_10s_m: Spread,
    /// |y_s(end)|, rad.
    pub ys_final: Spread,
    /// max |y_s| over [10 s, end], rad (a run that ended before 10 s counts as +∞).
    pub max_ys_after_10s: Spread,
    /// max over joints of peak |τᵢ|, N·m.
    pub peak_tau_nm: Spread,
    /// The supervisor's events over every run (None: it did not run).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub supervisor: Option<SweepSupervision>,
}

/// What the supervisor reported over a sweep.
#[derive(Debug, Clone, Serialize)]
pub struct SweepSupervision {
    /// Runs the supervisor ran in.
    pub runs: usize,
    /// Runs with at least one event.
    pub runs_with_events: usize,
    /// Events before any fault started (no fault is injected: every event).
    pub false_alarms: usize,
    /// Events by kind.
    pub events_by_kind: BTreeMap<String, usize>,
    /// The first event's time of each run that had one, s.
    pub first_event_times: Vec<f64>,
    /// The largest |change| / threshold per joint while armed, over every run (1 fires).
    pub quiet_peak_ratio: [f64; 3],
}

/// The supervisor's events over `runs` (None if it ran in none).
fn supervision(runs: &[SweepRun]) -> Option<SweepSupervision> {
    let metrics: Vec<_> = runs
        .iter()
        .filter_map(|r| r.metrics.supervisor.as_ref())
        .collect();
    if metrics.is_empty() {
        return None;
    }
    let mut events_by_kind = BTreeMap::new();
    for e in metrics.iter().flat_map(|m| &m.events) {
        *events_by_kind.entry(e.label()).or_insert(0) += 1;
    }
    Some(SweepSupervision {
        runs: metrics.len(),
        runs_with_events: metrics.iter().filter(|m| !m.events.is_empty()).count(),
        false_alarms: metrics.iter().map(|m| m.false_alarms).sum(),
        events_by_kind,
        first_event_times: metrics.iter().filter_map(|m| m.first_event_time).collect(),
        quiet_peak_ratio: metrics.iter().fold([0.0; 3], |acc, m| {
            [0, 1, 2].map(|i| acc[i].max(m.quiet_peak_ratio[i]))
        }),
    })
}

/// Summarises finished runs.
pub fn summarize(spec: &SweepSpec, runs: &[SweepRun]) -> Summary {
    let get = |f: &dyn Fn(&Metrics) -> f64| -> Vec<f64> { runs.iter().map(|r| f(&r.metrics)).collect() };
    Summary {
        spec: *spec,
        failed: runs
            .iter()
            .filter(|r| r.metrics.outcome != Outcome::Completed)
            .count(),
        e_final_m: Spread::of(&get(&|m| m.e_final_m)),
        max_e_after_10s_m: Spread::of(&get(&|m| m.max_e_after_10s_m.unwrap_or(f64::NAN))),
        ys_final: Spread::of(&get(&|m| m.ys_final)),
        max_ys_after_10s: Spread::of(&get(&|m| m.max_ys_after_10s.unwrap_or(f64::NAN))),
        peak_tau_nm: Spread::of(&get(&|m| m.peak_tau_nm.iter().copied().fold(0.0, f64::max))),
        supervisor: supervision(runs),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::load;

    #[test]
    fn draws_are_reproducible_valid_and_within_the_stated_spread() {
        let base = load("paper-set2").unwrap_or_else(|e| panic!("{e}"));
        let spec = SweepSpec::default();
        let (_, nominal) = base.plant.resolve().unwrap_or_else(|e| panic!("{e}"));
        let nominal = nominal.to_vector();
        for i in 0..20 {
            let a = draw(&base, &spec, i).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(a, draw(&base, &spec, i).unwrap_or_else(|e| panic!("{e}")));
            let (_, p) = a.plant.resolve().unwrap_or_else(|e| panic!("{e}"));
            for (x, n) in p.to_vector().iter().zip(nominal.iter()) {
                assert!((x / n - 1.0).abs() <= spec.parameter_spread, "{x} vs {n}");
            }
            for (t, t0) in a.initial.theta.iter().zip(base.initial.theta) {
                assert!((t - t0).abs() <= spec.initial_angle_spread);
            }
            assert!(a.noise.as_ref().is_some_and(|n| n.encoder_bits == Some(14)));
        }
        assert_ne!(draw(&base, &spec, 0).ok(), draw(&base, &spec, 1).ok());
    }

    #[test]
    fn a_supervised_sweep_hands_every_draw_the_nominal_phi_and_counts_its_events() {
        let base = load("paper-set2").unwrap_or_else(|e| panic!("{e}"));
        let spec = SweepSpec {
            runs: 2,
            duration: 4.0,
            supervisor: true,
            ..SweepSpec::default()
        };
        let (_, nominal) = base.plant.resolve().unwrap_or_else(|e| panic!("{e}"));
        let nominal: [f64; 12] = nominal.to_vector().into();
        let drawn = draw(&base, &spec, 0).unwrap_or_else(|e| panic!("{e}"));
        let sup = drawn.supervisor.clone().unwrap_or_default();
        assert!(sup.enabled);
        assert_eq!(sup.parameters, Some(nominal), "the nominal φ, not the drawn one");
        let (_, truth) = drawn.plant.resolve().unwrap_or_else(|e| panic!("{e}"));
        assert_ne!(<[f64; 12]>::from(truth.to_vector()), nominal);
        let runs = sweep(&base, &spec, &|| {}).unwrap_or_else(|e| panic!("{e}"));
        let s = summarize(&spec, &runs)
            .supervisor
            .unwrap_or_else(|| panic!("no supervisor"));
        assert_eq!((s.runs, s.false_alarms, s.runs_with_events), (2, 0, 0));
        assert!(
            s.quiet_peak_ratio.iter().all(|r| *r > 0.0 && *r < 1.0),
            "{:?}",
            s.quiet_peak_ratio
        );
        let plain = summarize(&SweepSpec::default(), &[]);
        assert!(plain.supervisor.is_none());
    }

    #[test]
    fn spread_uses_nearest_rank() {
        let v: Vec<f64> = (1..=20).map(f64::from).collect();
        let s = Spread::of(&v);
        assert_eq!((s.median, s.p95, s.max), (10.0, 19.0, 20.0));
        assert_eq!(Spread::of(&[1.0, f64::NAN]).max, f64::INFINITY);
    }

    #[test]
    fn a_small_short_sweep_runs_in_parallel_and_counts_every_run() {
        let base = load("paper-set2").unwrap_or_else(|e| panic!("{e}"));
        let spec = SweepSpec {
            runs: 4,
            duration: 0.3,
            ..SweepSpec::default()
        };
        let count = std::sync::atomic::AtomicUsize::new(0);
        let runs = sweep(&base, &spec, &|| {
            count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        })
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(count.into_inner(), 4);
        assert_eq!(runs.iter().map(|r| r.index).collect::<Vec<_>>(), vec![0, 1, 2, 3]);
        let s = summarize(&spec, &runs);
        assert_eq!(s.failed, 0);
        assert!(s.e_final_m.max.is_finite());
    }
}
