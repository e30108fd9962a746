//! Target-only part of the bench firmware.
//!
//! Output protocol (one record per line, parsed by `xtask/src/bench.rs`):
//! `bench <version> counter=<systick|dwt>`, then
//! `cal <name> <t0> <t1> <stack_bytes> <expected_instructions> <expected_stack_bytes>`,
//! `case <function> <state> <t0> <t1> <t0'> <t1'> <stack_bytes>` (two timed runs),
//! `tau <function> <state> <f32 bits ×3> <f64 bits ×3>`, `ram <what> <bytes>`,
//! `const <name> <f32 bits>` (a constant of the core the report quotes), `end`.
//! Counter values are raw: SysTick counts down, DWT CYCCNT counts up.
//!
//! Started with the semihosting argument `profile` (QEMU `-semihosting-config
//! …,arg=cortex-m-bench,arg=profile`), the same binary runs the same sequence, but the
//! harness calls each measured function through [`harness::profile_call`] instead of between
//! counter reads, and skips the stack probe: under QEMU `-singlestep -d exec,nochain` that
//! gives the instruction trace `cargo xtask bench` turns into cycle estimates and the servo
//! loop's breakdown. Being the same binary, the traced code is the measured code (the xtask
//! checks each traced call against the measured count); the printed readings of that run
//! mean nothing.

mod harness;
mod servo;

use controller_core::control::law::{evaluate, Evaluation, LawParameters};
use controller_core::identification::compact_filter::{CompactFilter, CompactSample};
use controller_core::identification::filtered_regressor::{FilteredRegressor, TorqueInput};
use controller_core::identification::recursive_least_squares::{RecursiveLeastSquares, RlsConfig};
use controller_core::linalg::pseudo_inverse::{PseudoInverse, SingularityThresholds};
use controller_core::model::kinematics::Kinematics;
use controller_core::model::regressor::Regressor;
use controller_core::model::trig::JointTrig;
use controller_core::scalar::{SIN_COS_F32_MAX_ERROR, SIN_COS_F32_RANGE};
use controller_core::supervision::{MomentumObserver, Reactions, Supervisor};
use controller_core::{
    AdaptationConfig, Adaptive, Composite, CompositeBackground, CompositeConfig, Controller,
    ControllerConfig, DesiredSample, ParameterLaw, ParameterVector, SplitComposite, StepError, StepOutput,
};
use core::ffi::c_void;
use core::hint::black_box;
use cortex_m_bench::supervision::{
    ObserverBench, ReactionBench, ReactionCase, SupervisorBench, SupervisorCase,
};
use cortex_m_bench::{
    adaptive_estimate, paper_subtask, report_key, BenchState, Controllers, PaperSubTask, StepKind, STATES,
};
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use harness::{Bench, Counter};
use nalgebra::{Matrix3, Vector3};

/// Everything a measured function reads and writes; the functions get a pointer to it so
/// that neither their inputs nor their outputs are visible to the optimiser.
struct Ctx {
    config: ControllerConfig<f32>,
    law: LawParameters<f32>,
    thresholds: SingularityThresholds<f32>,
    null_space: PaperSubTask<f32>,
    theta: Vector3<f32>,
    theta_dot: Vector3<f32>,
    desired: DesiredSample<f32>,
    trig: JointTrig<f32>,
    kin: Kinematics<f32>,
    pinv: PseudoInverse<f32>,
    subtask_jacobian: Vector3<f32>,
    projected: Vector3<f32>,
    projector: Matrix3<f32>,
    eval: Evaluation<f32>,
    phi: ParameterVector<f32>,
    model_torque: Vector3<f32>,
    regressor_t_r: ParameterVector<f32>,
    evaluation_out: Option<Evaluation<f32>>,
    pristine: Controllers<f32>,
    controllers: Controllers<f32>,
    step_out: [Result<StepOutput<f32>, StepError>; 4],
    servo: Option<servo::Servo>,
    servo_out: Option<servo::TickResult>,
    /// The supervised run's (its own field: with the same one the two wrappers would be the
    /// same code, which the linker folds into one symbol, and the profile could not tell them
    /// apart).
    supervised_out: Option<servo::TickResult>,
    /// The supervision cases, one field each (so that each wrapper is its own code).
    supervisor_quiet: SupervisorBench<f32>,
    supervisor_arming: SupervisorBench<f32>,
    supervisor_loaded: SupervisorBench<f32>,
    supervisor_event: SupervisorBench<f32>,
    supervisor_load: SupervisorBench<f32>,
    observer: ObserverBench<f32>,
    reflex: ReactionBench<f32>,
    stop1: ReactionBench<f32>,
    sensor_stop: ReactionBench<f32>,
}

