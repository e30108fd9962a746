//! The bench report as data: named structs built once from a measurement, rendered into
//! BENCHMARKS.md by the template and written as `cortex-m.json` (counts per machine) and
//! `benchmark-tracker.json` (github-action-benchmark's `customSmallerIsBetter` format).

use super::catalog::{
    self, checked_keys, COMPOSITE_GOAL, FUNCTIONS, GOALS, MACHINES, REQUIRED_STATES, SUPERVISION_GOAL,
    SUPERVISION_KEYS,
};
use super::cycles::{Estimate, Model, Part, MODEL};
use super::protocol::{relative_error, Run};
use serde::{Deserialize, Serialize, Serializer};
use std::collections::BTreeMap;

/// Instructions and stack of one function on one machine (maximum over the states).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Count {
    pub instructions: u64,
    pub stack_bytes: u64,
}

/// The cycle estimate shown next to a count.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cycles {
    /// From flash at 5 wait states through the ART accelerator.
    pub flash: u64,
    /// With no fetch stall.
    pub zero_wait: u64,
    /// µs at 168 MHz (flash), formatted.
    pub micros: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FunctionRow {
    pub key: String,
    pub what: String,
    /// Per machine, in [`MACHINES`] order; `None`: the firmware did not measure it.
    pub counts: Vec<Option<Count>>,
    /// M4F instructions per state, `a / b / c`.
    pub per_state: String,
    pub missing: Option<String>,
    pub cycles: Option<Cycles>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct GoalRow {
    pub key: String,
    pub instructions: u64,
    pub goal_instructions: u64,
    pub stack_bytes: u64,
    pub goal_stack_bytes: Option<u64>,
    pub met: bool,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AccuracyRow {
    pub key: String,
    /// ‖τ₃₂ − τ₆₄‖∞ / ‖τ₆₄‖∞ at states 1–4, formatted (`-`: not measured).
    pub cells: Vec<String>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Accuracy {
    pub rows: Vec<AccuracyRow>,
    pub worst: String,
    pub worst_met: bool,
    pub damped: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SinCos {
    /// `SIN_COS_F32_MAX_ERROR`, as the firmware printed it.
    pub max_error: String,
    /// `SIN_COS_F32_RANGE`.
    pub range: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SizeRow {
    pub key: String,
    pub flash_bytes: u64,
    pub callees: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Size {
    pub rows: Vec<SizeRow>,
    pub controller_ram: Option<u64>,
    pub text: u64,
    pub rodata: u64,
    pub data: u64,
    pub bss: u64,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SoftFloat {
    pub clean: bool,
    pub firmware_count: usize,
    pub firmware_routines: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PanicRow {
    pub key: String,
    pub paths: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CalibrationRow {
    pub sequence: String,
    pub machine: String,
    pub instructions: u64,
    pub expected_instructions: u64,
    pub stack_bytes: u64,
    pub expected_stack_bytes: u64,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct HostRow {
    pub group: String,
    pub implementation: String,
    /// Mean time per step in ns.
    pub mean_ns: f64,
    pub mean: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Host {
    /// From an earlier `cargo xtask bench` (this one ran with `--no-host`).
    pub stale: bool,
    pub rows: Vec<HostRow>,
}

/// The executed-instruction mix and the cycle estimate of one function (its costliest state).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CycleRow {
    pub key: String,
    pub state: usize,
    pub instructions: u64,
    pub flash: u64,
    pub zero_wait: u64,
    pub micros: String,
    /// The servo rate at which this function alone takes half the processor, kHz.
    pub half_cpu_khz: String,
    pub fpu: u64,
    pub fpu_mac: u64,
    pub fpu_div: u64,
    pub fpu_moves: u64,
    pub loads: u64,
    pub stores: u64,
    pub multiple: u64,
    pub branches_taken: u64,
    pub branches_not_taken: u64,
    pub other: u64,
}

/// One part of the servo-loop iteration.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PartRow {
    pub part: String,
    pub instructions: u64,
    pub share: String,
    /// Cycles (flash estimate) spent in this part.
    pub cycles: u64,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ServoBreakdown {
    /// The state measured (1-based, the one with the most instructions).
    pub state: usize,
    pub total: u64,
    pub total_cycles: u64,
    pub not_step: u64,
    pub rows: Vec<PartRow>,
}

/// The cycle model as the report states it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ModelDoc {
    pub clock_mhz: u32,
    pub wait_states: u32,
    pub pipeline_refill: u32,
    pub fpu_divide: u32,
    pub fpu_multiply_accumulate: u32,
    pub load: u32,
    pub store: u32,
    pub integer_divide: u32,
    pub flash_line_bytes: u32,
    pub instruction_cache_lines: usize,
    pub data_cache_lines: usize,
}

impl From<Model> for ModelDoc {
    fn from(m: Model) -> Self {
        Self {
            clock_mhz: m.clock_mhz.round() as u32,
            wait_states: m.wait_states,
            pipeline_refill: m.pipeline_refill,
            fpu_divide: m.fpu_divide,
            fpu_multiply_accumulate: m.fpu_multiply_accumulate,
            load: m.load,
            store: m.store,
            integer_divide: m.integer_divide,
            flash_line_bytes: m.flash_line_bytes,
            instruction_cache_lines: m.instruction_cache_lines,
            data_cache_lines: m.data_cache_lines,
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MachineName {
    pub key: String,
    pub name: String,
}

/// The supervision goal as measured: the quiet ticks against 200 instructions, the state
/// against 64 B.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SupervisionGoalRow {
    /// The keys the goal applies to, with their M4F maximum: (key, instructions).
    pub ticks: Vec<(String, u64)>,
    pub goal_instructions: u64,
    pub state_bytes: Option<u64>,
    pub goal_state_bytes: u64,
    pub met: bool,
}

/// The supervision section: the observer, supervisor and reaction rows of the
/// counts table, the sizes the firmware printed, the goal.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Supervision {
    pub rows: Vec<FunctionRow>,
    /// `Supervisor::STATE_BYTES` in f32: what is carried from tick to tick.
    pub state_bytes: Option<u64>,
    /// `size_of::<Supervisor<f32>>()`: state and prepared constants.
    pub supervisor_bytes: Option<u64>,
    pub observer_bytes: Option<u64>,
    pub reactions_bytes: Option<u64>,
    pub goal: SupervisionGoalRow,
}

/// The composite goal as measured: composite step / plain adaptive step, at the regular states
/// and in the damping zone, per form.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CompositeGoalRow {
    /// (form, plain key, its M4F maximum, composite key that is worse, its maximum, ratio as
    /// text, judged).
    pub rows: Vec<(String, String, u64, String, u64, String, bool)>,
    pub goal_ratio: f64,
    /// `size_of` of the composite, the split servo half, the background and the plain adaptive
    /// controller (f32, sub-task θ₂).
    pub composite_bytes: Option<u64>,
    pub split_bytes: Option<u64>,
    pub background_bytes: Option<u64>,
    pub plain_bytes: Option<u64>,
    /// The background job per block (M4F maximum), N, and the job per servo tick on average.
    pub background: Option<(u64, u64, u64)>,
    pub met: bool,
}

/// Everything BENCHMARKS.md and the generated README sections show.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    pub commit: String,
    pub machines: Vec<MachineName>,
    pub functions: Vec<FunctionRow>,
    pub goals: Vec<GoalRow>,
    pub accuracy: Accuracy,
    pub sin_cos: SinCos,
    pub size: Size,
    pub soft_float: SoftFloat,
    pub panics: Vec<PanicRow>,
    pub calibration: Vec<CalibrationRow>,
    pub overhead: u64,
    pub host: Option<Host>,
    pub model: ModelDoc,
    pub cycles: Vec<CycleRow>,
    pub servo: Option<ServoBreakdown>,
    pub servo_damped: Option<ServoBreakdown>,
    pub supervision: Supervision,
    pub composite: CompositeGoalRow,
    /// The same iteration with the supervisor.
    pub servo_supervised: Option<ServoBreakdown>,
    /// `firmware-example/cortex-m-bench/LEVERS.md`, verbatim.
    pub levers: String,
}

/// What the ELF analysis found (see `elf.rs`).
#[derive(Clone, Debug, Default)]
pub struct Hidden {
    pub sections: BTreeMap<String, u64>,
    /// Key → (bytes of code reachable, demangled callees that are not inlined, indirect calls).
    pub reachable: BTreeMap<String, (u64, Vec<String>, bool)>,
    /// Key → f64 soft-float routines reachable (must be empty for the steps).
    pub soft_float: BTreeMap<String, Vec<String>>,
    /// The positive control: f64 routines reachable from the firmware's `main`.
    pub soft_float_in_firmware: Vec<String>,
    /// Key → panic entry points reachable (demangled).
    pub panics: BTreeMap<String, Vec<String>>,
}

/// Part → (instructions, cycles) of one traced call.
pub type Parts = BTreeMap<Part, (u64, u64)>;

/// The traced calls, priced: key → state → estimate; and the servo loop's parts.
#[derive(Clone, Debug, Default)]
pub struct Profile {
    pub estimates: BTreeMap<String, BTreeMap<usize, Estimate>>,
    /// Key (`servo_loop_iteration[_damped]`) → state → part → (instructions, cycles).
    pub parts: BTreeMap<String, BTreeMap<usize, Parts>>,
}

/// One machine's validated run.
pub struct MachineRun {
    pub machine: &'static catalog::Machine,
    pub run: Run,
}

pub fn fmt_ns(ns: f64) -> String {
    if ns >= 1000.0 {
        format!("{:.2} µs", ns / 1000.0)
    } else {
        format!("{ns:.1} ns")
    }
}

fn micros(cycles: u64) -> String {
    format!("{:.2}", cycles as f64 / MODEL.clock_mhz)
}

/// Builds the report. `runs` are in [`MACHINES`] order; the first is the M4F.
pub fn build(
    runs: &[MachineRun],
    hidden: &Hidden,
    profile: &Profile,
    host: Option<Host>,
    commit: String,
    levers: String,
) -> Report {
    let first = runs.first().map(|r| &r.run);
    let cycles_of = |key: &str| -> Option<(usize, Estimate)> {
        profile
            .estimates
            .get(key)?
            .iter()
            .max_by_key(|(_, e)| e.cycles_flash)
            .map(|(s, e)| (*s, *e))
    };
    let functions: Vec<FunctionRow> = FUNCTIONS
        .iter()
        .map(|f| {
            let counts: Vec<Option<Count>> = runs
                .iter()
                .map(|r| {
                    r.run.max(f.key).map(|(i, b)| Count {
                        instructions: i,
                        stack_bytes: b,
                    })
                })
                .collect();
            let per_state = first
                .and_then(|r| r.functions.get(f.key))
                .map(|v| {
                    v.iter()
                        .map(|x| x.instructions.to_string())
                        .collect::<Vec<_>>()
                        .join(" / ")
                })
                .unwrap_or_default();
            let missing = counts.iter().all(Option::is_none).then(|| {
                first
                    .and_then(|r| r.missing.iter().find(|m| m.key == f.key).map(|m| m.why.clone()))
                    .unwrap_or_else(|| "not built into the bench firmware".into())
            });
            FunctionRow {
                key: f.key.into(),
                what: f.what.into(),
                counts,
                per_state,
                missing,
                cycles: cycles_of(f.key).map(|(_, e)| Cycles {
                    flash: e.cycles_flash,
                    zero_wait: e.cycles_zero_wait,
                    micros: micros(e.cycles_flash),
                }),
            }
        })
        .collect();
    let goals = GOALS
        .iter()
        .filter_map(|g| {
            let (i, s) = first?.max(g.key)?;
            Some(GoalRow {
                key: g.key.into(),
                instructions: i,
                goal_instructions: g.instructions,
                stack_bytes: s,
                goal_stack_bytes: g.stack_bytes,
                met: i <= g.instructions && g.stack_bytes.is_none_or(|goal| s <= goal),
            })
        })
        .collect();
    let accuracy = accuracy(first);
    let constant = |name: &str, f: &dyn Fn(f32) -> String| {
        first
            .and_then(|r| r.constants.get(name))
            .map(|v| f(*v))
            .unwrap_or_else(|| "(not printed by the firmware)".into())
    };
    let sin_cos = SinCos {
        max_error: constant("sin_cos_f32_max_error", &|v| format!("{v:.1e}")),
        range: constant("sin_cos_f32_range", &|v| format!("{v:.1}")),
    };
    let get = |k: &str| hidden.sections.get(k).copied().unwrap_or(0);
    let size = Size {
        rows: FUNCTIONS
            .iter()
            .filter_map(|f| {
                let (bytes, callees, _) = hidden.reachable.get(f.key)?;
                Some(SizeRow {
                    key: f.key.into(),
                    flash_bytes: *bytes,
                    callees: if callees.is_empty() {
                        "none".into()
                    } else {
                        callees.join(", ")
                    },
                })
            })
            .collect(),
        controller_ram: first.and_then(|r| r.ram.get("controller").copied()),
        text: get(".text"),
        rodata: get(".rodata"),
        data: get(".data"),
        bss: get(".bss"),
    };
    let soft_float = SoftFloat {
        clean: checked_keys().all(|k| hidden.soft_float.get(k).is_some_and(|v| v.is_empty())),
        firmware_count: hidden.soft_float_in_firmware.len(),
        firmware_routines: hidden.soft_float_in_firmware.join(", "),
    };
    let panics = FUNCTIONS
        .iter()
        .filter_map(|f| {
            let p = hidden.panics.get(f.key)?;
            Some(PanicRow {
                key: f.key.into(),
                paths: if p.is_empty() { "none".into() } else { p.join(", ") },
            })
        })
        .collect();
    let calibration = runs
        .iter()
        .flat_map(|r| {
            r.run.calibration.iter().map(|c| CalibrationRow {
                sequence: c.name.clone(),
                machine: r.machine.name.into(),
                instructions: c.instructions,
                expected_instructions: c.expected_instructions,
                stack_bytes: c.stack_bytes,
                expected_stack_bytes: c.expected_stack_bytes,
            })
        })
        .collect();
    let cycles = FUNCTIONS
        .iter()
        .filter_map(|f| {
            let (state, e) = cycles_of(f.key)?;
            let m = e.mix;
            Some(CycleRow {
                key: f.key.into(),
                state: state + 1,
                instructions: e.instructions,
                flash: e.cycles_flash,
                zero_wait: e.cycles_zero_wait,
                micros: micros(e.cycles_flash),
                half_cpu_khz: format!("{:.1}", 0.5e3 * MODEL.clock_mhz / e.cycles_flash.max(1) as f64),
                fpu: m.fpu_arithmetic,
                fpu_mac: m.fpu_multiply_accumulate,
                fpu_div: m.fpu_divide_sqrt,
                fpu_moves: m.fpu_moves,
                loads: m.loads,
                stores: m.stores,
                multiple: m.multiple_transfers,
                branches_taken: m.branches_taken,
                branches_not_taken: m.branches_not_taken,
                other: m.other,
            })
        })
        .collect();
    let supervision = supervision(&functions, first);
    let composite = composite(first);
    Report {
        commit,
        machines: runs
            .iter()
            .map(|r| MachineName {
                key: r.machine.key.into(),
                name: r.machine.name.into(),
            })
            .collect(),
        functions,
        goals,
        accuracy,
        sin_cos,
        size,
        soft_float,
        panics,
        calibration,
        overhead: first.map_or(0, |r| r.overhead),
        host,
        model: MODEL.into(),
        cycles,
        servo: breakdown(profile, "servo_loop_iteration"),
        servo_damped: breakdown(profile, "servo_loop_iteration_damped"),
        supervision,
        composite,
        servo_supervised: breakdown(profile, "servo_loop_iteration_supervised"),
        levers,
    }
}

fn composite(first: Option<&Run>) -> CompositeGoalRow {
    let g = &COMPOSITE_GOAL;
    let max = |k: &str| first.and_then(|r| r.max(k)).map(|m| m.0);
    let rows: Vec<_> = g
        .forms
        .iter()
        .flat_map(|form| form.plain.iter().zip(&form.composite).map(move |p| (form, p)))
        .filter_map(|(form, (plain, keys))| {
            let p = max(plain)?;
            let (key, c) = keys
                .iter()
                .filter_map(|k| Some((*k, max(k)?)))
                .max_by_key(|(_, c)| *c)?;
            Some((
                form.name.to_string(),
                plain.to_string(),
                p,
                key.to_string(),
                c,
                format!("{:.2}", c as f64 / p as f64),
                form.judged,
            ))
        })
        .collect();
    let judged = g.forms.iter().filter(|f| f.judged).count() * 2;
    let judged_rows: Vec<_> = rows.iter().filter(|r| r.6).collect();
    let met = judged_rows.len() == judged
        && judged_rows
            .iter()
            .all(|(_, _, p, _, c, _, _)| (*c as f64) <= g.ratio * *p as f64);
    let ram = |k: &str| first.and_then(|r| r.ram.get(k).copied());
    let n = g.background_ticks;
    CompositeGoalRow {
        rows,
        goal_ratio: g.ratio,
        composite_bytes: ram("composite_controller"),
        split_bytes: ram("split_controller"),
        background_bytes: ram("composite_background"),
        plain_bytes: ram("controller"),
        background: max(g.background).map(|b| (b, n, b.div_ceil(n))),
        met,
    }
}

fn supervision(functions: &[FunctionRow], first: Option<&Run>) -> Supervision {
    let ram = |k: &str| first.and_then(|r| r.ram.get(k).copied());
    let rows: Vec<FunctionRow> = SUPERVISION_KEYS
        .iter()
        .filter_map(|k| functions.iter().find(|f| f.key == *k).cloned())
        .collect();
    let g = &SUPERVISION_GOAL;
    let ticks: Vec<(String, u64)> = g
        .keys
        .iter()
        .filter_map(|k| Some((k.to_string(), first?.max(k)?.0)))
        .collect();
    let state_bytes = ram("supervisor_state");
    let met = ticks.len() == g.keys.len()
        && ticks.iter().all(|(_, i)| *i <= g.instructions)
        && state_bytes.is_some_and(|b| b <= g.state_bytes);
    Supervision {
        rows,
        state_bytes,
        supervisor_bytes: ram("supervisor"),
        observer_bytes: ram("momentum_observer"),
        reactions_bytes: ram("reactions"),
        goal: SupervisionGoalRow {
            ticks,
            goal_instructions: g.instructions,
            state_bytes,
            goal_state_bytes: g.state_bytes,
            met,
        },
    }
}

fn breakdown(profile: &Profile, key: &str) -> Option<ServoBreakdown> {
    let states = profile.parts.get(key)?;
    let (state, parts) = states
        .iter()
        .max_by_key(|(_, p)| p.values().map(|(i, _)| i).sum::<u64>())?;
    let total: u64 = parts.values().map(|(i, _)| i).sum();
    let total_cycles: u64 = parts.values().map(|(_, c)| c).sum();
    let step = parts.get(&Part::Step).map_or(0, |(i, _)| *i);
    Some(ServoBreakdown {
        state: state + 1,
        total,
        total_cycles,
        not_step: total - step,
        rows: Part::ALL
            .iter()
            .filter_map(|p| {
                let (i, c) = parts.get(p)?;
                Some(PartRow {
                    part: p.describe().into(),
                    instructions: *i,
                    share: format!("{:.0} %", 100.0 * *i as f64 / total.max(1) as f64),
                    cycles: *c,
                })
            })
            .collect(),
    })
}

fn accuracy(first: Option<&Run>) -> Accuracy {
    let Some(r) = first else {
        return Accuracy {
            rows: Vec::new(),
            worst: "-".into(),
            worst_met: false,
            damped: "-".into(),
        };
    };
    let mut keys: Vec<&str> = Vec::new();
    for t in &r.torques {
        if !keys.contains(&t.function.as_str()) {
            keys.push(&t.function);
        }
    }
    let rows = keys
        .iter()
        .map(|k| AccuracyRow {
            key: (*k).into(),
            cells: (0..4)
                .map(|st| {
                    r.torques
                        .iter()
                        .find(|t| t.function == *k && t.state == st)
                        .map_or_else(|| "-".into(), |t| format!("{:.1e}", relative_error(t)))
                })
                .collect(),
        })
        .collect();
    let fold = |damped: bool| {
        r.torques
            .iter()
            .filter(|t| (t.state >= REQUIRED_STATES) == damped)
            .map(relative_error)
            .fold(0.0, f64::max)
    };
    let worst = fold(false);
    Accuracy {
        rows,
        worst: format!("{worst:.1e}"),
        worst_met: worst < 1e-4,
        damped: format!("{:.1e}", fold(true)),
    }
}

/// A map serialised in the order given (the report's order, not alphabetical).
struct Ordered<'a, V>(&'a [(String, V)]);

impl<V: Serialize> Serialize for Ordered<'_, V> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_map(self.0.iter().map(|(k, v)| (k, v)))
    }
}

/// `cortex-m.json`: machine → function → {instructions, stack_bytes}, in the firmware's
/// order.
pub fn counts_json(runs: &[MachineRun]) -> Result<String, String> {
    let machines: Vec<(String, Vec<(String, Count)>)> = runs
        .iter()
        .map(|r| {
            let functions = r
                .run
                .order
                .iter()
                .filter_map(|f| {
                    let (i, s) = r.run.max(f)?;
                    Some((
                        f.clone(),
                        Count {
                            instructions: i,
                            stack_bytes: s,
                        },
                    ))
                })
                .collect();
            (r.machine.key.to_string(), functions)
        })
        .collect();
    let ordered: Vec<(String, OrderedOwned)> =
        machines.into_iter().map(|(k, v)| (k, OrderedOwned(v))).collect();
    serde_json::to_string_pretty(&Ordered(&ordered))
        .map(|s| s + "\n")
        .map_err(|e| e.to_string())
}

struct OrderedOwned(Vec<(String, Count)>);

impl Serialize for OrderedOwned {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        Ordered(&self.0).serialize(s)
    }
}

/// One entry of github-action-benchmark's `customSmallerIsBetter` input.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrackerEntry {
    pub name: String,
    pub unit: String,
    pub value: f64,
}

/// The tracker's name of a quantity.
fn tracker_name(machine: &str, key: &str, what: &str) -> String {
    format!("{machine}/{key} {what}")
}

/// The tracker's names of the supervision's sizes (`size_of` on the target, bytes).
const TRACKER_SIZES: [(&str, &str); 4] = [
    ("supervisor state", "supervisor_state"),
    ("supervisor object", "supervisor"),
    ("momentum observer object", "momentum_observer"),
    ("reactions object", "reactions"),
];

/// `benchmark-tracker.json`: every count (instructions and stack per machine), the cycle
/// estimate (M4, flash) and the supervision's sizes, smaller is better.
pub fn tracker(report: &Report) -> Vec<TrackerEntry> {
    let mut out = Vec::new();
    let s = &report.supervision;
    for ((name, _), bytes) in TRACKER_SIZES.iter().zip([
        s.state_bytes,
        s.supervisor_bytes,
        s.observer_bytes,
        s.reactions_bytes,
    ]) {
        if let Some(b) = bytes {
            out.push(TrackerEntry {
                name: format!("cortex-m4f/{name}"),
                unit: "bytes".into(),
                value: b as f64,
            });
        }
    }
    for f in &report.functions {
        for (m, c) in report.machines.iter().zip(&f.counts) {
            if let Some(c) = c {
                out.push(TrackerEntry {
                    name: tracker_name(&m.key, &f.key, "instructions"),
                    unit: "instructions".into(),
                    value: c.instructions as f64,
                });
                out.push(TrackerEntry {
                    name: tracker_name(&m.key, &f.key, "stack"),
                    unit: "bytes".into(),
                    value: c.stack_bytes as f64,
                });
            }
        }
        if let Some(c) = &f.cycles {
            out.push(TrackerEntry {
                name: tracker_name("stm32f405-estimate", &f.key, "cycles"),
                unit: "cycles".into(),
                value: c.flash as f64,
            });
        }
    }
    out
}

/// Every machine has every function with positive integer counts.
pub fn check_counts(text: &str) -> Result<(), String> {
    let v: BTreeMap<String, BTreeMap<String, serde_json::Value>> =
        serde_json::from_str(text).map_err(|e| format!("cortex-m.json: {e}"))?;
    for m in &MACHINES {
        let functions = v
            .get(m.key)
            .ok_or_else(|| format!("cortex-m.json has no `{}`", m.key))?;
        for f in &FUNCTIONS {
            let entry = functions
                .get(f.key)
                .ok_or_else(|| format!("cortex-m.json: `{}` has no `{}`", m.key, f.key))?;
            let c: Count = serde_json::from_value(entry.clone())
                .map_err(|e| format!("cortex-m.json: {}.{}: {e}", m.key, f.key))?;
            if c.instructions == 0 || c.stack_bytes == 0 {
                return Err(format!("cortex-m.json: {}.{} is {c:?}", m.key, f.key));
            }
        }
    }
    Ok(())
}

/// The tracker file has, for every machine and function, an instruction and a stack entry
/// (positive, whole, in the right unit), the cycle estimate of every function, and no name
/// twice.
pub fn check_tracker(text: &str) -> Result<(), String> {
    let entries: Vec<TrackerEntry> =
        serde_json::from_str(text).map_err(|e| format!("benchmark-tracker.json: {e}"))?;
    let mut by_name = BTreeMap::new();
    for e in &entries {
        if by_name.insert(e.name.as_str(), e).is_some() {
            return Err(format!("benchmark-tracker.json: `{}` twice", e.name));
        }
    }
    let need = |name: String, unit: &str| -> Result<(), String> {
        match by_name.get(name.as_str()) {
            Some(e) if e.unit == unit && e.value >= 1.0 && e.value.fract() == 0.0 => Ok(()),
            Some(e) => Err(format!("benchmark-tracker.json: {e:?}")),
            None => Err(format!("benchmark-tracker.json has no `{name}`")),
        }
    };
    for f in &FUNCTIONS {
        for m in &MACHINES {
            need(tracker_name(m.key, f.key, "instructions"), "instructions")?;
            need(tracker_name(m.key, f.key, "stack"), "bytes")?;
        }
        need(tracker_name("stm32f405-estimate", f.key, "cycles"), "cycles")?;
    }
    for (name, _) in TRACKER_SIZES {
        need(format!("cortex-m4f/{name}"), "bytes")?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn full_counts() -> String {
        let mut v = serde_json::Map::new();
        for m in &MACHINES {
            let mut fs = serde_json::Map::new();
            for f in &FUNCTIONS {
                fs.insert(
                    f.key.into(),
                    serde_json::json!({"instructions": 10, "stack_bytes": 8}),
                );
            }
            v.insert(m.key.into(), fs.into());
        }
        serde_json::to_string(&v).unwrap()
    }

    #[test]
    fn an_incomplete_report_fails_the_check() {
        let full = full_counts();
        check_counts(&full).unwrap();
        assert!(check_counts(&full.replace("\"emk_step\"", "\"emk\"")).is_err());
        assert!(check_counts(&full.replacen("\"instructions\":10", "\"instructions\":0", 1)).is_err());
        assert!(check_counts(&full.replacen("\"instructions\":10", "\"instructions\":1.5", 1)).is_err());
        assert!(check_counts(&full.replace("cortex-m7", "m7")).is_err());
    }

    #[test]
    fn an_incomplete_tracker_file_fails_the_check() {
        let mut entries = Vec::new();
        for f in &FUNCTIONS {
            for m in &MACHINES {
                entries.push(TrackerEntry {
                    name: tracker_name(m.key, f.key, "instructions"),
                    unit: "instructions".into(),
                    value: 100.0,
                });
                entries.push(TrackerEntry {
                    name: tracker_name(m.key, f.key, "stack"),
                    unit: "bytes".into(),
                    value: 64.0,
                });
            }
            entries.push(TrackerEntry {
                name: tracker_name("stm32f405-estimate", f.key, "cycles"),
                unit: "cycles".into(),
                value: 300.0,
            });
        }
        for (name, _) in TRACKER_SIZES {
            entries.push(TrackerEntry {
                name: format!("cortex-m4f/{name}"),
                unit: "bytes".into(),
                value: 64.0,
            });
        }
        let text = serde_json::to_string(&entries).unwrap();
        check_tracker(&text).unwrap();
        // The format trackers read: an array of {name, unit, value}.
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert!(v[0].get("name").is_some() && v[0].get("unit").is_some() && v[0].get("value").is_some());
        let mut dropped = entries.clone();
        dropped.pop();
        assert!(check_tracker(&serde_json::to_string(&dropped).unwrap()).is_err());
        let mut twice = entries.clone();
        twice.push(entries[0].clone());
        assert!(check_tracker(&serde_json::to_string(&twice).unwrap()).is_err());
        let mut unit = entries.clone();
        unit[1].unit = "instructions".into();
        assert!(check_tracker(&serde_json::to_string(&unit).unwrap()).is_err());
    }
}
