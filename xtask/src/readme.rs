//! The generators of the README's (and the other docs') measured sections: each turns the
//! JSON of one measuring command into Markdown (see `generated.rs` for the mechanism and
//! how to add one).

use crate::bench::Report;
use crate::generated::Inputs;
use serde_json::Value;

fn num(v: &Value, path: &str) -> Result<f64, String> {
    v.pointer(path)
        .and_then(Value::as_f64)
        .ok_or_else(|| format!("`{path}` missing or not a number"))
}

/// `v` with `decimals` decimals and a real minus sign.
fn signed(v: f64, decimals: usize) -> String {
    format!("{v:.decimals$}").replace('-', "−")
}

fn bench(i: &Inputs) -> Result<&Report, String> {
    i.bench
        .as_ref()
        .ok_or_else(|| "no bench report: run `cargo xtask bench`".into())
}

fn count(r: &Report, key: &str) -> Result<(u64, u64), String> {
    r.functions
        .iter()
        .find(|f| f.key == key)
        .and_then(|f| f.counts.first().copied().flatten())
        .map(|c| (c.instructions, c.stack_bytes))
        .ok_or_else(|| format!("`{key}` not measured"))
}

fn cycles(r: &Report, key: &str) -> String {
    r.functions
        .iter()
        .find(|f| f.key == key)
        .and_then(|f| f.cycles.as_ref())
        .map_or("-".into(), |c| format!("{} ({} µs)", c.flash, c.micros))
}

/// The README's benchmark table and the sentences that quote it.
pub fn bench_table(i: &Inputs, _: &str) -> Result<String, String> {
    let r = bench(i)?;
    let c = |k: &str| count(r, k);
    let goal = |k: &str| -> String {
        r.goals
            .iter()
            .find(|g| g.key == k)
            .map(|g| {
                format!(
                    "≤ {}{}: {}",
                    g.goal_instructions,
                    g.goal_stack_bytes.map_or(String::new(), |b| format!(", ≤ {b} B")),
                    if g.met { "met" } else { "**not met**" }
                )
            })
            .unwrap_or_default()
    };
    let mut s = String::from(
        "| function (f32) | M4F instructions | stack | est. STM32F405 cycles (µs at 168 MHz) | goal |\n\
         |---|---:|---:|---:|---|\n",
    );
    let (trig, trig_stack) = c("joint_trig")?;
    s += &format!(
        "| sin/cos of the three joint angles | {trig} (libm `sinf`/`cosf`: {}, micromath: {}) | {trig_stack} B | {} | |\n",
        c("joint_trig_libm")?.0,
        c("joint_trig_micromath")?.0,
        cycles(r, "joint_trig")
    );
    for (key, what) in [
        ("kinematics", "kinematics + J + J̇"),
        ("pseudo_inverse", "pseudo-inverse + projector"),
        ("regressor", "regressor + Yφ + Yᵀr"),
    ] {
        let (n, st) = c(key)?;
        s += &format!("| {what} | {n} | {st} B | {} | |\n", cycles(r, key));
    }
    for (key, what) in [
        ("emk_step", "exact-model step"),
        ("adaptive_step", "adaptive step"),
    ] {
        let (n, st) = c(key)?;
        let (m, st2) = c(&format!("{key}_no_subtask"))?;
        s += &format!(
            "| {what} (sub-task / none) | {n} / {m} | {} B | {} / {} | {} |\n",
            st.max(st2),
            cycles(r, key),
            cycles(r, &format!("{key}_no_subtask")),
            goal(key)
        );
    }
    let (n, st) = c("servo_loop_iteration")?;
    s += &format!(
        "| firmware servo-loop iteration (3 encoder reads, observers, trajectory, step, 3 outputs) | {n} | {st} B | {} | {} |\n",
        cycles(r, "servo_loop_iteration"),
        goal("servo_loop_iteration")
    );
    let (n, st) = c("servo_loop_iteration_supervised")?;
    s += &format!(
        "| the same with the supervisor (momentum observer, residual, limits, frozen check) | {n} | {st} B | {} | |\n",
        cycles(r, "servo_loop_iteration_supervised")
    );
    let adaptive = r.cycles.iter().find(|c| c.key == "adaptive_step");
    let flash = r
        .size
        .rows
        .iter()
        .find(|x| x.key == "adaptive_step")
        .map_or(0, |x| x.flash_bytes);
    s += &format!(
        "\nNow: adaptive step {} instructions and {} B of stack (first written: 1631 and 1024 B, lever \
         history row 0); about {} of its instructions are FPU arithmetic (executed-instruction mix of \
         the profile trace); the step's code is {:.1} KB of Flash (one compiled step per controller type); f32 τ within \
         {} relative of the f64 reference on the target at the issue's states (goal 10⁻⁴).\n",
        c("adaptive_step")?.0,
        c("adaptive_step")?.1,
        adaptive.map_or(0, |a| a.fpu + a.fpu_mac + a.fpu_div),
        flash as f64 / 1000.0,
        r.accuracy.worst
    );
    Ok(s)
}