/// The context of the identification benches, apart from [`Ctx`] so that adding
/// them moves none of the other functions' field offsets (an offset past the reach of one
/// load instruction costs an extra instruction). `repr(C)`: the inputs and outputs first, within
/// reach of a single load or store, the large filter and RLS states after them.
#[repr(C)]
struct IdCtx {
    theta: Vector3<f32>,
    theta_dot: Vector3<f32>,
    desired: DesiredSample<f32>,
    trig: JointTrig<f32>,
    held: Vector3<f32>,
    sample: CompactSample<f32>,
    ok: bool,
    composite_out: Result<StepOutput<f32>, StepError>,
    /// The filters and RLS warmed up, the composite controller with its filter settled.
    identification: Identification,
    pristine: Identification,
}

/// # Safety
/// `ctx` must point to the one live [`IdCtx`].
unsafe fn id_ctx<'a>(ctx: *mut c_void) -> &'a mut IdCtx {
    // SAFETY: the harness passes the address of the `IdCtx` owned by `run`, and nothing else
    // touches it during the call.
    unsafe { &mut *ctx.cast::<IdCtx>() }
}

macro_rules! id_bench_fn {
    ($(#[$m:meta])* $name:ident, |$c:ident| $body:block) => {
        $(#[$m])*
        #[no_mangle]
        #[inline(never)]
        unsafe extern "C" fn $name(raw: *mut c_void) {
            // SAFETY: called by the harness with the `IdCtx` pointer.
            let $c = unsafe { id_ctx(raw) };
            $body
        }
    };
}

/// The identification pieces the bench measures, in the state `prepare` restores.
#[derive(Clone)]
struct Identification {
    filter: FilteredRegressor<f32>,
    compact: CompactFilter<f32>,
    rls: RecursiveLeastSquares<f32>,
    /// Settled, its next tick a filter tick (the signals filtered, no prediction term).
    composite: Controller<f32, Composite<f32>, PaperSubTask<f32>>,
    /// The same one tick later: its next tick a prediction tick (the term evaluated).
    composite_predict: Controller<f32, Composite<f32>, PaperSubTask<f32>>,
    /// Composite adaptation with the least-squares gain, settled, its next tick a filter tick
    /// (φ̂ moved by T_s P Yᵀr only).
    composite_ls: Controller<f32, Composite<f32>, PaperSubTask<f32>>,
    /// The same one tick later: its next tick a prediction tick (the measurement update of P, φ̂).
    composite_ls_update: Controller<f32, Composite<f32>, PaperSubTask<f32>>,
    /// Split composite adaptation (least-squares gain, N = `BENCH_SPLIT_TICKS`), one block
    /// served: its next tick inside a block (the sums only).
    split: Controller<f32, SplitComposite<f32>, PaperSubTask<f32>>,
    /// The same N − 1 ticks later: its next tick closes the block.
    split_close: Controller<f32, SplitComposite<f32>, PaperSubTask<f32>>,
    /// The same one tick later, its closed block waiting for the background.
    split_waiting: Controller<f32, SplitComposite<f32>, PaperSubTask<f32>>,
    /// The background with one block processed (its filter settled).
    background: CompositeBackground<f32>,
    /// The torque held over the last period, N·m.
    held: Vector3<f32>,
}

/// λ of the measured composite law: λT = 7 at 10 kHz, so that its filter settles after one
/// tick and the measured step computes the prediction term. The work per tick does not depend
/// on λ (straight-line code; only `settled()` branches), so the count is that of λ = 2 rad/s.
const BENCH_COMPOSITE_BANDWIDTH: f32 = 70_000.0;

/// N of the measured split composite law: the committed scenarios' (1 kHz at 10 kHz).
const BENCH_SPLIT_TICKS: u32 = 10;

/// λ of the measured split law: λ·N·T = 8 > 7, its block filter settled after one block (the
/// same straight-line work as at λ = 5 rad/s, as for `BENCH_COMPOSITE_BANDWIDTH`).
const BENCH_SPLIT_BANDWIDTH: f32 = 8_000.0;

impl Identification {
    fn new(config: &ControllerConfig<f32>) -> Option<Self> {
        let s = STATES.first()?;
        let (theta, theta_dot, desired) = (s.theta(), s.theta_dot(), s.desired());
        let period = config.sample_period;
        let mut filter =
            FilteredRegressor::new(config.geometry, 2.0, period, TorqueInput::HeldOverLastPeriod).ok()?;
        let mut compact = CompactFilter::new(config.geometry.gravity, 2.0, period).ok()?;
        let rls_config = RlsConfig {
            forgetting: 0.9999,
            max_trace: 1e5,
            initial_covariance: ParameterVector::repeat(100.0),
            noise_variance: [1e-2; 3],
        };
        let mut rls = RecursiveLeastSquares::new(rls_config, ParameterVector::zeros()).ok()?;
        let mut law = Composite::new(
            AdaptationConfig::paper(),
            CompositeConfig {
                filter_bandwidth: BENCH_COMPOSITE_BANDWIDTH,
                prediction_weight: 0.1,
                least_squares_gain: None,
                background_ticks: None,
            },
        );
        law.set_parameters(adaptive_estimate()).ok()?;
        let mut composite = Controller::new(*config, law, paper_subtask()).ok()?;
        let mut ls_law = Composite::new(
            AdaptationConfig::composite_prior(),
            CompositeConfig {
                filter_bandwidth: BENCH_COMPOSITE_BANDWIDTH,
                background_ticks: None,
                ..CompositeConfig::least_squares()
            },
        );
        ls_law.set_parameters(adaptive_estimate()).ok()?;
        let mut composite_ls = Controller::new(*config, ls_law, paper_subtask()).ok()?;
        let held = Vector3::new(30.0, 12.0, 2.0);
        // Two ticks: past the start, settled.
        for _ in 0..2 {
            filter.update(&theta, &theta_dot, &held).ok()?;
            compact.stage(&JointTrig::new(&theta), &theta_dot, &held);
            compact.commit();
            rls.update(filter.regressor(), filter.filtered_torque()).ok()?;
            composite.step(&theta, &theta_dot, &desired).ok()?;
            composite_ls.step(&theta, &theta_dot, &desired).ok()?;
        }
        let split_config = CompositeConfig {
            filter_bandwidth: BENCH_SPLIT_BANDWIDTH,
            background_ticks: Some(BENCH_SPLIT_TICKS),
            ..CompositeConfig::least_squares()
        };
        let mut split_law = SplitComposite::new(AdaptationConfig::composite_prior(), split_config);
        split_law.set_parameters(adaptive_estimate()).ok()?;
        let mut background =
            CompositeBackground::new(&AdaptationConfig::composite_prior(), &split_config, config).ok()?;
        let mut split = Controller::new(*config, split_law, paper_subtask()).ok()?;
        // One block (its N-th tick closes it), served.
        for _ in 0..BENCH_SPLIT_TICKS {
            split.step(&theta, &theta_dot, &desired).ok()?;
        }
        let block = split.take_composite_block()?;
        let increment = background.process(&block).ok()?;
        split.apply_composite_increment(&increment).ok()?;
        let mut split_close = split.clone();
        for _ in 1..BENCH_SPLIT_TICKS {
            split_close.step(&theta, &theta_dot, &desired).ok()?;
        }
        // Its next tick is the N-th.
        let mut split_waiting = split_close.clone();
        split_waiting.step(&theta, &theta_dot, &desired).ok()?;
        let split_ticks = split.parameter_law().ticks_in_block() == 0
            && split_close.parameter_law().ticks_in_block() == BENCH_SPLIT_TICKS - 1
            && split_waiting.parameter_law().block_waiting()
            && background.filter().settled();
        let mut composite_predict = composite.clone();
        composite_predict.step(&theta, &theta_dot, &desired).ok()?;
        let mut composite_ls_update = composite_ls.clone();
        composite_ls_update.step(&theta, &theta_dot, &desired).ok()?;
        let filter_tick = composite.parameter_law().filter().is_filter_tick();
        let predict_tick = !composite_predict.parameter_law().filter().is_filter_tick();
        let settled = composite.parameter_law().filter().settled();
        let ls_ticks = composite_ls.parameter_law().filter().is_filter_tick()
            && !composite_ls_update.parameter_law().filter().is_filter_tick();
        (settled && filter_tick && predict_tick && ls_ticks && split_ticks).then_some(Self {
            filter,
            compact,
            rls,
            composite,
            composite_predict,
            composite_ls,
            composite_ls_update,
            split,
            split_close,
            split_waiting,
            background,
            held,
        })
    }
}

/// # Safety
/// `ctx` must point to the one live [`Ctx`].
unsafe fn ctx<'a>(ctx: *mut c_void) -> &'a mut Ctx {
    // SAFETY: the harness passes the address of the `Ctx` owned by `run`, and nothing else
    // touches it during the call.
    unsafe { &mut *ctx.cast::<Ctx>() }
}

macro_rules! bench_fn {
    ($(#[$m:meta])* $name:ident, |$c:ident| $body:block) => {
        $(#[$m])*
        #[no_mangle]
        #[inline(never)]
        unsafe extern "C" fn $name(raw: *mut c_void) {
            // SAFETY: called by the harness with the `Ctx` pointer.
            let $c = unsafe { ctx(raw) };
            $body
        }
    };
}

bench_fn!(
    /// sin/cos of the three joint angles and the angle sums.
    bench_joint_trig, |c| {
        c.trig = black_box(JointTrig::new(black_box(&c.theta)));
    }
);

/// The twelve values of [`JointTrig`] from another `(sin, cos)` of the three joint angles.
#[inline(always)]
fn trig_with(theta: &Vector3<f32>, sin_cos: impl Fn(f32) -> (f32, f32)) -> JointTrig<f32> {
    JointTrig::from_sin_cos(sin_cos(theta.x), sin_cos(theta.y), sin_cos(theta.z))
}

bench_fn!(
    /// The same twelve values with the `libm` crate's `sinf`/`cosf` (the lever the core's
    /// own single-precision kernel replaces).
    bench_joint_trig_libm, |c| {
        c.trig = black_box(trig_with(black_box(&c.theta), |x| (libm::sinf(x), libm::cosf(x))));
    }
);

bench_fn!(
    /// The same twelve values with `micromath`'s approximations (the cheap lever the issue
    /// names; its accuracy is measured by `tests/micromath_accuracy.rs`).
    bench_joint_trig_micromath, |c| {
        use micromath::F32Ext;
        c.trig = black_box(trig_with(black_box(&c.theta), |x| (F32Ext::sin(x), F32Ext::cos(x))));
    }
);

bench_fn!(
    /// x, J and J̇.
    bench_kinematics, |c| {
        c.kin = black_box(Kinematics::new(&c.config.geometry, black_box(&c.trig), black_box(&c.theta_dot)));
    }
);

bench_fn!(
    /// J⁺ (with what d(J⁺)/dt needs) and P J_sᵀ applied as a vector product.
    bench_pseudo_inverse, |c| {
        let p = PseudoInverse::new(black_box(&c.kin), &c.thresholds);
        c.projected = black_box(p.project(&c.kin, black_box(&c.subtask_jacobian)));
        c.pinv = black_box(p);
    }
);

bench_fn!(
    /// J⁺ and the projector P = I − J⁺J formed as a 3×3 matrix.
    bench_pseudo_inverse_projector_matrix, |c| {
        let p = PseudoInverse::new(black_box(&c.kin), &c.thresholds);
        c.projector = black_box(p.projector(&c.kin));
        c.pinv = black_box(p);
    }
);

bench_fn!(
    /// Y (compact), Yφ and Yᵀr.
    bench_regressor, |c| {
        let y = Regressor::new(
            &c.config.geometry,
            black_box(&c.trig),
            black_box(&c.theta_dot),
            black_box(&c.eval.reference.velocity),
            black_box(&c.eval.reference.acceleration),
            c.config.coriolis,
        );
        c.model_torque = black_box(y.times(black_box(&c.phi)));
        c.regressor_t_r = black_box(y.transpose_times(black_box(&c.eval.filtered_error)));
    }
);

bench_fn!(
    /// The pure law (adaptive configuration with sub-task) with its trigonometry, without
    /// input checks or update.
    bench_control_law, |c| {
        let trig = JointTrig::new(black_box(&c.theta));
        c.evaluation_out = black_box(Some(evaluate(
            &c.law,
            &c.null_space,
            black_box(&c.phi),
            &trig,
            black_box(&c.theta),
            black_box(&c.theta_dot),
            black_box(&c.desired),
        )));
    }
);

macro_rules! bench_step {
    ($name:ident, $field:ident, $index:expr) => {
        bench_fn!(
            /// One `Controller::step` (validation, law, clip, φ̂ update). The inputs are read
            /// from and the result written into the context, which the optimiser cannot see
            /// through (the function is called through a pointer from outside), so no
            /// `black_box` copies are needed: the step writes its result in place.
            $name, |c| {
                if let Some(out) = c.step_out.get_mut($index) {
                    *out = c.controllers.$field.step(&c.theta, &c.theta_dot, &c.desired);
                }
            }
        );
    };
}

bench_step!(bench_emk_step, exact, 0);
bench_step!(bench_emk_step_no_subtask, exact_no_subtask, 1);
bench_step!(bench_adaptive_step, adaptive, 2);
bench_step!(bench_adaptive_step_no_subtask, adaptive_no_subtask, 3);

id_bench_fn!(
    /// One tick of the 3×12 filtered regressor (`FilteredRegressor::update`, its own trig).
    bench_filtered_regressor, |c| {
        let i = &mut c.identification;
        c.ok = i.filter.update(&c.theta, &c.theta_dot, &c.held).is_ok();
    }
);

id_bench_fn!(
    /// One tick of the per-tick filter of composite adaptation (`CompactFilter::stage` and
    /// `commit`, sharing the step's trig).
    bench_compact_filter, |c| {
        let i = &mut c.identification;
        i.compact.stage(&c.trig, &c.theta_dot, &c.held);
        i.compact.commit();
        c.sample = *i.compact.latest();
    }
);

id_bench_fn!(
    /// One recursive-least-squares update (12×12, three rank-one updates).
    bench_rls_update, |c| {
        let i = &mut c.identification;
        c.ok = i.rls.update(i.filter.regressor(), i.filter.filtered_torque()).is_ok();
    }
);

id_bench_fn!(
    /// One `Controller::step` with composite adaptation, filter settled, on a filter tick.
    bench_composite_step, |c| {
        c.composite_out = c.identification.composite.step(&c.theta, &c.theta_dot, &c.desired);
    }
);

id_bench_fn!(
    /// The same on a prediction tick (the term −2κY_fᵀ(Y_fφ̂ − W[τ]) evaluated).
    bench_composite_predict_step, |c| {
        c.composite_out = c.identification.composite_predict.step(&c.theta, &c.theta_dot, &c.desired);
    }
);

id_bench_fn!(
    /// One `Controller::step` with composite adaptation's least-squares gain, on a filter tick
    /// (φ̂ += T_s P Yᵀr, the signals filtered).
    bench_composite_ls_step, |c| {
        c.composite_out = c.identification.composite_ls.step(&c.theta, &c.theta_dot, &c.desired);
    }
);

id_bench_fn!(
    /// The same on a prediction tick (φ̂ += T_s P Yᵀr, then the measurement update of P and φ̂).
    bench_composite_ls_update_step, |c| {
        c.composite_out = c.identification.composite_ls_update.step(&c.theta, &c.theta_dot, &c.desired);
    }
);

id_bench_fn!(
    /// One `Controller::step` with split composite adaptation inside a block: the servo tick
    /// sums the fifteen filter signals, τ and Yᵀr.
    bench_composite_split_step, |c| {
        c.composite_out = c.identification.split.step(&c.theta, &c.theta_dot, &c.desired);
    }
);

id_bench_fn!(
    /// The same on the tick that closes a block (the block handed over, the next one opened).
    bench_composite_split_close_step, |c| {
        c.composite_out = c.identification.split_close.step(&c.theta, &c.theta_dot, &c.desired);
    }
);

id_bench_fn!(
    /// The background's job per block: take the closed block, process it (block filter,
    /// φ̂ += T_s P ΣYᵀr, the least-squares measurement update), apply the increment.
    bench_composite_background, |c| {
        let i = &mut c.identification;
        c.ok = match i.split_waiting.take_composite_block() {
            Some(block) => match i.background.process(&block) {
                Ok(increment) => i.split_waiting.apply_composite_increment(&increment).is_ok(),
                Err(_) => false,
            },
            None => false,
        };
    }
);

bench_fn!(
    /// One whole servo-loop iteration of firmware-example (`ServoLoop::tick_timed`), without
    /// the supervisor. The loop writes its report in place (a telemetry task reads it by
    /// reference on the ticks it sends one); the wrapper keeps only whether the tick ran the
    /// controller.
    bench_servo_loop_iteration, |c| {
        if let Some(s) = c.servo.as_mut() {
            c.servo_out = Some(s.tick_timed(servo::now).map(|_| ()));
        }
    }
);

bench_fn!(
    /// The same iteration with the board's supervisor (observer, residual, limits, frozen
    /// check) after the motor outputs.
    bench_servo_loop_iteration_supervised, |c| {
        if let Some(s) = c.servo.as_mut() {
            c.supervised_out = Some(s.tick_timed(servo::now).map(|_| ()));
        }
    }
);

bench_fn!(
    /// One `Supervisor::tick` (observer + supervisor), armed, no event.
    bench_supervisor_tick, |c| { c.supervisor_quiet.tick(); }
);

bench_fn!(
    /// One `Supervisor::tick` within the arming time.
    bench_supervisor_tick_arming, |c| { c.supervisor_arming.tick(); }
);

bench_fn!(
    /// One `Supervisor::tick`, armed, no event, with a load taken into the observer's model.
    bench_supervisor_tick_loaded, |c| { c.supervisor_loaded.tick(); }
);

bench_fn!(
    /// The `Supervisor::tick` on which a detection fires and is classified.
    bench_supervisor_tick_event, |c| { c.supervisor_event.tick(); }
);

bench_fn!(
    /// The `Supervisor::tick` on which a detected load is fitted and taken into the model.
    bench_supervisor_tick_load_taken_in, |c| { c.supervisor_load.tick(); }
);

bench_fn!(
    /// One `MomentumObserver::update` on its own.
    bench_momentum_observer, |c| { c.observer.update(); }
);

bench_fn!(
    /// One `Reactions::tick`: the collision reflex, retracting.
    bench_reaction_reflex, |c| { c.reflex.tick(); }
);

bench_fn!(
    /// One `Reactions::tick`: Stop1, decelerating.
    bench_reaction_stop1, |c| { c.stop1.tick(); }
);

bench_fn!(
    /// One `Reactions::tick`: Stop1 without the θ₂ sensor, decelerating.
    bench_reaction_sensor_stop, |c| { c.sensor_stop.tick(); }
);

/// The supervision cases: report key, entry point, and how its input is prepared at a state
/// (the supervisor's on the tick slot of the state's index).
type Prepare = fn(&mut Ctx, &BenchState, usize) -> Result<(), &'static str>;

const SUPERVISION: [(&str, Bench, Prepare); 9] = [
    ("supervisor_tick", bench_supervisor_tick, |c, s, i| {
        c.supervisor_quiet = SupervisorBench::prepared(s, i as u32, SupervisorCase::Quiet)?;
        Ok(())
    }),
    (
        "supervisor_tick_arming",
        bench_supervisor_tick_arming,
        |c, s, i| {
            c.supervisor_arming = SupervisorBench::prepared(s, i as u32, SupervisorCase::Arming)?;
            Ok(())
        },
    ),
    (
        "supervisor_tick_loaded",
        bench_supervisor_tick_loaded,
        |c, s, i| {
            c.supervisor_loaded = SupervisorBench::prepared(s, i as u32, SupervisorCase::QuietLoaded)?;
            Ok(())
        },
    ),
    ("supervisor_tick_event", bench_supervisor_tick_event, |c, s, i| {
        c.supervisor_event = SupervisorBench::prepared(s, i as u32, SupervisorCase::Event)?;
        Ok(())
    }),
    (
        "supervisor_tick_load_taken_in",
        bench_supervisor_tick_load_taken_in,
        |c, s, i| {
            c.supervisor_load = SupervisorBench::prepared(s, i as u32, SupervisorCase::LoadTakenIn)?;
            Ok(())
        },
    ),
    ("momentum_observer", bench_momentum_observer, |c, s, _| {
        c.observer = ObserverBench::prepared(s)?;
        Ok(())
    }),
    ("reaction_reflex", bench_reaction_reflex, |c, s, _| {
        c.reflex = ReactionBench::prepared(s, ReactionCase::Reflex)?;
        Ok(())
    }),
    ("reaction_stop1", bench_reaction_stop1, |c, s, _| {
        c.stop1 = ReactionBench::prepared(s, ReactionCase::Stop1)?;
        Ok(())
    }),
    ("reaction_sensor_stop", bench_reaction_sensor_stop, |c, s, _| {
        c.sensor_stop = ReactionBench::prepared(s, ReactionCase::SensorStop)?;
        Ok(())
    }),
];

/// Measured functions: report key and entry point.
const BENCHES: [(&str, Bench); 12] = [
    ("joint_trig", bench_joint_trig),
    ("joint_trig_libm", bench_joint_trig_libm),
    ("joint_trig_micromath", bench_joint_trig_micromath),
    ("kinematics", bench_kinematics),
    ("pseudo_inverse", bench_pseudo_inverse),
    (
        "pseudo_inverse_projector_matrix",
        bench_pseudo_inverse_projector_matrix,
    ),
    ("regressor", bench_regressor),
    ("control_law", bench_control_law),
    ("emk_step", bench_emk_step),
    ("emk_step_no_subtask", bench_emk_step_no_subtask),
    ("adaptive_step", bench_adaptive_step),
    ("adaptive_step_no_subtask", bench_adaptive_step_no_subtask),
];

/// The identification benches (their context is [`IdCtx`]).
const ID_BENCHES: [(&str, Bench); 10] = [
    ("filtered_regressor", bench_filtered_regressor),
    ("compact_filter", bench_compact_filter),
    ("rls_update", bench_rls_update),
    ("composite_step", bench_composite_step),
    ("composite_predict_step", bench_composite_predict_step),
    ("composite_ls_step", bench_composite_ls_step),
    ("composite_ls_update_step", bench_composite_ls_update_step),
    ("composite_split_step", bench_composite_split_step),
    ("composite_split_close_step", bench_composite_split_close_step),
    ("composite_background", bench_composite_background),
];

/// Puts the inputs of state `i` into `c` and restores the warmed-up filters and controller.
fn prepare_identification(c: &mut IdCtx, i: usize) {
    let Some(s) = STATES.get(i) else { return };
    c.theta = s.theta();
    c.theta_dot = s.theta_dot();
    c.desired = s.desired();
    c.trig = JointTrig::new(&c.theta);
    c.identification = c.pristine.clone();
}

fn new_id_ctx(config: &ControllerConfig<f32>) -> Option<IdCtx> {
    let s = STATES.first()?;
    let identification = Identification::new(config)?;
    let sample = *identification.compact.latest();
    Some(IdCtx {
        held: identification.held,
        theta: s.theta(),
        theta_dot: s.theta_dot(),
        desired: s.desired(),
        trig: JointTrig::new(&s.theta()),
        pristine: identification.clone(),
        identification,
        composite_out: Err(StepError::Numerical),
        sample,
        ok: true,
    })
}

/// Puts every input of state `i` into `c` and resets the controllers (φ̂ included).
fn prepare(c: &mut Ctx, i: usize) {
    let Some(s) = STATES.get(i) else { return };
    c.theta = s.theta();
    c.theta_dot = s.theta_dot();
    c.desired = s.desired();
    c.trig = JointTrig::new(&c.theta);
    c.kin = Kinematics::new(&c.config.geometry, &c.trig, &c.theta_dot);
    c.pinv = PseudoInverse::new(&c.kin, &c.thresholds);
    c.eval = evaluate(
        &c.law,
        &c.null_space,
        &c.phi,
        &c.trig,
        &c.theta,
        &c.theta_dot,
        &c.desired,
    );
    c.controllers = c.pristine.clone();
}

fn new_ctx() -> Option<Ctx> {
    let config = ControllerConfig::<f32>::paper(1e-4);
    let law = LawParameters::new(&config);
    let thresholds = law.singularity;
    let null_space = paper_subtask::<f32>();
    let phi = adaptive_estimate::<f32>();
    let s = STATES.first()?;
    let (theta, theta_dot, desired) = (s.theta(), s.theta_dot(), s.desired());
    let trig = JointTrig::new(&theta);
    let kin = Kinematics::new(&config.geometry, &trig, &theta_dot);
    let pinv = PseudoInverse::new(&kin, &thresholds);
    let eval = evaluate(&law, &null_space, &phi, &trig, &theta, &theta_dot, &desired);
    let pristine = Controllers::new().ok()?;
    let supervisor = |case| SupervisorBench::prepared(s, 0, case).ok();
    let reaction = |case| ReactionBench::prepared(s, case).ok();
    Some(Ctx {
        config,
        law,
        thresholds,
        null_space,
        theta,
        theta_dot,
        desired,
        trig,
        kin,
        pinv,
        subtask_jacobian: Vector3::y(),
        projected: Vector3::zeros(),
        projector: Matrix3::zeros(),
        eval,
        phi,
        model_torque: Vector3::zeros(),
        regressor_t_r: ParameterVector::zeros(),
        evaluation_out: None,
        controllers: pristine.clone(),
        pristine,
        step_out: [Err(StepError::Numerical); 4],
        servo: None,
        servo_out: None,
        supervised_out: None,
        supervisor_quiet: supervisor(SupervisorCase::Quiet)?,
        supervisor_arming: supervisor(SupervisorCase::Arming)?,
        supervisor_loaded: supervisor(SupervisorCase::QuietLoaded)?,
        supervisor_event: supervisor(SupervisorCase::Event)?,
        supervisor_load: supervisor(SupervisorCase::LoadTakenIn)?,
        observer: ObserverBench::prepared(s).ok()?,
        reflex: reaction(ReactionCase::Reflex)?,
        stop1: reaction(ReactionCase::Stop1)?,
        sensor_stop: reaction(ReactionCase::SensorStop)?,
    })
}

/// Two timed runs and a stack measurement of `function` at state `state`, each after
/// `setup`, printed as one `case` record.
fn measure<C>(
    counter: &Counter,
    c: &mut C,
    raw: *mut c_void,
    (key, function): (&str, Bench),
    state: usize,
    mut setup: impl FnMut(&mut C) -> Result<(), &'static str>,
) -> Result<(), &'static str> {
    setup(c)?;
    let [a0, a1] = counter.timed(function, raw);
    setup(c)?;
    let [b0, b1] = counter.timed(function, raw);
    setup(c)?;
    let stack = harness::stack_high_water(counter, function, raw);
    let (key, suffix) = report_key(key, state);
    hprintln!(
        "case {}{} {} {} {} {} {} {}",
        key,
        suffix,
        state,
        a0,
        a1,
        b0,
        b1,
        stack
    );
    Ok(())
}

/// Whether the semihosting command line asks for the profile run.
fn profile_requested() -> bool {
    let mut buf = [0u8; 64];
    // SAFETY: SYS_GET_CMDLINE writes at most `buf.len() - 1` bytes (NUL-terminated) into `buf`.
    let status = unsafe { cortex_m_semihosting::syscall!(GET_CMDLINE, buf.as_mut_ptr(), buf.len() - 1) };
    status == 0 && buf.split(|b| *b == b' ' || *b == 0).any(|w| w == b"profile")
}

fn run() -> Result<(), &'static str> {
    let counter = Counter::start(profile_requested());
    hprintln!("bench 1 counter={}", counter.name());
    hprintln!(
        "const sin_cos_f32_max_error {:08x}",
        SIN_COS_F32_MAX_ERROR.to_bits()
    );
    hprintln!("const sin_cos_f32_range {:08x}", SIN_COS_F32_RANGE.to_bits());
    for cal in harness::CALIBRATION {
        let [t0, t1] = counter.timed(cal.function, core::ptr::null_mut());
        let stack = harness::stack_high_water(&counter, cal.function, core::ptr::null_mut());
        hprintln!(
            "cal {} {} {} {} {} {}",
            cal.name,
            t0,
            t1,
            stack,
            cal.instructions,
            cal.stack_bytes
        );
    }
    let mut c = new_ctx().ok_or("controller configuration rejected")?;
    let raw = (&raw mut c).cast::<c_void>();
    let mut id = new_id_ctx(&c.config).ok_or("identification configuration rejected")?;
    let raw_id = (&raw mut id).cast::<c_void>();
    for (i, _) in STATES.iter().enumerate() {
        for (key, f) in ID_BENCHES {
            measure(&counter, &mut id, raw_id, (key, f), i, |c| {
                prepare_identification(c, i);
                Ok(())
            })?;
        }
        for (key, f) in BENCHES {
            measure(&counter, &mut c, raw, (key, f), i, |c| {
                prepare(c, i);
                Ok(())
            })?;
        }
        // The servo loop: a fresh, warmed-up loop for each of the three runs.
        let s = STATES.get(i).ok_or("state")?;
        let servo = ("servo_loop_iteration", bench_servo_loop_iteration as Bench);
        measure(&counter, &mut c, raw, servo, i, |c| {
            c.servo = Some(servo::prepared(s, false)?);
            Ok(())
        })?;
        if !matches!(c.servo_out, Some(Ok(_))) {
            return Err("the measured servo tick did not run the controller");
        }
        let supervised = (
            "servo_loop_iteration_supervised",
            bench_servo_loop_iteration_supervised as Bench,
        );
        measure(&counter, &mut c, raw, supervised, i, |c| {
            c.servo = Some(servo::prepared(s, true)?);
            Ok(())
        })?;
        if !matches!(c.supervised_out, Some(Ok(_))) {
            return Err("the measured supervised servo tick did not run the controller");
        }
        if c.servo.as_ref().is_some_and(|s| s.last_event().is_some()) {
            return Err("the supervisor saw an event in the bench's warm-up");
        }
        // Observer, supervisor and reactions (each prepared case is checked on a copy).
        for (key, f, prepare) in SUPERVISION {
            measure(&counter, &mut c, raw, (key, f), i, |c| prepare(c, s, i))?;
        }
        // The f32 torques of the last run against the f64 controller at the same state.
        prepare(&mut c, i);
        for kind in StepKind::ALL {
            let s = STATES.get(i).ok_or("state")?;
            let tau32 = match c.controllers.step(kind, s) {
                Ok(o) => o.torque,
                Err(_) => return Err("f32 step refused a benchmark state"),
            };
            let tau64 = kind
                .controller::<f64>()
                .map_err(|_| "f64 configuration rejected")?
                .step(&s.theta(), &s.theta_dot(), &s.desired())
                .map_err(|_| "f64 step refused a benchmark state")?
                .torque;
            hprintln!(
                "tau {} {} {:08x} {:08x} {:08x} {:016x} {:016x} {:016x}",
                kind.key(),
                i,
                tau32.x.to_bits(),
                tau32.y.to_bits(),
                tau32.z.to_bits(),
                tau64.x.to_bits(),
                tau64.y.to_bits(),
                tau64.z.to_bits()
            );
        }
    }
    for out in &c.step_out {
        if out.is_err() {
            return Err("a measured step was refused");
        }
    }
    if id.composite_out.is_err() || !id.ok {
        return Err("a measured identification update was refused");
    }
    hprintln!(
        "ram controller {}",
        core::mem::size_of::<Controller<f32, Adaptive<f32>, PaperSubTask<f32>>>()
    );
    // What the supervision carries from tick to tick, and the objects with their constants.
    hprintln!("ram supervisor_state {}", Supervisor::<f32>::STATE_BYTES);
    hprintln!("ram supervisor {}", core::mem::size_of::<Supervisor<f32>>());
    hprintln!(
        "ram momentum_observer {}",
        core::mem::size_of::<MomentumObserver<f32>>()
    );
    hprintln!("ram reactions {}", core::mem::size_of::<Reactions<f32>>());
    hprintln!(
        "ram composite_controller {}",
        core::mem::size_of::<Controller<f32, Composite<f32>, PaperSubTask<f32>>>()
    );
    hprintln!(
        "ram split_controller {}",
        core::mem::size_of::<Controller<f32, SplitComposite<f32>, PaperSubTask<f32>>>()
    );
    hprintln!(
        "ram composite_background {}",
        core::mem::size_of::<CompositeBackground<f32>>()
    );
    hprintln!("end");
    Ok(())
}

#[entry]
fn main() -> ! {
    match run() {
        Ok(()) => debug::exit(debug::EXIT_SUCCESS),
        Err(e) => {
            hprintln!("error {}", e);
            debug::exit(debug::EXIT_FAILURE);
        }
    }
    loop {
        cortex_m::asm::wfi();
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    hprintln!("error panic {}", info);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}
