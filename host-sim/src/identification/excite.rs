//! `host-sim excite`: an exciting trajectory for the 3R arm, written as a complete scenario.
//!
//! The controller's task is the tip position x, so the excitation is a finite Fourier series
//! in task space (`FourierTrajectory`, five harmonics of ω_f = 2π/10 s per coordinate,
//! Swevers et al. 1997), and the third degree of freedom moves as the law moves it: with no
//! sub-task, r → 0 makes θ̇ = r_a = J⁺(ẋ_d + αe), the minimum-norm rate. That path is
//! predicted without simulating dynamics, by integrating θ̇ = J⁺(θ)(ẋ_d + α(x_d − f(θ)))
//! with RK4 from the start pose (exact for the exact-model loop, which starts with r = 0);
//! θ̈ = ṙ_a is analytic, so the torque along it is Y(θ, θ̇, θ̇, θ̈)φ_prior.
//!
//! **Objective.** The condition number of the stacked filtered regressor A = [Y_f(tₖ)] with
//! its columns scaled by the prior |φᵢ| (A·diag|φ_prior|, the regressor of the relative
//! parameters φᵢ/φ_prior,i): its smallest singular value bounds the worst relative standard
//! deviation of any parameter, which is what "every parameter within 2 %" needs; the plain
//! condition number of A depends on the units of φ. Infeasible candidates cost 1000 + their
//! total violation of the limits (joint ranges, speeds, prior-model torques, distance from
//! singularity), so the search is drawn into the feasible set.
//!
//! **Search.** A (1+1) evolution strategy with the 1/5 success rule over the 20
//! coefficients, started from the best of a few random draws; seeded, so reproducible.

use crate::plant::ArmParams;
use crate::scenario::{InitialState, NoiseSpec, Scenario, SimulationSpec};
use controller_core::identification::conditioning::InformationMatrix;
use controller_core::identification::excitation::{FourierTrajectory, HARMONICS};
use controller_core::identification::filtered_regressor::{FilteredRegressor, TorqueInput};
use controller_core::linalg::pseudo_inverse::{PseudoInverse, SingularityConfig};
use controller_core::model::dynamics::CoriolisForm;
use controller_core::model::kinematics::Kinematics;
use controller_core::model::regressor::Regressor;
use controller_core::model::trig::JointTrig;
use controller_core::{
    AdaptationConfig, AnyTrajectory, CompositeConfig, ControllerConfig, ControllerSpec, Gains,
    ModelKnowledge, NullSpaceChoice,
};
use controller_core::{ArmGeometry, DynamicParameters, PhysicalParameters, Trajectory};
use nalgebra::{SMatrix, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

/// What the excitation must stay within.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Lower joint limits, rad.
    pub joint_lower: [f64; 3],
    /// Upper joint limits, rad.
    pub joint_upper: [f64; 3],
    /// |θ̇ᵢ| limits, rad/s.
    pub speed: [f64; 3],
    /// |τᵢ| limits (prior model), N·m.
    pub torque: [f64; 3],
    /// det(JJᵀ) lower limit, m⁴ (by default above the controller's damping threshold, 10⁻³L⁴
    /// = 1.26·10⁻³ m⁴ for the paper's arm, so J⁺ is exact along the motion).
    pub manipulability_sq: f64,
}

impl Default for Limits {
    /// Elbow and wrist within [0.15, 2.4] rad (away from the stretched and folded
    /// singularities), shoulder within [−1.2, 1.6] rad; 2.5 rad/s; torques well inside
    /// the HIL drives (90 N·m) and 1.5× the largest gravity torques (40, 15, 3 N·m).
    fn default() -> Self {
        Self {
            joint_lower: [-1.2, 0.15, 0.15],
            joint_upper: [1.6, 2.4, 2.4],
            speed: [2.5; 3],
            torque: [60.0, 30.0, 10.0],
            manipulability_sq: 2e-3,
        }
    }
}