/// The host criterion timings (wall clock: rendered, never checked).
pub fn bench_host(i: &Inputs, _: &str) -> Result<String, String> {
    let r = bench(i)?;
    let Some(h) = &r.host else {
        return Ok("Host (criterion): not measured yet (`cargo xtask bench`).\n".into());
    };
    let get = |g: &str, n: &str| {
        h.rows
            .iter()
            .find(|x| x.group == g && x.implementation == n)
            .map_or("-".into(), |x| x.mean.clone())
    };
    Ok(format!(
        "Host (criterion, one short run per `cargo xtask bench`, wall clock, not checked): the core's adaptive step \
         takes {} in f32 and {} in f64, against {} for a naive nalgebra-dynamic + SVD version of the same law.\n",
        get("adaptive_step", "core_f32"),
        get("adaptive_step", "core_f64"),
        get("adaptive_step", "naive_dynamic_svd_f64"),
    ))
}

fn qemu(i: &Inputs) -> Result<&crate::qemu::Outcome, String> {
    i.qemu
        .as_ref()
        .ok_or_else(|| "no closed-loop result: run `cargo xtask qemu`".into())
}

/// The QEMU closed loop's result (deterministic under `-icount`).
pub fn qemu_closed_loop(i: &Inputs, _: &str) -> Result<String, String> {
    let o = qemu(i)?;
    Ok(format!(
        "Measured: `cargo xtask qemu` runs {} steps at 10 kHz (20 s of simulated time, plant in f32 on the \
         target, encoders with ±5 counts of noise, one bad encoder frame injected every 1000 ticks: {} dropped, \
         {} faults), then demonstrates the supervisor — a wall at X = 0.49 m that the tip meets at 0.1 m/s, \
         then, re-armed at home, joint 2's encoder frozen 4 s later — and ends `qemu closed loop: max|e| \
         10-20 s = {:.3} mm, faults = {}; wall: {:#06x} after {:.1} ms of contact; joint 2's encoder frozen: \
         {:#06x} after {:.1} ms, tip {:.2} mm off the path` (0x0702: collision felt up to joint 3; 0x0101: \
         joint 2's encoder, frozen). The longest step of the tracking run took {} instructions, of the whole \
         run (the event and reaction ticks included) {} (deadline {}). `cargo xtask test` fails unless \
         max|e| after 10 s < {} mm, faults = 0, every injected frame was dropped, the wall is a collision \
         within 20 ms of contact, the frozen encoder is found with the tip < 20 mm off the path, and no \
         event comes before its fault.\n",
        o.steps,
        o.dropped,
        o.faults,
        o.max_error_mm,
        o.faults,
        o.collision_code,
        o.collision_ms,
        o.stuck_code,
        o.stuck_ms,
        o.stuck_tip_mm,
        o.step_max_instr,
        o.demo_step_max_instr,
        o.deadline_instr,
        crate::qemu::MAX_ERROR_BOUND_MM
    ))
}

