//! What the bench measures: the machines, the functions (report key, firmware symbol, what
//! it is), the steps and supervision ticks the hidden-cost checks apply to, and the speed and
//! supervision goals.

/// A QEMU machine the bench firmware runs on.
pub struct Machine {
    /// Key in `cortex-m.json` and the tracker file.
    pub key: &'static str,
    /// QEMU `-M` name.
    pub qemu: &'static str,
    /// Column heading.
    pub name: &'static str,
}

/// A measured function.
pub struct Function {
    /// Report key (the firmware's `case` name; `_damped` for the damping-zone state).
    pub key: &'static str,
    /// The firmware's `#[no_mangle]` wrapper.
    pub symbol: &'static str,
    /// What it measures, for the report.
    pub what: &'static str,
}

/// An instruction and stack goal (M4F).
pub struct Goal {
    pub key: &'static str,
    pub instructions: u64,
    pub stack_bytes: Option<u64>,
}

pub const MACHINES: [Machine; 2] = [
    Machine {
        key: "cortex-m4f",
        qemu: "mps2-an386",
        name: "Cortex-M4F (mps2-an386)",
    },
    Machine {
        key: "cortex-m7",
        qemu: "mps2-an500",
        name: "Cortex-M7 (mps2-an500)",
    },
];

const fn f(key: &'static str, symbol: &'static str, what: &'static str) -> Function {
    Function { key, symbol, what }
}