/// Settings of the design.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DesignOptions {
    /// Start pose θ(0) (the firmware's home), rad; x_d starts at f(θ(0)).
    pub home: [f64; 3],
    /// Period of the fundamental, s.
    pub period: f64,
    /// Length of the run, s.
    pub duration: f64,
    /// k of the start ramp 1 − e^{−kt³}, s⁻³.
    pub ramp_rate: f64,
    /// The controller's α (the predicted path uses it), 1/s.
    pub alpha: f64,
    /// λ of the filtered regressor, rad/s.
    pub filter_bandwidth: f64,
    /// The arm's geometry.
    pub geometry: ArmGeometry<f64>,
    /// What is known before identification (CAD): the objective's column scale and the
    /// torque prediction.
    pub prior: DynamicParameters<f64>,
    /// Limits.
    pub limits: Limits,
    /// Prediction step, s.
    pub step: f64,
    /// Objective evaluations of the search.
    pub evaluations: usize,
    /// Seed of the search.
    pub seed: u64,
}

impl Default for DesignOptions {
    fn default() -> Self {
        Self {
            home: [0.1, 0.5, 1.5],
            period: 10.0,
            duration: 60.0,
            ramp_rate: 1.0,
            alpha: 10.0,
            filter_bandwidth: 2.0,
            geometry: ArmGeometry::paper(),
            prior: prior(),
            limits: Limits::default(),
            step: 0.01,
            evaluations: 600,
            seed: 1,
        }
    }
}

/// The CAD prior: the paper's masses (3.6, 2.6, 2.0 kg) with mid-point centres of mass and
/// no link inertia (`host-sim/params/paper-physical.toml`), the paper's friction.
pub fn prior() -> DynamicParameters<f64> {
    let physical = PhysicalParameters {
        mass: [3.6, 2.6, 2.0],
        com_distance: [0.2, 0.18, 0.15],
        com_inertia: [0.0; 3],
        length: [0.4, 0.36, 0.3],
        gravity: 9.81,
    };
    physical.to_lumped([5.3, 2.4, 1.1]).1
}

/// What the prediction of one candidate found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// Total violation of the limits (0: feasible).
    pub violation: f64,
    /// cond(A·diag|φ_prior|), the objective.
    pub relative_condition_number: f64,
    /// cond(A).
    pub condition_number: f64,
    /// cond of A with unit-norm columns.
    pub scaled_condition_number: f64,
    /// Smallest and largest θᵢ, rad.
    pub joint_range: [[f64; 2]; 3],
    /// max |θ̇ᵢ|, rad/s.
    pub peak_speed: [f64; 3],
    /// max |τᵢ| (prior model), N·m.
    pub peak_torque: [f64; 3],
    /// min det(JJᵀ), m⁴.
    pub min_manipulability_sq: f64,
    /// mean ‖column i of Y_f‖² along the path: how strongly the motion excites each
    /// parameter (sizes composite adaptation's gains).
    pub regressor_power: [f64; 12],
}

impl Prediction {
    /// The search's cost.
    pub fn cost(&self) -> f64 {
        if self.violation > 0.0 {
            1000.0 + self.violation
        } else if self.relative_condition_number.is_finite() {
            self.relative_condition_number.ln()
        } else {
            999.0
        }
    }
}

/// The trajectory with coefficients `c` (sine X, Z per harmonic, then cosine).
pub fn trajectory(options: &DesignOptions, c: &[f64; 4 * HARMONICS]) -> FourierTrajectory<f64> {
    let trig = JointTrig::new(&Vector3::from(options.home));
    let start = Kinematics::new(&options.geometry, &trig, &Vector3::zeros()).position;
    let mut sine = [[0.0; 2]; HARMONICS];
    let mut cosine = [[0.0; 2]; HARMONICS];
    for n in 0..HARMONICS {
        sine[n] = [c[2 * n], c[2 * n + 1]];
        cosine[n] = [c[2 * HARMONICS + 2 * n], c[2 * HARMONICS + 2 * n + 1]];
    }
    FourierTrajectory {
        center: [start.x, start.y],
        base_frequency: std::f64::consts::TAU / options.period,
        sine,
        cosine,
        ramp_rate: options.ramp_rate,
    }
}

/// θ̇ = r_a and θ̈ = ṙ_a of the law without sub-task, at (t, θ).
fn reference_rates(
    options: &DesignOptions,
    trajectory: &FourierTrajectory<f64>,
    t: f64,
    theta: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>, f64) {
    let trig = JointTrig::new(theta);
    let desired = trajectory.sample(t);
    let kin0 = Kinematics::new(&options.geometry, &trig, &Vector3::zeros());
    let thresholds = SingularityConfig::default().for_arm(&options.geometry);
    let pinv0 = PseudoInverse::new(&kin0, &thresholds);
    let e = desired.position - kin0.position;
    let z = desired.velocity + e * options.alpha;
    let rate = pinv0.times(&z);
    let kin = Kinematics::new(&options.geometry, &trig, &rate);
    let pinv = PseudoInverse::new(&kin, &thresholds);
    let z_dot = desired.acceleration + (desired.velocity - kin.jacobian * rate) * options.alpha;
    (rate, pinv.rate_times(&kin, &z, &z_dot), pinv.manipulability_sq)
}