/// PORTING.md's step budget: the closed loop's longest step and the bench's cycle estimate.
pub fn porting_budget(i: &Inputs, _: &str) -> Result<String, String> {
    let o = qemu(i)?;
    let r = bench(i)?;
    let servo = r
        .functions
        .iter()
        .find(|f| f.key == "servo_loop_iteration_supervised_damped")
        .and_then(|f| f.cycles.clone())
        .ok_or("no cycle estimate of the servo loop")?;
    Ok(format!(
        "**Budget.** One step (three encoders, controller, three outputs, supervisor) measures at most {} \
         instructions on the emulated Cortex-M4F while tracking (`cargo xtask qemu`, fake SPI), {} over the whole \
         run, the supervisor's event and reaction ticks included. The bench's supervised servo-loop iteration in the \
         damping zone (its worst case while tracking) is estimated at {} cycles on an STM32F405 at 168 MHz running from \
         flash, {} µs of computing (BENCHMARKS.md, \"Cycles on a real Cortex-M4\"; {} cycles with no fetch \
         stall), plus the SPI frames: six 16-bit frames at 5.25 MHz (the AS5047P allows 10 MHz; SPI3 on \
         APB1 gets 42/8) add about 20 µs.\n",
        o.step_max_instr, o.demo_step_max_instr, servo.flash, servo.micros, servo.zero_wait
    ))
}

fn paper(i: &Inputs) -> Result<&Vec<Value>, String> {
    i.paper
        .as_ref()
        .and_then(Value::as_array)
        .ok_or_else(|| "no paper metrics: run `host-sim paper`".into())
}

fn run<'a>(runs: &'a [Value], name: &str) -> Result<&'a Value, String> {
    runs.iter()
        .find(|r| r.get("name").and_then(Value::as_str) == Some(name))
        .ok_or_else(|| format!("no run `{name}`"))
}

/// The paper reproduction's results table (continuous time, deterministic).
pub fn paper_results(i: &Inputs, _: &str) -> Result<String, String> {
    let runs = paper(i)?;
    let mut s = String::from(
        "| run | max‖e‖ 10–50 s | ‖e(50)‖ | max\\|y_s\\| 10–50 s | \\|y_s(50)\\| | peak \\|τ\\| [N·m] |\n\
         |---|---|---|---|---|---|\n",
    );
    for r in runs {
        let name = r.get("name").and_then(Value::as_str).unwrap_or("?");
        let free = name.starts_with("paper-set1");
        let peak: Vec<String> = (0..3)
            .map(|k| num(r, &format!("/peak_tau_nm/{k}")).map(|v| format!("{v:.1}")))
            .collect::<Result<_, _>>()?;
        s += &format!(
            "| {name} | {:.3e} m | {:.3e} m | {} | {} | {} |\n",
            num(r, "/max_e_after_10s_m")?,
            num(r, "/e_final_m")?,
            if free {
                format!("{:.3} (not controlled)", num(r, "/max_ys_after_10s")?)
            } else {
                format!("{:.3e}", num(r, "/max_ys_after_10s")?)
            },
            if free {
                format!("{:.3}", num(r, "/ys_final")?)
            } else {
                format!("{:.3e}", num(r, "/ys_final")?)
            },
            peak.join(", ")
        );
    }
    let set2 = run(runs, "paper-set2")?;
    let remark4 = run(runs, "paper-set2-remark4")?;
    let ratio = num(remark4, "/ys_final")? / num(set2, "/ys_final")?;
    s += &format!(
        "\nEvery run starts at e(0) = ({}, {}) cm, as in the paper's Fig. 1. At 50 s law (23) leaves a \
         sub-task error {:.0}× smaller than Remark 4's ({:.3e} against {:.3e} rad).\n",
        signed(num(set2, "/e_initial_cm/0")?, 2),
        signed(num(set2, "/e_initial_cm/1")?, 2),
        ratio,
        num(set2, "/ys_final")?,
        num(remark4, "/ys_final")?
    );
    Ok(s)
}

fn stab<'a>(i: &'a Inputs, name: &str) -> Result<&'a Value, String> {
    i.stability
        .get(name)
        .ok_or_else(|| format!("no stability result for `{name}`: run `host-sim stability`"))
}

