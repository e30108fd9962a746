//! Closed-loop simulation: controller-core against the true plant, in continuous time or
//! sampled data.

use crate::faults::Injector;
use crate::ode::{Dopri5, OdeError, OdeStats};
use crate::scenario::{Built, NoiseSpec, Scenario, SimulationSpec};
use crate::supervision::{Monitor, ReactionState, SupervisorMetrics, Truth};
use controller_core::model::dynamics;
use controller_core::model::trig::JointTrig;
use controller_core::plant::{Plant, PlantError};
use controller_core::subtask::SubTask;
use controller_core::{AnyController, NullSpaceChoice, ParameterVector, StepError, Trajectory};
use nalgebra::{SVector, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;
use std::time::Instant;

/// One row of the output (all SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// s.
    pub t: f64,
    /// rad.
    pub theta: [f64; 3],
    /// rad/s.
    pub dtheta: [f64; 3],
    /// End-effector [X, Z], m.
    pub x: [f64; 2],
    /// Desired [X, Z], m.
    pub xd: [f64; 2],
    /// e = x_d − x, m.
    pub e: [f64; 2],
    /// y_s(θ) of the scenario's sub-task (0 if it has none), rad.
    pub ys: f64,
    /// Applied τ (held value in sampled mode), N·m.
    pub tau: [f64; 3],
    /// φ̂ (or φ for the exact-model controller).
    pub phihat: [f64; 12],
    /// V = ½eᵀe + ½rᵀMr [+ ½y_s²] [+ ½φ̃ᵀΓ⁻¹φ̃] (eq. 27 / V₂), with the true M and φ.
    pub lyapunov: f64,
    /// V₁ = ½eᵀe + ½rᵀMr [+ ½y_s²]: the tracking part of V (eq. 27).
    pub lyapunov_tracking: f64,
    /// r = r_a − θ̇, rad/s.
    pub r: [f64; 3],
    /// θ as the controller last measured it (noise, quantisation, faults); the true θ in
    /// continuous time. CSV `theta_meas1..3`.
    pub theta_measured: [f64; 3],
    /// θ̇ as the controller last measured it (like `theta_measured`). CSV `dtheta_meas1..3`.
    pub dtheta_measured: [f64; 3],
    /// The wall's force on the tip, N (zero without contact). Not in the CSV.
    pub contact_force: [f64; 2],
    /// How deep the tip is in the wall, m. Not in the CSV.
    pub penetration: f64,
    /// The supervisor's residual change d = r_f − baseline on the last tick, N·m (zero
    /// without a supervisor). Not in the CSV.
    pub residual_change: [f64; 3],
    /// What the supervisor's reactions are doing. Not in the CSV.
    pub reaction: ReactionState,
}

/// How the run ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Outcome {
    /// Ran to the end.
    Completed,
    /// Stopped early: the controller refused a state or the integration broke down.
    Failed {
        /// s.
        t: f64,
        /// Why.
        reason: String,
    },
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Samples on the output grid.
    pub samples: Vec<Sample>,
    /// Completed or failed.
    pub outcome: Outcome,
    /// Controller steps (sampled) or RHS evaluations (continuous).
    pub control_evaluations: u64,
    /// Integrator counters (continuous mode).
    pub ode_stats: OdeStats,
    /// Wall-clock time of the simulation loop, s.
    pub wall_seconds: f64,
    /// What the supervisor saw and did (None: no `[supervisor]` enabled).
    pub supervision: Option<SupervisorMetrics>,
}

/// Why a right-hand side or a step failed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SimFailure {
    /// The controller refused the state.
    Controller(StepError),
    /// The plant refused the state.
    Plant,
}

impl From<PlantError> for SimFailure {
    fn from(_: PlantError) -> Self {
        SimFailure::Plant
    }
}