/// Every key must be in the JSON.
pub const FUNCTIONS: [Function; 45] = [
    f(
        "joint_trig",
        "bench_joint_trig",
        "sin/cos of the three joint angles (`JointTrig::new`)",
    ),
    f(
        "joint_trig_libm",
        "bench_joint_trig_libm",
        "the same with the `libm` crate's `sinf`/`cosf` (lever comparison)",
    ),
    f(
        "joint_trig_micromath",
        "bench_joint_trig_micromath",
        "the same with `micromath`'s `sin`/`cos` (lever comparison; max error 1.1e-3)",
    ),
    f(
        "kinematics",
        "bench_kinematics",
        "kinematics + Jacobian + J̇ (`Kinematics::new`)",
    ),
    f(
        "pseudo_inverse",
        "bench_pseudo_inverse",
        "pseudo-inverse + projector applied to J_sᵀ (`PseudoInverse::new` + `project`)",
    ),
    f(
        "pseudo_inverse_projector_matrix",
        "bench_pseudo_inverse_projector_matrix",
        "pseudo-inverse + projector formed as a 3×3 matrix (`new` + `projector`)",
    ),
    f(
        "regressor",
        "bench_regressor",
        "regressor + Yφ + Yᵀr (`Regressor::new`, `times`, `transpose_times`)",
    ),
    f(
        "control_law",
        "bench_control_law",
        "the pure law, adaptive with sub-task (`control::law::evaluate`)",
    ),
    f(
        "emk_step",
        "bench_emk_step",
        "exact-model `Controller::step`, sub-task θ₂ → 1 (asymptotic law)",
    ),
    f(
        "emk_step_no_subtask",
        "bench_emk_step_no_subtask",
        "exact-model `Controller::step`, `NullSpaceLaw::None`",
    ),
    f(
        "adaptive_step",
        "bench_adaptive_step",
        "adaptive `Controller::step` (`paper_adaptive(1e-4)`), sub-task θ₂ → 1",
    ),
    f(
        "adaptive_step_no_subtask",
        "bench_adaptive_step_no_subtask",
        "adaptive `Controller::step`, `NullSpaceLaw::None`",
    ),
    f(
        "filtered_regressor",
        "bench_filtered_regressor",
        "one tick of the 3×12 filtered regressor W[τ] = Y_f φ (`FilteredRegressor::update`, with its own \
         sin/cos of θ)",
    ),
    f(
        "compact_filter",
        "bench_compact_filter",
        "one tick of the same in its 15 filtered scalars (`CompactFilter::stage` + `commit`, the step's \
         sin/cos shared): what composite adaptation runs",
    ),
    f(
        "rls_update",
        "bench_rls_update",
        "one recursive-least-squares update on Y_f, W[τ] (`RecursiveLeastSquares::update`, 12×12)",
    ),
    f(
        "composite_step",
        "bench_composite_step",
        "adaptive `Controller::step` with composite adaptation (`Composite`, κ = 0.1), filter settled, on a \
         filter tick, sub-task θ₂ → 1",
    ),
    f(
        "composite_predict_step",
        "bench_composite_predict_step",
        "`composite_step` on a prediction tick (the ticks alternate: filter tick, prediction tick)",
    ),
    f(
        "composite_ls_step",
        "bench_composite_ls_step",
        "adaptive `Controller::step` with composite adaptation's least-squares gain (κ = 1, memory 2 s), on a \
         filter tick: φ̂ += T_s P Yᵀr (12×12 P), the signals filtered",
    ),
    f(
        "composite_ls_update_step",
        "bench_composite_ls_update_step",
        "`composite_ls_step` on a prediction tick: φ̂ += T_s P Yᵀr, then the measurement update of P and φ̂ \
         (three rank-one updates, bounded-gain forgetting)",
    ),
    f(
        "composite_split_step",
        "bench_composite_split_step",
        "adaptive `Controller::step` with split composite adaptation (least-squares gain, update in a \
         background task every N = 10 ticks), inside a block: the sums of the fifteen filter signals, τ and Yᵀr",
    ),
    f(
        "composite_split_close_step",
        "bench_composite_split_close_step",
        "`composite_split_step` on the tick that closes a block (handed over, the next one opened)",
    ),
    f(
        "composite_background",
        "bench_composite_background",
        "the background task's job per block of `composite_split_step`: take the block, process it (block \
         filter, φ̂ += T_s P ΣYᵀr, the least-squares measurement update), apply the increment",
    ),
    f(
        "servo_loop_iteration",
        "bench_servo_loop_iteration",
        "firmware-example's whole servo-loop iteration (`ServoLoop::tick_timed`: 3 AS5047P reads, \
         observers, trajectory, step, 3 motor outputs) over in-memory SPI/PWM/pins, 10 kHz",
    ),
    f(
        "servo_loop_iteration_supervised",
        "bench_servo_loop_iteration_supervised",
        "`servo_loop_iteration` with the board's supervisor (momentum observer, residual, limits, \
         frozen-reading check) after the outputs",
    ),
    f(
        "emk_step_damped",
        "bench_emk_step",
        "`emk_step` in the damping zone (θ = (0.3, 0.05, 0.04), det JJᵀ < ε)",
    ),
    f(
        "emk_step_no_subtask_damped",
        "bench_emk_step_no_subtask",
        "`emk_step_no_subtask` in the damping zone",
    ),
    f(
        "adaptive_step_damped",
        "bench_adaptive_step",
        "`adaptive_step` in the damping zone",
    ),
    f(
        "adaptive_step_no_subtask_damped",
        "bench_adaptive_step_no_subtask",
        "`adaptive_step_no_subtask` in the damping zone",
    ),
    f(
        "composite_predict_step_damped",
        "bench_composite_predict_step",
        "`composite_predict_step` in the damping zone",
    ),
    f(
        "composite_step_damped",
        "bench_composite_step",
        "`composite_step` in the damping zone",
    ),
    f(
        "composite_ls_step_damped",
        "bench_composite_ls_step",
        "`composite_ls_step` in the damping zone",
    ),
    f(
        "composite_ls_update_step_damped",
        "bench_composite_ls_update_step",
        "`composite_ls_update_step` in the damping zone",
    ),
    f(
        "composite_split_step_damped",
        "bench_composite_split_step",
        "`composite_split_step` in the damping zone",
    ),
    f(
        "composite_split_close_step_damped",
        "bench_composite_split_close_step",
        "`composite_split_close_step` in the damping zone",
    ),
    f(
        "servo_loop_iteration_damped",
        "bench_servo_loop_iteration",
        "`servo_loop_iteration` in the damping zone",
    ),
    f(
        "servo_loop_iteration_supervised_damped",
        "bench_servo_loop_iteration_supervised",
        "`servo_loop_iteration_supervised` in the damping zone",
    ),
    f(
        "supervisor_tick",
        "bench_supervisor_tick",
        "observer + supervisor, one quiet tick (`Supervisor::tick`: armed, no event)",
    ),
    f(
        "supervisor_tick_arming",
        "bench_supervisor_tick_arming",
        "the same within the arming time (or a load's settle time): residual events not armed",
    ),
    f(
        "supervisor_tick_loaded",
        "bench_supervisor_tick_loaded",
        "the same with a detected load taken into the observer's model",
    ),
    f(
        "supervisor_tick_event",
        "bench_supervisor_tick_event",
        "the tick a detection fires (a push on joint 3): debounce full, change classified",
    ),
    f(
        "supervisor_tick_load_taken_in",
        "bench_supervisor_tick_load_taken_in",
        "the tick a detected load is fitted and taken into the model (p̂ re-seeded)",
    ),
    f(
        "momentum_observer",
        "bench_momentum_observer",
        "the generalized-momentum observer alone (`MomentumObserver::update`)",
    ),
    f(
        "reaction_reflex",
        "bench_reaction_reflex",
        "`Reactions::tick`, collision reflex retracting (G − Dθ̇ + κd)",
    ),
    f(
        "reaction_stop1",
        "bench_reaction_stop1",
        "`Reactions::tick`, Stop1 decelerating (ramp, G + PD)",
    ),
    f(
        "reaction_sensor_stop",
        "bench_reaction_sensor_stop",
        "`Reactions::tick`, Stop1 without the θ₂ sensor (its held angle's sin/cos recomputed)",
    ),
];