/// Predicts the motion of `trajectory` under the law and evaluates it (see the module).
pub fn predict(options: &DesignOptions, trajectory: &FourierTrajectory<f64>) -> Prediction {
    predict_path(options, trajectory, &mut |_, _| {})
}

/// [`predict`], handing each predicted (t, θ) to `path`.
pub fn predict_path(
    options: &DesignOptions,
    trajectory: &FourierTrajectory<f64>,
    path: &mut dyn FnMut(f64, &Vector3<f64>),
) -> Prediction {
    let h = options.step;
    let n = (options.duration / h).round() as usize;
    let lim = &options.limits;
    let prior = options.prior.to_vector();
    let relative = SMatrix::<f64, 12, 12>::from_diagonal(&prior.map(f64::abs));
    let mut filter = match FilteredRegressor::new(
        options.geometry,
        options.filter_bandwidth,
        h,
        TorqueInput::Sampled,
    ) {
        Ok(f) => f,
        Err(_) => return infeasible(),
    };
    let mut info = InformationMatrix::default();
    let mut info_relative = InformationMatrix::default();
    let mut theta = Vector3::from(options.home);
    let mut p = Prediction {
        violation: 0.0,
        relative_condition_number: f64::INFINITY,
        condition_number: f64::INFINITY,
        scaled_condition_number: f64::INFINITY,
        joint_range: [[f64::INFINITY, f64::NEG_INFINITY]; 3],
        peak_speed: [0.0; 3],
        peak_torque: [0.0; 3],
        min_manipulability_sq: f64::INFINITY,
        regressor_power: [f64::NAN; 12],
    };
    let mut violation = 0.0;
    for k in 0..=n {
        let t = k as f64 * h;
        let (rate, acceleration, det) = reference_rates(options, trajectory, t, &theta);
        path(t, &theta);
        let trig = JointTrig::new(&theta);
        let torque = Regressor::new(
            &options.geometry,
            &trig,
            &rate,
            &rate,
            &acceleration,
            CoriolisForm::Christoffel,
        )
        .times(&prior);
        for i in 0..3 {
            let r = &mut p.joint_range[i];
            r[0] = r[0].min(theta[i]);
            r[1] = r[1].max(theta[i]);
            p.peak_speed[i] = p.peak_speed[i].max(rate[i].abs());
            p.peak_torque[i] = p.peak_torque[i].max(torque[i].abs());
        }
        p.min_manipulability_sq = p.min_manipulability_sq.min(det);
        if !(theta.iter().chain(rate.iter()).all(|v| v.is_finite()))
            || filter.update(&theta, &rate, &Vector3::zeros()).is_err()
        {
            return infeasible();
        }
        if filter.settled() {
            info.add(filter.regressor());
            info_relative.add(&(filter.regressor() * relative));
        }
        // RK4 on θ̇ = r_a(t, θ).
        let f = |s: f64, q: &Vector3<f64>| reference_rates(options, trajectory, s, q).0;
        let k1 = rate;
        let k2 = f(t + h / 2.0, &(theta + k1 * (h / 2.0)));
        let k3 = f(t + h / 2.0, &(theta + k2 * (h / 2.0)));
        let k4 = f(t + h, &(theta + k3 * h));
        theta += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    for i in 0..3 {
        let [lo, hi] = p.joint_range[i];
        violation += (lim.joint_lower[i] - lo).max(0.0) + (hi - lim.joint_upper[i]).max(0.0);
        violation += (p.peak_speed[i] / lim.speed[i] - 1.0).max(0.0);
        violation += (p.peak_torque[i] / lim.torque[i] - 1.0).max(0.0);
    }
    violation += (1.0 - p.min_manipulability_sq / lim.manipulability_sq).max(0.0);
    p.violation = violation;
    if let (Some(a), Some(b)) = (info.analyse(1e-9, 10_000), info_relative.analyse(1e-9, 10_000)) {
        p.condition_number = a.condition_number;
        p.scaled_condition_number = a.scaled_condition_number;
        p.relative_condition_number = b.condition_number;
    }
    let samples = f64::from(info.samples().max(1));
    p.regressor_power = core::array::from_fn(|i| info.matrix()[(i, i)] / samples);
    p
}

fn infeasible() -> Prediction {
    Prediction {
        violation: 1e6,
        relative_condition_number: f64::INFINITY,
        condition_number: f64::INFINITY,
        scaled_condition_number: f64::INFINITY,
        joint_range: [[f64::NAN; 2]; 3],
        peak_speed: [f64::NAN; 3],
        peak_torque: [f64::NAN; 3],
        min_manipulability_sq: f64::NAN,
        regressor_power: [f64::NAN; 12],
    }
}

/// The outcome of [`design`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Design {
    /// The trajectory found.
    pub trajectory: FourierTrajectory<f64>,
    /// Its prediction.
    pub prediction: Prediction,
    /// The prediction of the best initial draw, for comparison.
    pub initial: Prediction,
    /// Objective evaluations done.
    pub evaluations: usize,
}