impl std::fmt::Display for SimFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SimFailure::Controller(e) => write!(f, "controller refused the state: {e}"),
            SimFailure::Plant => write!(f, "plant: M(θ) not positive definite or a non-finite state"),
        }
    }
}

/// Options a caller may override without editing the scenario.
#[derive(Debug, Clone, Copy, Default)]
pub struct RunOptions {
    /// Record samples (false for benchmarks and boundary searches).
    pub no_samples: bool,
    /// Stop once ‖e‖ exceeds this, m (for stability searches).
    pub abort_error: Option<f64>,
}

type Ctrl = AnyController<f64>;

struct Recorder<'a> {
    built: &'a Built,
    /// The true arm now (changes at a payload step).
    plant: Plant<f64>,
    controller: &'a Ctrl,
    gamma: Option<ParameterVector<f64>>,
    true_phi: ParameterVector<f64>,
    samples: Vec<Sample>,
    keep: bool,
    /// The supervisor's last change and reaction state (logged with each sample).
    supervision: ([f64; 3], ReactionState),
}

impl Recorder<'_> {
    /// Logs the true state at t with the applied τ and the current φ̂. Returns ‖e‖.
    #[allow(clippy::too_many_arguments)]
    fn log(
        &mut self,
        t: f64,
        (theta_measured, dtheta_measured): (&Vector3<f64>, &Vector3<f64>),
        theta: &Vector3<f64>,
        dtheta: &Vector3<f64>,
        tau: &Vector3<f64>,
        phi: &ParameterVector<f64>,
    ) -> f64 {
        let desired = self.built.trajectory.sample(t);
        let report = self.plant.report(t, theta, dtheta, tau);
        let e = desired.position - report.tip_position;
        if !self.keep {
            return e.norm();
        }
        let trig = JointTrig::new(theta);
        let ys = self
            .built
            .monitored_subtask
            .map(|s| s.evaluate(theta, dtheta, &trig).value)
            .unwrap_or(0.0);
        // r from the law at the true state (the measurement may be noisy).
        let r = self
            .controller
            .evaluate_with(phi, theta, dtheta, &desired)
            .map(|ev| ev.filtered_error)
            .unwrap_or(Vector3::repeat(f64::NAN));
        let m = dynamics::inertia(&self.plant.params, &trig);
        let mut v = 0.5 * e.norm_squared() + 0.5 * r.dot(&(m * r));
        if self.built.spec.null_space != NullSpaceChoice::None {
            v += 0.5 * ys * ys;
        }
        let v1 = v;
        if let Some(gamma) = &self.gamma {
            let identifiable = if self.plant.geometry.gravity == 0.0 { 9 } else { 12 };
            for i in 0..identifiable {
                let d = self.true_phi[i] - phi[i];
                v += 0.5 * d * d / gamma[i];
            }
        }
        self.samples.push(Sample {
            t,
            theta: (*theta).into(),
            dtheta: (*dtheta).into(),
            x: report.tip_position.into(),
            xd: desired.position.into(),
            e: e.into(),
            ys,
            tau: (*tau).into(),
            phihat: (*phi).into(),
            lyapunov: v,
            lyapunov_tracking: v1,
            r: r.into(),
            theta_measured: (*theta_measured).into(),
            dtheta_measured: (*dtheta_measured).into(),
            contact_force: report.contact.force.into(),
            penetration: report.contact.penetration,
            residual_change: self.supervision.0,
            reaction: self.supervision.1,
        });
        e.norm()
    }
}

/// The time of grid point j for a period `dt`, computed as j / (1/dt) when 1/dt is an
/// integer so that CSV times print exactly (20.016, not 20.016000000000002).
pub fn grid_time(j: u64, dt: f64) -> f64 {
    let per_second = 1.0 / dt;
    if (per_second - per_second.round()).abs() < 1e-9 * per_second {
        j as f64 / per_second.round()
    } else {
        j as f64 * dt
    }
}

