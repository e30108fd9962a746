//! The README's supervision sections, from the fault matrix's `faults_summary.json` (written
//! by host-sim's `tests/supervision.rs`, the same runs as `host-sim faults`) and the supervised
//! sweep's `sweep_summary.json` (`host-sim sweep --supervisor`).

use crate::generated::Inputs;
use serde_json::Value;

fn summary(i: &Inputs) -> Result<&Value, String> {
    i.faults
        .as_ref()
        .ok_or_else(|| "no fault matrix: run `cargo test --profile ci -p host-sim --test supervision`".into())
}

fn rows(v: &Value) -> Result<&Vec<Value>, String> {
    v.get("rows")
        .and_then(Value::as_array)
        .ok_or_else(|| "faults_summary.json has no `rows`".into())
}

fn row<'a>(v: &'a Value, name: &str) -> Result<&'a Value, String> {
    rows(v)?
        .iter()
        .find(|r| r.get("name").and_then(Value::as_str) == Some(name))
        .ok_or_else(|| format!("faults_summary.json has no run `{name}`"))
}

fn num(v: &Value, key: &str) -> Option<f64> {
    v.get(key).and_then(Value::as_f64)
}

fn ms(v: Option<f64>) -> String {
    v.map_or("—".into(), |x| format!("{:.1} ms", x * 1e3))
}

fn mm(v: Option<f64>) -> String {
    v.map_or("—".into(), |x| {
        if x >= 0.1 {
            format!("{:.0} mm", x * 1e3)
        } else {
            format!("{:.2} mm", x * 1e3)
        }
    })
}

fn events(r: &Value) -> Vec<&Value> {
    r.get("events")
        .and_then(Value::as_array)
        .map(|a| a.iter().collect())
        .unwrap_or_default()
}

fn label(e: &Value) -> String {
    let kind = e.get("kind").and_then(Value::as_str).unwrap_or("?");
    let joint = e.get("joint").and_then(Value::as_u64).unwrap_or(0);
    match e.get("sensor").and_then(Value::as_str) {
        Some(s) => format!("{kind} ({s}) on joint {joint}"),
        None => format!("{kind} on joint {joint}"),
    }
}

/// `a / b / c` of one quantity over the runs `names` (one value when they agree).
fn over(v: &Value, names: &[String], f: &dyn Fn(&Value) -> String) -> Result<String, String> {
    let parts = names
        .iter()
        .map(|n| row(v, n).map(f))
        .collect::<Result<Vec<String>, String>>()?;
    Ok(match parts.first() {
        Some(first) if parts.len() > 1 && parts.iter().all(|p| p == first) => format!("{first} (each)"),
        _ => parts.join(" / "),
    })
}

fn names(prefix: &str, joints: &[u8], mode: &str) -> Vec<String> {
    joints.iter().map(|j| format!("{prefix}-j{j}-{mode}")).collect()
}

fn state_words(s: &str) -> &'static str {
    match s {
        "none" => "controller",
        "stop0" => "Stop0",
        "decelerating" => "decelerate",
        "braking" => "brake",
        "off" => "off",
        "holding" => "hold (Stop2)",
        "retracting" => "back off",
        "compliant" => "compliant",
        "reflex_holding" => "hold",
        _ => "?",
    }
}

fn reaction(r: &Value) -> String {
    let states: Vec<&str> = r
        .get("reactions")
        .and_then(Value::as_array)
        .map(|a| {
            a.iter()
                .skip(1)
                .filter_map(|p| p.get("state").and_then(Value::as_str))
                .map(state_words)
                .collect()
        })
        .unwrap_or_default();
    if states.is_empty() {
        "—".into()
    } else {
        states.join(" → ")
    }
}

fn peak_torque(r: &Value) -> f64 {
    r.get("reaction_peak_torque")
        .and_then(Value::as_array)
        .map(|a| a.iter().filter_map(Value::as_f64).fold(0.0, f64::max))
        .unwrap_or(f64::NAN)
}

fn ratio(r: &Value) -> String {
    r.get("quiet_peak_ratio")
        .and_then(Value::as_array)
        .map(|a| {
            a.iter()
                .filter_map(Value::as_f64)
                .map(|x| format!("{x:.2}"))
                .collect::<Vec<_>>()
                .join(", ")
        })
        .unwrap_or_default()
}