/// The step functions that must reach neither f64 soft-float code nor a panic.
pub const STEP_KEYS: [&str; 11] = [
    "emk_step",
    "emk_step_no_subtask",
    "adaptive_step",
    "adaptive_step_no_subtask",
    "composite_step",
    "composite_predict_step",
    "composite_ls_step",
    "composite_ls_update_step",
    "composite_split_step",
    "composite_split_close_step",
    "composite_background",
];

/// The supervision functions , in report order; the hidden-cost checks apply to
/// them as to the steps.
pub const SUPERVISION_KEYS: [&str; 9] = [
    "supervisor_tick",
    "supervisor_tick_arming",
    "supervisor_tick_loaded",
    "supervisor_tick_event",
    "supervisor_tick_load_taken_in",
    "momentum_observer",
    "reaction_reflex",
    "reaction_stop1",
    "reaction_sensor_stop",
];

/// Every function that must reach neither f64 soft-float code nor a panic.
pub fn checked_keys() -> impl Iterator<Item = &'static str> {
    STEP_KEYS.into_iter().chain(SUPERVISION_KEYS)
}

/// The supervision goal (M4F): observer + supervisor per tick without an event (armed or not,
/// with or without a load in the model), and the state carried from tick to tick.
pub const SUPERVISION_GOAL: SupervisionGoal = SupervisionGoal {
    keys: [
        "supervisor_tick",
        "supervisor_tick_arming",
        "supervisor_tick_loaded",
    ],
    instructions: 200,
    state_bytes: 64,
};