/// Builds and runs a scenario.
pub fn run(scenario: &Scenario, options: RunOptions) -> Result<RunResult, String> {
    let built = scenario
        .build()
        .map_err(|(f, m)| format!("scenario `{}`: field `{f}`: {m}", scenario.name))?;
    run_built(scenario, &built, options)
}

/// Runs an already built scenario (lets sweeps change the plant or the state).
pub fn run_built(scenario: &Scenario, built: &Built, options: RunOptions) -> Result<RunResult, String> {
    let controller = AnyController::new(built.spec).map_err(|e| format!("controller configuration: {e}"))?;
    let gamma = built.spec.model.adaptation().map(|a| a.gamma);
    let n_out = (scenario.duration / scenario.output_period).round() as usize;
    let recorder = Recorder {
        built,
        plant: built.plant,
        controller: &controller,
        gamma,
        true_phi: built.plant.params.to_vector(),
        samples: Vec::with_capacity(if options.no_samples { 0 } else { n_out + 1 }),
        keep: !options.no_samples,
        supervision: ([0.0; 3], ReactionState::None),
    };
    let monitor = match (&scenario.supervisor, &scenario.simulation) {
        (Some(spec), SimulationSpec::Sampled { .. }) if spec.enabled => {
            let rate_hz = 1.0 / scenario.controller.config.sample_period;
            let setup = spec
                .setup(scenario)
                .map_err(|(f, m)| format!("scenario `{}`: field `{f}`: {m}", scenario.name))?;
            let quiet_until = crate::supervision::fault_start(
                scenario
                    .faults
                    .as_ref()
                    .map(|f| crate::faults::FaultSpec {
                        collision: None,
                        ..f.clone()
                    })
                    .as_ref(),
                None,
                rate_hz,
            );
            Some(Monitor::new(
                setup,
                rate_hz,
                quiet_until.unwrap_or(f64::INFINITY),
            )?)
        }
        (Some(spec), SimulationSpec::Continuous { .. }) if spec.enabled => {
            return Err(format!(
                "scenario `{}`: field `supervisor`: needs `simulation.mode = \"sampled\"`",
                scenario.name
            ))
        }
        _ => None,
    };
    let theta0 = Vector3::from(scenario.initial.theta);
    let dtheta0 = Vector3::from(scenario.initial.dtheta);
    let start = Instant::now();
    let result = match scenario.simulation {
        SimulationSpec::Continuous { rtol, atol } => run_continuous(
            scenario,
            built,
            &controller,
            recorder,
            theta0,
            dtheta0,
            rtol,
            atol,
            options,
        ),
        SimulationSpec::Sampled {
            max_substep,
            delay_samples,
        } => run_sampled(
            scenario,
            built,
            controller.clone(),
            recorder,
            (theta0, dtheta0),
            (built.spec.config.sample_period, max_substep, delay_samples),
            options,
            monitor,
        ),
    };
    let mut result = result;
    result.wall_seconds = start.elapsed().as_secs_f64();
    Ok(result)
}