/// The supervision bounds and what the matrix measured.
pub fn fault_bounds(i: &Inputs, _: &str) -> Result<String, String> {
    let v = summary(i)?;
    let on = |p: &str, j: &[u8]| names(p, j, "on");
    let mut s = String::from("| fault (host-sim, supervisor on) | bound | measured |\n|---|---|---|\n");
    let stuck = on("stuck-encoder", &[1, 2, 3]);
    s.push_str(&format!(
        "| stuck encoder on joint 1 / 2 / 3 from {:.0} s | a sensor event on that joint, the true tip < 20 mm off the path then | {} after {}; tip {} off |\n",
        num(v.pointer("/spec").unwrap_or(&Value::Null), "fault_time").unwrap_or(f64::NAN),
        over(v, &stuck, &|r| {
            events(r)
                .first()
                .and_then(|e| e.get("sensor").and_then(Value::as_str))
                .unwrap_or("none")
                .replace('_', " ")
        })?,
        over(v, &stuck, &|r| ms(num(r, "detection_latency")))?,
        over(v, &stuck, &|r| mm(num(r, "tip_deviation_at_detection")))?,
    ));
    let (free, wall) = (row(v, "collision-j3-report")?, row(v, "collision-j3-on")?);
    let (f0, f1) = (
        num(free, "peak_contact_force").unwrap_or(f64::NAN),
        num(wall, "peak_contact_force").unwrap_or(f64::NAN),
    );
    s.push_str(&format!(
        "| wall (10⁴ N/m, 50 N·s/m) met at 0.1 m/s | detected < 20 ms after contact; with the reflex a peak force ≥ 3× lower | {}; peak {f0:.0} N without a reaction, {f1:.1} N with the reflex ({:.0}× lower) |\n",
        ms(num(wall, "detection_latency")),
        f0 / f1
    ));
    let loss = on("torque-loss", &[1, 2, 3]);
    s.push_str(&format!(
        "| torque loss to 30 % on joint 1 / 2 / 3 | detected < 100 ms | {} |\n",
        over(v, &loss, &|r| ms(num(r, "detection_latency")))?
    ));
    let stops: Vec<String> = [
        "joint-limit-j1-on",
        "joint-limit-j3-on",
        "over-speed-j1-on",
        "over-speed-j3-on",
    ]
    .iter()
    .map(|n| n.to_string())
    .collect();
    s.push_str(&format!(
        "| joint limit on joint 1 / 3, over-speed on joint 1 / 3 | Stop1 to rest, \\|τ\\| within the limits (100 N·m), the tip falling < 10 mm | {}; at rest {} after the event; peak \\|τ\\| {} N·m; tip fell {} |\n",
        over(v, &stops, &reaction)?,
        over(v, &stops, &|r| {
            match (num(r, "stopped_at"), num(r, "reaction_started")) {
                (Some(a), Some(b)) => format!("{:.2} s", a - b),
                _ => "—".into(),
            }
        })?,
        over(v, &stops, &|r| format!("{:.1}", peak_torque(r)))?,
        over(v, &stops, &|r| mm(num(r, "tip_fall")))?,
    ));
    let none = row(v, "none-on")?;
    s.push_str(&format!(
        "| no fault: the paper's transient from φ̂(0) = 0, 50 s | no event | {} events (largest \\|change\\|/threshold while armed: {}) |\n",
        events(none).len(),
        ratio(none)
    ));
    let payload = row(v, "payload-step-j3-on")?;
    let collisions = events(payload)
        .iter()
        .filter(|e| e.get("kind").and_then(Value::as_str) == Some("collision"))
        .count();
    s.push_str(&format!(
        "| 1 kg payload at the tip at 25 s | no collision (a load change is a model change) | {}; {collisions} collisions |\n",
        events(payload)
            .iter()
            .map(|e| format!("{} after {}", label(e), ms(num(e, "time").map(|t| t - 25.0))))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    match v.get("soak").filter(|s| !s.is_null()) {
        Some(soak) => s.push_str(&format!(
            "| soak: {:.0} s at 10 kHz, noise, quantisation, φ̂ projected onto [0, 3φ] | no event | {} events (largest \\|change\\|/threshold while armed: {}) |\n",
            num(soak, "duration").unwrap_or(f64::NAN),
            events(soak).len(),
            ratio(soak)
        )),
        None => s.push_str("| soak | no event | not run |\n"),
    }
    match i.sweep.as_ref().and_then(|w| w.get("supervisor")) {
        Some(w) => s.push_str(&format!(
            "| the sweep: {:.0} runs, parameters ±{:.0} %, 50 s each (`host-sim sweep --supervisor`) | no event | {} false alarms in {} runs (largest \\|change\\|/threshold while armed: {}) |\n",
            num(w, "runs").unwrap_or(f64::NAN),
            i.sweep
                .as_ref()
                .and_then(|x| x.pointer("/spec/parameter_spread"))
                .and_then(Value::as_f64)
                .unwrap_or(f64::NAN)
                * 100.0,
            num(w, "false_alarms").unwrap_or(f64::NAN),
            num(w, "runs").unwrap_or(f64::NAN),
            ratio(w)
        )),
        None => s.push_str("| the sweep | no event | not run with `--supervisor` |\n"),
    }
    Ok(s)
}

/// The whole matrix, reactions on, with the unchecked run's outcome next to it.
pub fn fault_matrix(i: &Inputs, _: &str) -> Result<String, String> {
    let v = summary(i)?;
    let mut s = String::from(
        "| fault | joint | reported (reactions on) | latency | tip off the path then | reaction | at rest after the fault | tip fell | unchecked: ‖e‖ 0.5 s after (wall: peak force) |\n\
         |---|---|---|---:|---:|---|---:|---:|---:|\n",
    );
    for r in rows(v)?
        .iter()
        .filter(|r| r.get("supervisor").and_then(Value::as_str) == Some("on"))
    {
        let name = r.get("name").and_then(Value::as_str).unwrap_or("?");
        let fault = r.get("fault").and_then(Value::as_str).unwrap_or("?");
        let reported = match (r.get("detected").and_then(Value::as_str), events(r).len()) {
            (Some(d), _) => d.to_string(),
            (None, 0) => "no event".into(),
            (None, n) => format!("{n} events before the fault"),
        };
        let expected = r.get("as_expected").and_then(Value::as_bool) == Some(true);
        let unchecked = row(v, &name.replace("-on", "-report"))?;
        let unchecked = if fault == "collision" {
            num(unchecked, "peak_contact_force").map_or("—".into(), |f| format!("{f:.0} N"))
        } else {
            mm(num(unchecked, "tip_deviation_after_0_5_s"))
        };
        s.push_str(&format!(
            "| {} | {} | {}{} | {} | {} | {} | {} | {} | {} |\n",
            fault.replace('_', " "),
            r.get("joint")
                .and_then(Value::as_u64)
                .map_or("—".into(), |j| j.to_string()),
            reported,
            if expected { "" } else { " **(expected otherwise)**" },
            ms(num(r, "detection_latency")),
            mm(num(r, "tip_deviation_at_detection")),
            reaction(r),
            match (num(r, "stopped_at"), num(r, "fault_start")) {
                (Some(a), Some(b)) => format!("{:.2} s", a - b),
                _ => "—".into(),
            },
            if num(r, "reaction_started").is_some() {
                mm(num(r, "tip_fall"))
            } else {
                "—".into()
            },
            unchecked,
        ));
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_renders_its_numbers_and_a_missing_run_is_an_error() {
        let run = |name: &str, mode: &str| {
            format!(
                r#"{{"name": "{name}-{mode}", "fault": "torque_loss", "joint": 2, "supervisor": "{mode}", "as_expected": true,
                "events": [{{"kind": "sensor_inconsistent", "sensor": "torque_mismatch", "joint": 2, "time": 12.006}}],
                "detected": "sensor_inconsistent (torque_mismatch) on joint 2", "detection_latency": 0.006,
                "tip_deviation_at_detection": 7e-5, "fault_start": 12.0, "stopped_at": 12.42, "reaction_started": 12.006,
                "tip_fall": 0.00855, "tip_deviation_after_0_5_s": 0.0018, "peak_contact_force": null,
                "reactions": [{{"time": 0.0, "state": "none"}}, {{"time": 12.006, "state": "decelerating"}}]}}"#
            )
        };
        let json = format!(
            r#"{{"rows": [{}, {}], "soak": null}}"#,
            run("torque-loss-j2", "report"),
            run("torque-loss-j2", "on")
        );
        let inputs = Inputs {
            faults: Some(serde_json::from_str(&json).unwrap()),
            ..Inputs::default()
        };
        let table = fault_matrix(&inputs, "fault-matrix").unwrap();
        assert!(
            table.contains(
                "| torque loss | 2 | sensor_inconsistent (torque_mismatch) on joint 2 | 6.0 ms | 0.07 mm | decelerate | 0.42 s | 8.55 mm | 1.80 mm |"
            ),
            "{table}"
        );
        // The bounds table needs every run of the matrix.
        assert!(fault_bounds(&inputs, "fault-bounds").is_err());
        assert!(fault_matrix(&Inputs::default(), "fault-matrix").is_err());
    }
}