/// Searches the coefficients (see the module); `progress` is called after each evaluation.
pub fn design(options: &DesignOptions, progress: &dyn Fn(usize, f64)) -> Design {
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(options.seed);
    let dims = 4 * HARMONICS;
    // Per-coefficient scale: amplitude falling as 1/n so speeds stay even across harmonics.
    let scale: Vec<f64> = (0..dims)
        .map(|i| 0.05 / (((i % (2 * HARMONICS)) / 2 + 1) as f64))
        .collect();
    let draw = |rng: &mut rand::rngs::Xoshiro256PlusPlus, center: &[f64; 4 * HARMONICS], sigma: f64| {
        let mut c = [0.0; 4 * HARMONICS];
        for i in 0..dims {
            let z: f64 = StandardNormal.sample(rng);
            c[i] = center[i] + sigma * scale[i] * z;
        }
        c
    };
    let mut evaluations = 0;
    let mut evaluate = |c: &[f64; 4 * HARMONICS]| {
        evaluations += 1;
        let p = predict(options, &trajectory(options, c));
        progress(evaluations, p.cost());
        p
    };
    let initial_draws = (options.evaluations / 10).clamp(1, 40);
    let mut best = [0.0; 4 * HARMONICS];
    let mut best_p = infeasible();
    for _ in 0..initial_draws {
        let c = draw(&mut rng, &[0.0; 4 * HARMONICS], 1.0);
        let p = evaluate(&c);
        if p.cost() < best_p.cost() {
            best = c;
            best_p = p;
        }
    }
    let initial = best_p;
    let mut sigma = 0.3;
    for _ in initial_draws..options.evaluations {
        let c = draw(&mut rng, &best, sigma);
        let p = evaluate(&c);
        if p.cost() <= best_p.cost() {
            best = c;
            best_p = p;
            sigma = (sigma * 1.5).min(2.0);
        } else {
            sigma = (sigma * 1.5f64.powf(-0.25)).max(1e-3);
        }
    }
    Design {
        trajectory: trajectory(options, &best),
        prediction: best_p,
        initial,
        evaluations,
    }
}

/// The scenario that runs `trajectory` as the firmware would: 10 kHz sampled data, the
/// exact-model law with the prior (no sub-task: the null space moves by the minimum-norm
/// rate the design predicted), the paper's arm as the truth, 14-bit encoders and 0.01 rad/s
/// velocity noise (the HIL test's sensors), CSV every 1 ms.
pub fn scenario(
    name: &str,
    description: &str,
    options: &DesignOptions,
    trajectory: &FourierTrajectory<f64>,
    noise_seed: u64,
) -> Scenario {
    let plant = ArmParams::paper();
    let mut config = ControllerConfig::<f64>::paper(1e-4);
    config.gains = Gains {
        alpha: [options.alpha; 2],
        ..Gains::paper()
    };
    Scenario {
        name: name.to_string(),
        description: description.to_string(),
        duration: options.duration,
        output_period: 1e-3,
        simulation: SimulationSpec::Sampled {
            max_substep: 1e-4,
            delay_samples: 0,
        },
        plant,
        initial: InitialState {
            theta: options.home,
            dtheta: [0.0; 3],
        },
        trajectory: AnyTrajectory::Fourier(*trajectory),
        controller: ControllerSpec {
            config,
            model: ModelKnowledge::Exact(options.prior),
            null_space: NullSpaceChoice::None,
        },
        monitor: None,
        noise: Some(NoiseSpec {
            theta_std: 0.0,
            dtheta_std: 0.01,
            encoder_bits: Some(14),
            seed: noise_seed,
        }),
        faults: None,
        supervisor: None,
    }
}