#[allow(clippy::too_many_arguments)]
fn run_continuous(
    scenario: &Scenario,
    built: &Built,
    controller: &Ctrl,
    mut recorder: Recorder<'_>,
    theta0: Vector3<f64>,
    dtheta0: Vector3<f64>,
    rtol: f64,
    atol: f64,
    options: RunOptions,
) -> RunResult {
    let plant = built.plant;
    let mut evaluations = 0u64;
    let (freeze, bounds) = built
        .spec
        .model
        .adaptation()
        .map_or((false, None), |a| (a.freeze_when_saturated, a.bounds.as_ref()));
    // State y = [θ, θ̇, φ̂]; the law is evaluated inside the RHS.
    let split = |y: &SVector<f64, 18>| {
        (
            y.fixed_rows::<3>(0).into_owned(),
            y.fixed_rows::<3>(3).into_owned(),
            y.fixed_rows::<12>(6).into_owned(),
        )
    };
    let torque_at =
        |t: f64, y: &SVector<f64, 18>| -> Result<(Vector3<f64>, ParameterVector<f64>), SimFailure> {
            let (theta, dtheta, phi) = split(y);
            // The law sees φ̂ clipped to the box: an adaptive step may overshoot the boundary by
            // O(h·rate) before the projected rate stops it.
            let phi = bounds.map_or(phi, |b| phi.sup(&b.lower).inf(&b.upper));
            let desired = built.trajectory.sample(t);
            let ev = controller
                .evaluate_with(&phi, &theta, &dtheta, &desired)
                .map_err(SimFailure::Controller)?;
            let (tau, saturated) = controller.saturate(&ev.torque).map_err(SimFailure::Controller)?;
            let rate = if saturated && freeze {
                ParameterVector::zeros()
            } else {
                let mut rate = controller.parameter_rate(&ev);
                if let Some(b) = bounds {
                    project_rate(&mut rate, &y.fixed_rows::<12>(6).into_owned(), b);
                }
                rate
            };
            Ok((tau, rate))
        };
    let mut rhs = |t: f64, y: &SVector<f64, 18>| -> Result<SVector<f64, 18>, SimFailure> {
        evaluations += 1;
        let (tau, rate) = torque_at(t, y)?;
        let (theta, dtheta, _) = split(y);
        let acc = plant.acceleration(t, &theta, &dtheta, &tau)?;
        let mut d = SVector::<f64, 18>::zeros();
        d.fixed_rows_mut::<3>(0).copy_from(&dtheta);
        d.fixed_rows_mut::<3>(3).copy_from(&acc);
        d.fixed_rows_mut::<12>(6).copy_from(&rate);
        Ok(d)
    };
    let mut y = SVector::<f64, 18>::zeros();
    y.fixed_rows_mut::<3>(0).copy_from(&theta0);
    y.fixed_rows_mut::<3>(3).copy_from(&dtheta0);
    y.fixed_rows_mut::<12>(6).copy_from(controller.parameters());
    let mut ode = Dopri5::<18>::new(rtol, atol);
    ode.max_step = scenario.output_period;
    let n_out = (scenario.duration / scenario.output_period).round() as usize;
    let mut outcome = Outcome::Completed;
    let mut t = 0.0;
    for j in 0..=n_out {
        let t_j = grid_time(j as u64, scenario.output_period);
        if j > 0 {
            if let Err(e) = ode.advance(&mut rhs, t, &mut y, t_j) {
                let reason = match e {
                    OdeError::Rhs(f) => f.to_string(),
                    OdeError::StepTooSmall { t } => format!("integrator step size underflow at t = {t:.6} s"),
                };
                outcome = Outcome::Failed { t, reason };
                break;
            }
            t = t_j;
        }
        let tau = match torque_at(t, &y) {
            Ok((tau, _)) => tau,
            Err(f) => {
                outcome = Outcome::Failed {
                    t,
                    reason: f.to_string(),
                };
                break;
            }
        };
        let (theta, dtheta, phi) = split(&y);
        let phi = bounds.map_or(phi, |b| phi.sup(&b.lower).inf(&b.upper));
        let e = recorder.log(t, (&theta, &dtheta), &theta, &dtheta, &tau, &phi);
        if let Some(limit) = options.abort_error {
            if e > limit {
                outcome = Outcome::Failed {
                    t,
                    reason: format!("‖e‖ = {e:.3} m exceeded {limit} m"),
                };
                break;
            }
        }
    }
    RunResult {
        samples: recorder.samples,
        outcome,
        control_evaluations: evaluations,
        ode_stats: ode.stats,
        wall_seconds: 0.0,
        supervision: None,
    }
}