/// The README's sampled-data paragraph.
pub fn stability(i: &Inputs, _: &str) -> Result<String, String> {
    let s2 = stab(i, "paper-set2")?;
    let s1 = stab(i, "paper-set1")?;
    let d = stab(i, "paper-set2-delayed")?;
    let m = |v: &Value| num(v, "/measured_slowest_stable_rate_hz");
    let p = |v: &Value| num(v, "/predicted_along_path/slowest_stable_rate_hz");
    Ok(format!(
        "**Sampled data.** With the paper's K_r = 20 the slowest stable zero-order hold on the paper's path is \
         {:.0} Hz for set 2 (the check predicts {:.0} Hz) and {:.0} Hz for set 1 ({:.0} Hz): 1 kHz diverges \
         *with* the sub-task because it moves θ₂ to 1 rad, where λ_min(M) drops to {:.4} kg·m². With one \
         sample of actuation delay set 2 needs {:.0} Hz (predicted {:.0} Hz). Over the whole joint space \
         (λ_min(M) = {:.4} kg·m², arm stretched) the check asks for {:.1} kHz ({:.1} kHz with one sample of \
         delay). Details: [host-sim/STABILITY.md](host-sim/STABILITY.md).\n",
        m(s2)?,
        p(s2)?,
        m(s1)?,
        p(s1)?,
        num(s2, "/predicted_along_path/lambda_min")?,
        m(d)?,
        p(d)?,
        num(s2, "/predicted_full_joint_space/lambda_min")?,
        num(s2, "/predicted_full_joint_space/slowest_stable_rate_hz")? / 1e3,
        num(d, "/predicted_full_joint_space/slowest_stable_rate_hz")? / 1e3,
    ))
}

/// STABILITY.md's table and its delay paragraph.
pub fn stability_table(i: &Inputs, _: &str) -> Result<String, String> {
    let mut s = String::from(
        "| scenario | measured slowest stable rate | predicted: worst point on the path | predicted: bounding box of the path | predicted: whole joint space |\n\
         |---|---|---|---|---|\n",
    );
    for (name, label) in [
        ("paper-set2", "paper-set2 (sub-task θ₂ → 1)"),
        ("paper-set1", "paper-set1 (no sub-task)"),
        ("paper-set2-horizontal", "paper-set2-horizontal"),
        ("paper-set1-horizontal", "paper-set1-horizontal"),
        ("paper-set2-emk", "paper-set2-emk"),
        ("paper-set2-remark4", "paper-set2-remark4"),
        (
            "paper-set2-delayed",
            "paper-set2, one sample of delay (`--delay`)",
        ),
    ] {
        let v = stab(i, name)?;
        let m = num(v, "/measured_slowest_stable_rate_hz")?;
        s += &format!(
            "| {label} | **{m:.1} Hz** (T_s = {:.3} ms) | {:.1} Hz (λ_min = {:.5} kg·m² at θ₂ = {:.3}, θ₃ = {:.3}) | {:.1} Hz | {:.1} Hz (λ_min = {:.5}) |\n",
            1e3 / m,
            num(v, "/predicted_along_path/slowest_stable_rate_hz")?,
            num(v, "/predicted_along_path/lambda_min")?,
            num(v, "/predicted_along_path/theta2")?,
            num(v, "/predicted_along_path/theta3")?,
            num(v, "/predicted_bounding_box/slowest_stable_rate_hz")?,
            num(v, "/predicted_full_joint_space/slowest_stable_rate_hz")?,
            num(v, "/predicted_full_joint_space/lambda_min")?,
        );
    }
    Ok(s)
}