/// The composite law of the committed scenarios: the least-squares gain
/// ([`CompositeConfig::least_squares`], split: the update in a background task) from
/// P(0) = [`AdaptationConfig::composite_prior`], φ̂(0) = 0.
pub fn composite_model() -> ModelKnowledge<f64> {
    ModelKnowledge::Composite {
        adaptation: AdaptationConfig::composite_prior(),
        prediction: CompositeConfig::least_squares(),
    }
}

/// The composite-adaptation version of an excitation scenario ([`composite_model`]).
pub fn composite_scenario(base: &Scenario) -> Scenario {
    let mut s = base.clone();
    s.name = format!("{}-composite", base.name);
    s.description = format!(
        "{}, adaptive with composite adaptation (least-squares gain, its update in a background task once per {} ticks)",
        base.description,
        CompositeConfig::<f64>::least_squares().background_ticks.unwrap_or(1)
    );
    s.controller.model = composite_model();
    s
}

/// [`composite_scenario`] with a 1 kg point mass added at the tip at `time` s (the payload
/// step whose β, p and a lumps composite adaptation should follow).
pub fn composite_payload_scenario(base: &Scenario, time: f64) -> Scenario {
    let mut s = composite_scenario(base);
    s.name = format!("{}-composite-payload", base.name);
    s.description = format!("{}, 1 kg tip payload from t = {time} s", s.description);
    s.faults = Some(crate::faults::FaultSpec {
        payload_step: Some(crate::faults::PayloadStep { time, mass: 1.0 }),
        ..crate::faults::FaultSpec::default()
    });
    s
}

/// The scenario's one-line description.
pub fn description(seed: u64) -> String {
    format!(
        "Exciting trajectory for identification (host-sim excite, seed {seed}): task-space Fourier series, \
         exact-model law with the CAD prior, 14-bit encoders, 0.01 rad/s velocity noise"
    )
}

/// The `host-sim excite` command line that writes a scenario with these settings.
pub fn command_line(
    name: &str,
    (seed, noise_seed): (u64, u64),
    options: &DesignOptions,
    with_composite: bool,
) -> String {
    format!(
        "host-sim excite --name {name} --seed {seed} --noise-seed {noise_seed} --evaluations {} --period {} \
         --duration {}{}",
        options.evaluations,
        options.period,
        options.duration,
        if with_composite {
            ""
        } else {
            " --without-composite"
        }
    )
}