/// The composite goal (M4F): the composite adaptive step (the worse of its two kinds of tick) at
/// most this many times the plain adaptive step, at the same states (`_damped` against
/// `_damped`). Judged on the form the committed scenarios run (the split law: its servo tick);
/// the per-tick forms are reported beside it.
pub const COMPOSITE_GOAL: CompositeGoal = CompositeGoal {
    forms: [
        CompositeForm {
            name: "gain Γ, in the servo tick",
            plain: ["adaptive_step", "adaptive_step_damped"],
            composite: [
                ["composite_step", "composite_predict_step"],
                ["composite_step_damped", "composite_predict_step_damped"],
            ],
            judged: false,
        },
        CompositeForm {
            name: "least-squares gain, in the servo tick",
            plain: ["adaptive_step", "adaptive_step_damped"],
            composite: [
                ["composite_ls_step", "composite_ls_update_step"],
                ["composite_ls_step_damped", "composite_ls_update_step_damped"],
            ],
            judged: false,
        },
        CompositeForm {
            name: "least-squares gain, split (committed scenarios): servo tick",
            plain: ["adaptive_step", "adaptive_step_damped"],
            composite: [
                ["composite_split_step", "composite_split_close_step"],
                ["composite_split_step_damped", "composite_split_close_step_damped"],
            ],
            judged: true,
        },
    ],
    ratio: 1.3,
    background: "composite_background",
    background_ticks: 10,
};

/// The composite step's forms against the plain step, the allowed ratio, and the split law's
/// background job (reported per servo tick on average).
pub struct CompositeGoal {
    pub forms: [CompositeForm; 3],
    pub ratio: f64,
    pub background: &'static str,
    /// N of the measured split law (the firmware's `BENCH_SPLIT_TICKS`).
    pub background_ticks: u64,
}

/// One form of the composite law: its two kinds of tick at the regular and the damped state.
pub struct CompositeForm {
    pub name: &'static str,
    pub plain: [&'static str; 2],
    pub composite: [[&'static str; 2]; 2],
    /// Whether the goal is judged on this form.
    pub judged: bool,
}

/// An instruction and state goal (M4F).
pub struct SupervisionGoal {
    pub keys: [&'static str; 3],
    pub instructions: u64,
    pub state_bytes: u64,
}

/// The speed goals (M4F): instructions at most, stack at most (`None`: no stack goal). The
/// damped steps' goal is not to get slower than before the augmented-Jacobian formulation.
pub const GOALS: [Goal; 6] = [
    Goal {
        key: "adaptive_step",
        instructions: 480,
        stack_bytes: Some(160),
    },
    Goal {
        key: "emk_step",
        instructions: 380,
        stack_bytes: Some(160),
    },
    Goal {
        key: "adaptive_step_no_subtask",
        instructions: 520,
        stack_bytes: Some(160),
    },
    Goal {
        key: "servo_loop_iteration",
        instructions: 1200,
        stack_bytes: None,
    },
    Goal {
        key: "emk_step_damped",
        instructions: 692,
        stack_bytes: Some(160),
    },
    Goal {
        key: "adaptive_step_damped",
        instructions: 840,
        stack_bytes: Some(160),
    },
];

/// Number of benchmark states the issue names (the accuracy goal applies to them); the one
/// after them is the damping-zone state.
pub const REQUIRED_STATES: usize = 3;

/// The report key of a function measured at `state` (the firmware's `report_key`): the
/// steps and the servo loop get `_damped` at the damping-zone state.
pub fn key_at_state(symbol_key: &str, state: usize) -> String {
    let damped = FUNCTIONS.iter().any(|f| f.key == format!("{symbol_key}_damped"));
    if state >= REQUIRED_STATES && damped {
        format!("{symbol_key}_damped")
    } else {
        symbol_key.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn damped_keys_follow_the_firmware() {
        assert_eq!(key_at_state("emk_step", 3), "emk_step_damped");
        assert_eq!(key_at_state("emk_step", 0), "emk_step");
        assert_eq!(key_at_state("pseudo_inverse", 3), "pseudo_inverse");
        assert_eq!(
            key_at_state("servo_loop_iteration", 3),
            "servo_loop_iteration_damped"
        );
    }
}