/// The projection of φ̂̇ onto the box in continuous time: a component that would carry φ̂ out
/// through a face it is on (or beyond) is set to zero.
///
/// Why it keeps the paper's argument: with φ̃ = φ − φ̂ and the unprojected law φ̂̇ = ΓYᵀr the
/// parameter term of V̇₂ cancels. Zeroing component i leaves φ̃ᵢ(Yᵀr)ᵢ in V̇₂. At the upper face
/// φ̂ᵢ = uᵢ ≥ φᵢ, so φ̃ᵢ ≤ 0, and the rate pointed out, (Yᵀr)ᵢ > 0 (Γ diagonal, positive): the
/// leftover is ≤ 0. At the lower face both signs flip. So V̇₂ is no larger than without the
/// projection, provided the true φ is inside the box; and ‖φ̂‖ stays bounded whatever the
/// noise does (the drift remedy). The sampled-data path (`Controller::step`) clips φ̂ after the
/// Euler update instead, which is the same operator to first order in T_s.
pub fn project_rate(
    rate: &mut ParameterVector<f64>,
    phi: &ParameterVector<f64>,
    bounds: &controller_core::ParameterBounds<f64>,
) {
    for i in 0..rate.len() {
        if (phi[i] >= bounds.upper[i] && rate[i] > 0.0) || (phi[i] <= bounds.lower[i] && rate[i] < 0.0) {
            rate[i] = 0.0;
        }
    }
}

/// The sensor of the sampled-data loop: Gaussian noise and encoder quantisation.
struct Sensor {
    rng: rand::rngs::Xoshiro256PlusPlus,
    theta: Option<Normal<f64>>,
    dtheta: Option<Normal<f64>>,
    quantum: Option<f64>,
}

impl Sensor {
    fn new(noise: Option<&NoiseSpec>) -> Self {
        let normal = |s: f64| (s > 0.0).then(|| Normal::new(0.0, s).ok()).flatten();
        Self {
            rng: rand::rngs::Xoshiro256PlusPlus::seed_from_u64(noise.map_or(0, |n| n.seed)),
            theta: noise.and_then(|n| normal(n.theta_std)),
            dtheta: noise.and_then(|n| normal(n.dtheta_std)),
            quantum: noise
                .and_then(|n| n.encoder_bits)
                .map(|b| std::f64::consts::TAU / (1u64 << b) as f64),
        }
    }

    fn measure(&mut self, theta: &Vector3<f64>, dtheta: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let mut th = *theta;
        let mut dth = *dtheta;
        if let Some(n) = &self.theta {
            th = th.map(|v| v + n.sample(&mut self.rng));
        }
        if let Some(q) = self.quantum {
            th = th.map(|v| (v / q).round() * q);
        }
        if let Some(n) = &self.dtheta {
            dth = dth.map(|v| v + n.sample(&mut self.rng));
        }
        (th, dth)
    }
}