/// The Monte-Carlo sweep's summary (seeded: deterministic; the wall time is left out).
pub fn sweep_summary(i: &Inputs, _: &str) -> Result<String, String> {
    let v = i.sweep.as_ref().ok_or("no sweep summary: run `host-sim sweep`")?;
    let failed = num(v, "/failed")?;
    Ok(format!(
        "**Sweep.** `host-sim sweep`: {:.0} runs (parameters ±{:.0} %, θ(0) ±{} rad, θ̇(0) ±{} rad/s, σ_θ = {:e} \
         rad, σ_θ̇ = {} rad/s, {:.0}-bit encoder, {:.0} kHz, {:.0} s each, seed {:.0}): {}; ‖e(end)‖ median {:.1e} m, \
         max {:.1e} m; |y_s(end)| median {:.1e} rad, max {:.1e} rad.{}\n",
        num(v, "/spec/runs")?,
        num(v, "/spec/parameter_spread")? * 100.0,
        num(v, "/spec/initial_angle_spread")?,
        num(v, "/spec/initial_velocity_spread")?,
        num(v, "/spec/theta_std")?,
        num(v, "/spec/dtheta_std")?,
        num(v, "/spec/encoder_bits")?,
        num(v, "/spec/rate_hz")? / 1e3,
        num(v, "/spec/duration")?,
        num(v, "/spec/seed")?,
        if failed == 0.0 {
            "no failures".to_string()
        } else {
            format!("{failed:.0} failed")
        },
        num(v, "/e_final_m/median")?,
        num(v, "/e_final_m/max")?,
        num(v, "/ys_final/median")?,
        num(v, "/ys_final/max")?,
        match v.get("supervisor") {
            Some(_) => format!(
                " Supervised (`--supervisor`, the nominal φ handed to every run): {:.0} events.",
                num(v, "/supervisor/false_alarms")?
            ),
            None => String::new(),
        },
    ))
}

/// Anti-windup and projection, with and without (`host-sim robustness`).
pub fn robustness_remedies(i: &Inputs, _: &str) -> Result<String, String> {
    let runs = i
        .robustness
        .as_ref()
        .and_then(Value::as_array)
        .ok_or("no robustness metrics: run `host-sim robustness`")?;
    let m = |name: &str, path: &str| run(runs, name).and_then(|r| num(r, path));
    let mut s = String::from("| `host-sim robustness` (set 2, 10 kHz) | without | with |\n|---|---:|---:|\n");
    s += &format!(
        "| anti-windup, \\|τ\\| ≤ (33, 20, 10) N·m, 50 s: max‖e‖ over 10–50 s | {:.1} mm | {:.1} mm |\n",
        m("saturation-windup", "/max_e_after_10s_m")? * 1e3,
        m("saturation-antiwindup", "/max_e_after_10s_m")? * 1e3
    );
    s += &format!(
        "| the same: max\\|y_s\\| over 10–50 s | {:.1} mrad | {:.1} mrad |\n",
        m("saturation-windup", "/max_ys_after_10s")? * 1e3,
        m("saturation-antiwindup", "/max_ys_after_10s")? * 1e3
    );
    s += &format!(
        "| projection, σ_θ = 1 mrad, σ_θ̇ = 0.1 rad/s, 200 s: max‖e‖ over 10–200 s | {:.1} mm | {:.2} mm |\n",
        m("noise-drift", "/max_e_after_10s_m")? * 1e3,
        m("noise-drift-projection", "/max_e_after_10s_m")? * 1e3
    );
    s += &format!(
        "| the same: ‖e(200 s)‖ | {:.1} mm | {:.2} mm |\n",
        m("noise-drift", "/e_final_m")? * 1e3,
        m("noise-drift-projection", "/e_final_m")? * 1e3
    );
    s += &format!(
        "| 1 kg payload at the tip at 25 s (no payload / payload): max‖e‖ over 10–50 s | {:.3} mm | {:.2} mm |\n",
        m("paper-set2-sampled-10k", "/max_e_after_10s_m")? * 1e3,
        m("fault-payload-step", "/max_e_after_10s_m")? * 1e3
    );
    Ok(s)
}

fn hil(i: &Inputs, test: &str, field: &str) -> Result<f64, String> {
    i.hil
        .get(test)
        .and_then(|v| v.get(field))
        .and_then(Value::as_f64)
        .ok_or_else(|| {
            format!(
                "no HIL measurement `{test}.{field}`: run `cargo test -p firmware-example --test hil_faults`"
            )
        })
}