/// The file text: a comment header with what the design found, then the scenario.
pub fn scenario_text(s: &Scenario, options: &DesignOptions, d: &Design, command: &str) -> String {
    let p = &d.prediction;
    let lim = &options.limits;
    let mut out = format!(
        "# Written by `{command}`:\n\
         # an exciting trajectory for identification, a finite Fourier series in task space\n\
         # (period {period} s, {h} harmonics; seed {seed}, {evals} evaluations of the search).\n\
         # Predicted along the law's minimum-norm joint path (prior model, {step} s steps):\n\
         #   cond(A diag|phi_prior|) = {rel:.1} (best initial draw {init:.1}), cond(A) = {raw:.1},\n\
         #   cond(A, unit columns) = {sc:.1}\n\
         #   joint ranges [rad] = {jr}  (limits {jl:?} .. {ju:?})\n\
         #   peak |dtheta| [rad/s] = {ps}  (limit {sl:?})\n\
         #   peak |tau| [N m] = {pt}  (limit {tl:?})\n\
         #   min det(J J^T) = {md:.2e} m^4  (limit {ml:.1e})\n",
        seed = options.seed,
        evals = d.evaluations,
        period = options.period,
        h = HARMONICS,
        step = options.step,
        rel = p.relative_condition_number,
        init = d.initial.relative_condition_number,
        raw = p.condition_number,
        sc = p.scaled_condition_number,
        jr = p
            .joint_range
            .iter()
            .map(|[a, b]| format!("[{a:.2}, {b:.2}]"))
            .collect::<Vec<_>>()
            .join(" "),
        jl = lim.joint_lower,
        ju = lim.joint_upper,
        ps = p.peak_speed.map(|v| format!("{v:.2}")).join(", "),
        sl = lim.speed,
        pt = p.peak_torque.map(|v| format!("{v:.1}")).join(", "),
        tl = lim.torque,
        md = p.min_manipulability_sq,
        ml = lim.manipulability_sq,
    );
    out.push_str(&s.to_toml());
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::load;
    use crate::sim::{run, RunOptions};

    fn builtin_trajectory(name: &str) -> (Scenario, FourierTrajectory<f64>) {
        let s = load(name).unwrap_or_else(|e| panic!("{e}"));
        let AnyTrajectory::Fourier(t) = s.trajectory else {
            panic!("{name} is not a Fourier trajectory")
        };
        (s, t)
    }

    #[test]
    fn the_builtin_excitation_is_feasible_as_its_header_says_and_starts_without_error() {
        for name in ["excite", "excite-validation"] {
            let (s, t) = builtin_trajectory(name);
            let p = predict(&DesignOptions::default(), &t);
            assert_eq!(p.violation, 0.0, "{name}: {p:?}");
            let text = crate::scenario::BUILTIN
                .iter()
                .find(|(n, _)| *n == name)
                .map_or("", |(_, t)| *t);
            let stated = format!("cond(A diag|phi_prior|) = {:.1}", p.relative_condition_number);
            assert!(
                text.contains(&stated),
                "{name}: the header does not state {stated}"
            );
            assert_eq!(s.duration, 60.0);
            assert_eq!(s.rate_hz(), Some(10_000.0));
            let noise = s.noise.clone().unwrap_or_else(|| panic!("no noise"));
            assert_eq!((noise.encoder_bits, noise.dtheta_std), (Some(14), 0.01));
        }
    }

    #[test]
    fn the_builtin_excitation_is_exactly_what_the_command_writes() {
        // `host-sim excite --out host-sim/scenarios` (seed 1, 600 evaluations): the committed
        // file must be its output, byte for byte.
        let options = DesignOptions::default();
        let d = design(&options, &|_, _| {});
        let s = scenario("excite", &description(1), &options, &d.trajectory, 1);
        let text = scenario_text(&s, &options, &d, &command_line("excite", (1, 1), &options, true));
        assert_eq!(text, include_str!("../../scenarios/excite.toml"));
    }

    #[test]
    fn predicted_joint_path_is_what_the_closed_loop_does() {
        // The design's model of the third degree of freedom (θ̇ = r_a, minimum norm) against
        // the simulated arm under the exact-model law with the prior, over 15 s.
        let (mut s, t) = builtin_trajectory("excite");
        s.duration = 15.0;
        s.noise = None;
        let r = run(&s, RunOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        let options = DesignOptions {
            duration: 15.0,
            ..DesignOptions::default()
        };
        let mut predicted = Vec::new();
        predict_path(&options, &t, &mut |t, q| predicted.push((t, *q)));
        let mut worst: f64 = 0.0;
        for (t, q) in predicted.iter().step_by(10) {
            let k = (t / s.output_period).round() as usize;
            let sim = Vector3::from(r.samples[k].theta);
            worst = worst.max((sim - q).amax());
        }
        println!("predicted vs simulated joint path over 15 s: max deviation {worst:.2e} rad");
        assert!(worst < 0.02, "{worst}");
    }

    #[test]
    fn the_search_improves_on_its_initial_draws_and_is_reproducible() {
        let options = DesignOptions {
            duration: 20.0,
            evaluations: 30,
            ..DesignOptions::default()
        };
        let a = design(&options, &|_, _| {});
        let b = design(&options, &|_, _| {});
        assert_eq!(a, b, "same seed, same design");
        assert_eq!(a.evaluations, 30);
        assert!(a.prediction.cost() <= a.initial.cost());
        assert!(
            a.prediction.cost() < a.initial.cost(),
            "27 steps of the search found nothing better"
        );
        // A limit the motion cannot meet makes every candidate infeasible, and says so.
        let tight = DesignOptions {
            limits: Limits {
                speed: [1e-3; 3],
                ..Limits::default()
            },
            ..options
        };
        assert!(design(&tight, &|_, _| {}).prediction.violation > 0.0);
    }
}