#[allow(clippy::too_many_arguments)]
fn run_sampled(
    scenario: &Scenario,
    built: &Built,
    mut controller: Ctrl,
    mut recorder: Recorder<'_>,
    (theta0, dtheta0): (Vector3<f64>, Vector3<f64>),
    (ts, max_substep, delay_samples): (f64, f64, u32),
    options: RunOptions,
    mut monitor: Option<Monitor>,
) -> RunResult {
    let rate_hz = 1.0 / ts;
    let mut background = controller.composite_background();
    let mut plant = built.plant;
    let mut injector = Injector::new(scenario.faults.as_ref(), rate_hz);
    let mut measured = theta0;
    let mut measured_rate = dtheta0;
    let mut pending = Vector3::zeros();
    let dt_out = scenario.output_period;
    let n_ticks = (scenario.duration * rate_hz).round() as u64;
    let t_end = scenario.duration;
    let mut sensor = Sensor::new(scenario.noise.as_ref());
    let mut y = SVector::<f64, 6>::zeros();
    y.fixed_rows_mut::<3>(0).copy_from(&theta0);
    y.fixed_rows_mut::<3>(3).copy_from(&dtheta0);
    let mut next_out = 0u64;
    let mut outcome = Outcome::Completed;
    let mut steps = 0u64;
    let mut tau = Vector3::zeros();
    let out_time = |j: u64| grid_time(j, dt_out);
    // A held brake: the arm does not move.
    let integrate =
        |plant: &Plant<f64>, y: &SVector<f64, 6>, t0: f64, t1: f64, tau: &Vector3<f64>, held: bool| {
            if held {
                let mut still = *y;
                still.fixed_rows_mut::<3>(3).fill(0.0);
                return Ok(still);
            }
            let n = ((t1 - t0) / max_substep - 1e-9).ceil().max(1.0) as u32;
            plant.advance(t0, y, t1 - t0, n, |_| *tau)
        };
    'ticks: for k in 0..=n_ticks {
        let t_k = grid_time(k, ts);
        let theta = y.fixed_rows::<3>(0).into_owned();
        let dtheta = y.fixed_rows::<3>(3).into_owned();
        let phi_k = *controller.parameters();
        if k < n_ticks || k == 0 {
            let (mt, mdt) = sensor.measure(&theta, &dtheta);
            let (mt, mdt, faults) = injector.apply(k, mt, mdt);
            measured = mt;
            measured_rate = mdt;
            if faults.payload_now {
                if let Some(mass) = injector.payload_mass() {
                    plant.add_tip_payload(mass);
                    recorder.plant = plant;
                    recorder.true_phi = plant.params.to_vector();
                }
            }
            // A running reaction replaces the controller's torque.
            let reaction = if faults.skip_step {
                None
            } else {
                monitor.as_mut().and_then(|m| m.command(k, &mt, &mdt, &phi_k))
            };
            let result = if faults.skip_step {
                // Missed deadline: the previous τ stays on the drive, φ̂ is not updated.
                Ok(None)
            } else if let Some(torque) = reaction {
                Ok(Some(torque))
            } else {
                steps += 1;
                // Split composite adaptation: the background's block, if one closed, served
                // before the next tick (as a background task that keeps up would).
                controller
                    .step_at(&mt, &mdt, t_k, &built.trajectory)
                    .and_then(|out| {
                        if let Some(b) = background.as_mut() {
                            controller.serve_background(b)?;
                        }
                        Ok(Some(out.torque))
                    })
            };
            match result {
                Ok(None) => {}
                Ok(Some(torque)) if delay_samples == 0 => tau = torque,
                Ok(Some(torque)) => {
                    // One period of computational delay: τₖ is applied at t_{k+1}.
                    tau = pending;
                    pending = torque;
                }
                Err(e) => {
                    outcome = Outcome::Failed {
                        t: t_k,
                        reason: SimFailure::Controller(e).to_string(),
                    };
                    break;
                }
            }
            if let Some(m) = monitor.as_mut() {
                let report = plant.report(t_k, &theta, &dtheta, &tau);
                let truth = Truth {
                    t: t_k,
                    tip: report.tip_position,
                    desired: built.trajectory.sample(t_k).position,
                    velocity: dtheta,
                    contact_force: plant.faults.wall.map(|_| report.contact.force),
                    penetration: report.contact.penetration,
                };
                m.observe(k, &mt, &mdt, &tau, &phi_k, &truth);
                recorder.supervision = (m.change(), m.state());
            }
        }
        let held = monitor.as_ref().is_some_and(Monitor::held);
        // Outputs in [t_k, t_{k+1}) (and the final one at t_end).
        let t_next = if k < n_ticks { grid_time(k + 1, ts) } else { t_end };
        let mut t = t_k;
        let mut state = y;
        while out_time(next_out) < t_next - 1e-12 || (k == n_ticks && out_time(next_out) <= t_end + 1e-12) {
            let t_o = out_time(next_out).max(t);
            if t_o > t {
                match integrate(&plant, &state, t, t_o, &tau, held) {
                    Ok(s) => state = s,
                    Err(_) => {
                        outcome = Outcome::Failed {
                            t,
                            reason: SimFailure::Plant.to_string(),
                        };
                        break 'ticks;
                    }
                }
                t = t_o;
            }
            let phi = if t == t_k { phi_k } else { *controller.parameters() };
            let th = state.fixed_rows::<3>(0).into_owned();
            let dth = state.fixed_rows::<3>(3).into_owned();
            let e = recorder.log(t, (&measured, &measured_rate), &th, &dth, &tau, &phi);
            next_out += 1;
            if let Some(limit) = options.abort_error {
                if e > limit || !e.is_finite() {
                    outcome = Outcome::Failed {
                        t,
                        reason: format!("‖e‖ = {e:.3} m exceeded {limit} m"),
                    };
                    break 'ticks;
                }
            }
            if k == n_ticks && out_time(next_out) > t_end + 1e-12 {
                break;
            }
        }
        if k == n_ticks {
            break;
        }
        if t_next > t {
            match integrate(&plant, &state, t, t_next, &tau, held) {
                Ok(s) => state = s,
                Err(_) => {
                    outcome = Outcome::Failed {
                        t,
                        reason: SimFailure::Plant.to_string(),
                    };
                    break;
                }
            }
        }
        y = state;
        if !y.iter().all(|v| v.is_finite()) {
            outcome = Outcome::Failed {
                t: t_next,
                reason: "non-finite plant state".into(),
            };
            break;
        }
    }
    RunResult {
        samples: recorder.samples,
        outcome,
        control_evaluations: steps,
        ode_stats: OdeStats::default(),
        wall_seconds: 0.0,
        supervision: monitor.map(|m| {
            SupervisorMetrics::from_record(&m.record, m.threshold(), scenario.faults.as_ref(), rate_hz)
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::load;

    fn short(name: &str, duration: f64) -> Scenario {
        let mut s = load(name).unwrap_or_else(|e| panic!("{e}"));
        s.duration = duration;
        s
    }

    fn final_state(s: &Scenario) -> Sample {
        let r = run(s, RunOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.outcome, Outcome::Completed);
        *r.samples.last().unwrap_or_else(|| panic!("no samples"))
    }

    fn distance(a: &Sample, b: &Sample) -> f64 {
        let d: f64 = (0..3)
            .map(|i| (a.theta[i] - b.theta[i]).powi(2) + (a.dtheta[i] - b.dtheta[i]).powi(2))
            .sum();
        d.sqrt()
    }

    #[test]
    fn continuous_time_result_converges_as_the_tolerance_tightens() {
        let mut s = short("paper-set2", 3.0);
        let mut at = |tol: f64| {
            s.simulation = SimulationSpec::Continuous {
                rtol: tol,
                atol: tol * 0.1,
            };
            final_state(&s)
        };
        let reference = at(1e-12);
        let (coarse, fine) = (at(1e-6), at(1e-9));
        let (d_coarse, d_fine) = (distance(&coarse, &reference), distance(&fine, &reference));
        assert!(d_fine < 1e-6, "tol 1e-9 is {d_fine} from tol 1e-12");
        assert!(d_fine < d_coarse / 10.0, "{d_coarse} → {d_fine}");
    }

    #[test]
    fn sampled_data_approaches_continuous_time_as_the_rate_grows() {
        let s = short("paper-set2", 3.0);
        let reference = final_state(&s);
        let sampled = |rate: f64| distance(&final_state(&crate::stability::at_rate(&s, rate)), &reference);
        let (d5, d20) = (sampled(5_000.0), sampled(20_000.0));
        // Zero-order hold and Euler adaptation are first-order in T_s.
        assert!(d20 < d5 / 2.5, "{d5} → {d20}");
        assert!(d20 < 1e-2, "{d20}");
    }

    #[test]
    fn every_builtin_scenario_runs() {
        for (name, _) in crate::scenario::BUILTIN {
            let s = short(name, 0.2);
            let r = run(&s, RunOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(r.outcome, Outcome::Completed, "{name}");
            let expected = (0.2 / s.output_period).round() as usize + 1;
            assert_eq!(r.samples.len(), expected, "{name}");
            assert!(
                r.samples.iter().all(|x| x.tau.iter().all(|t| t.is_finite())),
                "{name}"
            );
        }
    }

    #[test]
    fn horizontal_runs_adapt_exactly_the_nine_parameters_of_the_paper() {
        let r = run(&short("paper-set2-horizontal", 2.0), RunOptions::default())
            .unwrap_or_else(|e| panic!("{e}"));
        let last = r.samples.last().unwrap_or_else(|| panic!("no samples"));
        assert!(last.phihat[..9].iter().all(|v| *v != 0.0), "{:?}", last.phihat);
        assert!(last.phihat[9..].iter().all(|v| *v == 0.0), "{:?}", last.phihat);
    }

    #[test]
    fn sampled_log_hits_the_output_grid_at_any_rate() {
        let s = crate::stability::at_rate(&short("paper-set2", 0.02), 1234.0);
        let r = run(&s, RunOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.samples.len(), 21);
        for (j, x) in r.samples.iter().enumerate() {
            assert!((x.t - j as f64 * 1e-3).abs() < 1e-12, "{} vs {j} ms", x.t);
        }
        assert_eq!(r.control_evaluations, (0.02f64 * 1234.0).round() as u64);
    }

    #[test]
    fn noise_and_quantisation_are_reproducible_and_change_the_run() {
        let mut s = short("paper-set2-sampled-10k", 0.5);
        let clean = final_state(&s);
        s.noise = Some(NoiseSpec {
            theta_std: 0.0,
            dtheta_std: 1e-3,
            encoder_bits: Some(14),
            seed: 7,
        });
        let (a, b) = (final_state(&s), final_state(&s));
        assert_eq!(a, b, "same seed, same run");
        assert!(distance(&a, &clean) > 0.0);
    }
    #[test]
    fn projection_acts_alike_in_continuous_time_and_sampled_data() {
        // An upper bound below the value â₁ reaches (→ 2.56): the projected runs must sit on
        // it at 3 s, agree with each other across modes, and differ from the unprojected run.
        let mut s = short("paper-set2", 3.0);
        let mut upper = [10.0; 12];
        upper[9] = 1.5;
        let mut lower = [-10.0; 12];
        lower[6] = -0.5;
        let bounds = |s: &mut Scenario, b: Option<controller_core::ParameterBounds<f64>>| match &mut s
            .controller
            .model
        {
            controller_core::ModelKnowledge::Adaptive(a) => a.bounds = b,
            _ => panic!("paper-set2 is adaptive"),
        };
        bounds(
            &mut s,
            Some(controller_core::ParameterBounds {
                lower: ParameterVector::from(lower),
                upper: ParameterVector::from(upper),
            }),
        );
        let continuous = final_state(&s);
        let discrete = final_state(&crate::stability::at_rate(&s, 20_000.0));
        let mut free = s.clone();
        bounds(&mut free, None);
        let unprojected = final_state(&free);
        for x in [&continuous, &discrete] {
            assert!((x.phihat[9] - 1.5).abs() < 1e-9, "â₁ = {}", x.phihat[9]);
            assert!(x.phihat[6] >= -0.5, "f̂_d1 = {}", x.phihat[6]);
        }
        let (d_modes, d_free) = (
            distance(&continuous, &discrete),
            distance(&continuous, &unprojected),
        );
        assert!(
            d_modes < d_free / 10.0,
            "modes {d_modes}, projected vs not {d_free}"
        );
    }
}