/// The HIL fault table (`firmware-example/tests/hil_faults.rs`; deterministic: seeded noise,
/// fixed-step plant).
pub fn hil_faults(i: &Inputs, _: &str) -> Result<String, String> {
    let h = |t: &str, f: &str| hil(i, t, f);
    let mut s = String::from(
        "| fault | how it is injected | what must happen (bound) | measured |\n|---|---|---|---|\n",
    );
    s += &format!(
        "| encoder noise + quantization | ±5 counts on every frame, on top of 14-bit quantization | ‖e‖ < 0.7 mm, no frame dropped, no fault | {:.2} mm |\n",
        h("encoder_noise", "max_error_m")? * 1e3
    );
    s += &format!(
        "| dropped frames | 4 SPI errors in a row on joint 1 at 10 s | last good angle held; within 10 µm of a fault-free run, no fault | {:.1} µm over 2 s ({:.2} µm within 0.1 s) |\n",
        h("dropped_frames", "deviation_2_s_m")? * 1e6,
        h("dropped_frames", "deviation_0_1_s_m")? * 1e6
    );
    s += &format!(
        "| corrupt frame | one valid-parity frame 8000 counts off | dropped by the plausibility check (jump > `max_joint_speed`·T); within 30 µm of a fault-free run; with the check off the supervisor stops the arm (`Collision`) | {:.0} µm ({:.0} mm from the fault-free arm with the check off: stopped) |\n",
        h("corrupt_frame", "deviation_m")? * 1e6,
        h("corrupt_frame", "deviation_unchecked_m")? * 1e3
    );
    s += &format!(
        "| encoder jumps for good | every frame 8000 counts off from 10 s | `EncoderLost {{ last: Implausible }}` within 5 ticks | {:.0} ticks ({:.1} ms) |\n",
        h("encoder_jumps", "ticks")?,
        h("encoder_jumps", "seconds")? * 1e3
    );
    s += "| N consecutive bad frames | parity / error flag / SPI errors | `EncoderLost`, safe state (zero torque, drivers disabled, brake) | `tests/servo_faults.rs` |\n";
    s += &format!(
        "| no fault (supervisor on) | ±5 counts, the paper's start from φ̂(0) = 0, {:.0} s | no event; the residual change below half of each threshold once armed | {:.0} events; max \\|change\\| {:.3} / {:.3} / {:.3} N·m against {:.2} / {:.2} / {:.2} |\n",
        h("supervisor_quiet", "seconds")?,
        h("supervisor_quiet", "events")?,
        h("supervisor_quiet", "change_1")?,
        h("supervisor_quiet", "change_2")?,
        h("supervisor_quiet", "change_3")?,
        h("supervisor_quiet", "threshold_1")?,
        h("supervisor_quiet", "threshold_2")?,
        h("supervisor_quiet", "threshold_3")?
    );
    let frozen = |f: &str, scale: f64| -> Result<String, String> {
        let v: Result<Vec<String>, String> = (1..=3)
            .map(|j| h(&format!("frozen_joint{j}"), f).map(|x| format!("{:.1}", x * scale)))
            .collect();
        Ok(v?.join(" / "))
    };
    s += &format!(
        "| stuck encoder (reading frozen), joint 1 / 2 / 3 | from 12 s the encoder repeats its last frame, noise included | `EncoderLost {{ last: Frozen }}` on that joint, the true tip < 20 mm off the path then; Stop1 without that sensor, brake, off | found after {} ms; tip {} mm off |\n",
        frozen("detected_s", 1e3)?,
        frozen("tip_deviation_m", 1e3)?
    );
    s += &format!(
        "| slipped magnet (angle frozen, noise goes on), joint 1 / joint 3 | from 12 s | stopped within 0.5 s | joint 1: `Stalled` after {:.2} s (a load change reported after {:.1} ms); joint 3: `Collision`, stopped after {:.1} ms |\n",
        h("slipped_joint1", "stopped_s")?,
        h("slipped_joint1", "first_event_s")? * 1e3,
        h("slipped_joint3", "stopped_s")? * 1e3
    );
    s += &format!(
        "| slipped magnet, joint 2 | same | **not detected**: the sub-task holds θ₂ still, so its velocity estimate does not change, and the residual's baseline follows the slowly growing model error | the tip {:.0} mm off the path within 3 s; needs a second sensor or current sensing |\n",
        h("slipped_joint2", "drift_3_s_m")? * 1e3
    );
    s += &format!(
        "| wall (10⁴ N/m, 50 N·s/m) met at 0.1 m/s | from 12 s, X = 0.49 m | `Collision` < 20 ms after contact; with the reflex a peak force ≥ 3× lower than unsupervised | {:.1} ms; {:.1} N with the reflex, {:.1} N unsupervised |\n",
        h("wall", "latency_s")? * 1e3,
        h("wall", "peak_force_n")?,
        h("wall", "peak_force_unsupervised_n")?
    );
    s += &format!(
        "| external force | 20 N along −X at the tip for 0.1 s from 12.5 s | `Collision` < 20 ms | {:.1} ms |\n",
        h("push", "latency_s")? * 1e3
    );
    let loss = |f: &str, scale: f64| -> Result<String, String> {
        let v: Result<Vec<String>, String> = (1..=3)
            .map(|j| h(&format!("torque_loss_joint{j}"), f).map(|x| format!("{:.1}", x * scale)))
            .collect();
        Ok(v?.join(" / "))
    };
    s += &format!(
        "| torque loss to 30 %, joint 1 / 2 / 3 | from 12 s the drive delivers 30 % | `TorqueMismatch` on that joint < 100 ms; Stop0 (drives off, brake), the tip falling < 10 mm | {} ms; tip fell {} mm |\n",
        loss("latency_s", 1e3)?,
        loss("tip_fall_m", 1e3)?
    );
    for (key, what, how) in [
        (
            "joint_limit",
            "joint limit",
            "θ₃ ≥ 0.85 rad (the circle goes down to 0.75)",
        ),
        (
            "over_speed",
            "over-speed",
            "\\|θ̇₂\\| ≤ 1 rad/s (the start from φ̂(0) = 0 swings θ₂ at 2.3)",
        ),
    ] {
        s += &format!(
            "| {what} | {how} | Stop1: at rest < 1 s, \\|τ\\| within the drive's limit, the tip falling < 10 mm, then brake and off | event at {:.3} s; at rest {:.2} s after; peak \\|τ\\| {:.1} N·m; tip fell {:.2} mm |\n",
            h(key, "at_s")?,
            h(key, "rest_s")?,
            h(key, "peak_torque_nm")?,
            h(key, "tip_fall_m")? * 1e3
        );
    }
    s += &format!(
        "| payload step | 1 kg point mass at the tip at 25 s | ‖e‖ < 5 mm, back within 1 mm in 2.5 s, < 0.5 mm over 30–35 s; with ±5 counts, supervised: one `LoadChange` (not a collision), no fault, the load taken in within 0.2 kg | {:.2} mm, {:.2} s, {:.2} mm; `LoadChange` after {:.1} ms, {:.3} kg |\n",
        h("payload", "peak_m")? * 1e3,
        h("payload", "back_within_1_mm_s")?,
        h("payload", "max_error_30_35_s_m")? * 1e3,
        h("payload_supervised", "latency_s")? * 1e3,
        h("payload_supervised", "load_kg")?
    );
    s += &format!(
        "| torque-limit hit | joint 1's drive current limit at 8 A (24 N·m, below the holding torque) for 200 ms | unsupervised: clipped, never above 8 A, no fault; < 2 mm from 16 s, within 1 mm within 6 s. Supervised: no event during the clip | {:.1} mm peak, {:.2} mm after 16 s, back within 1 mm {:.2} s after ({:.0} of 2000 ticks clipped); supervised: `TorqueMismatch` on joint 1 {:.1} ms after the recovery (Stop0) |\n",
        h("current_limit", "peak_m")? * 1e3,
        h("current_limit", "max_error_after_16_s_m")? * 1e3,
        h("current_limit", "back_within_1_mm_s")?,
        h("current_limit", "ticks_clipped")?,
        h("current_limit", "supervised_event_after_recovery_s")? * 1e3
    );
    s += "| missed deadline | the step takes longer than the deadline | outputs safe in the same tick, `DeadlineMissed` latched | same tick |\n";
    s += "| controller error / motor write error | non-finite input, failed PWM write | safe state, fault latched, re-arm required | `tests/servo_faults.rs` |\n";
    s += "| tracking error > 10 cm | an unstable drive (velocity observer at 500 rad/s) | `TrackingError` fault, safe state (with the supervisor: `OverSpeed` first) | `tests/hil.rs` |\n";
    Ok(s)
}
