//! End-to-end tests of the `host-sim` binary: the model command against Pinocchio, the CSV
//! schema, and the messages for bad scenario files.

use host_sim::output::CSV_COLUMNS;
use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-sim"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("host-sim-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    dir
}

fn vec3(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

fn flat(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(flat).collect(),
        other => vec![other.as_f64().unwrap_or(f64::NAN)],
    }
}

fn toml_list(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:?}")).collect();
    format!("[{}]", parts.join(", "))
}

#[test]
fn model_command_matches_pinocchio_in_physical_and_lumped_form() {
    let text = include_str!("../../controller-core/tests/data/dynamics-pinocchio.json");
    let data: Value = serde_json::from_str(text).unwrap_or_else(|e| panic!("{e}"));
    let cases = data["cases"].as_array().unwrap_or_else(|| panic!("no cases"));
    let dir = scratch("model");
    let mut checked = 0;
    for (i, case) in cases.iter().enumerate().step_by(3) {
        let ph = &case["physical"];
        let lu = &case["lumped"];
        let (l, g) = (vec3(&ph["l"]), ph["g"].as_f64().unwrap_or(f64::NAN));
        let physical = format!(
            "l = {}\ng = {g:?}\nm = {}\nlc = {}\nI = {}\n",
            toml_list(&l),
            toml_list(&vec3(&ph["m"])),
            toml_list(&vec3(&ph["lc"])),
            toml_list(&vec3(&ph["I"]))
        );
        let num = |k: &str| lu[k].as_f64().unwrap_or(f64::NAN);
        let lumped = format!(
            "l = {}\ng = {g:?}\nbeta = {}\np = {}\na = {}\n",
            toml_list(&l),
            toml_list(&[num("b1"), num("b2"), num("b3")]),
            toml_list(&[num("p1"), num("p2"), num("p3")]),
            toml_list(&[num("a1"), num("a2"), num("a3")])
        );
        let q = vec3(&case["q"]);
        let qd = vec3(&case["qd"]);
        for (form, body) in [("physical", physical), ("lumped", lumped)] {
            let file = dir.join(format!("case{i}-{form}.toml"));
            std::fs::write(&file, body).unwrap_or_else(|e| panic!("{e}"));
            let arg = |v: &[f64]| v.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(",");
            let out = bin()
                .args(["model", "--params"])
                .arg(&file)
                .args(["--q", &arg(&q), "--qd", &arg(&qd)])
                .output()
                .unwrap_or_else(|e| panic!("{e}"));
            assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
            let got: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}"));
            for key in ["M", "Cqd", "G", "x", "J"] {
                let (a, b) = (flat(&got[key]), flat(&case[key]));
                assert_eq!(a.len(), b.len(), "{key}");
                let shape_ok = match key {
                    "M" => got[key]
                        .as_array()
                        .is_some_and(|r| r.len() == 3 && r[0].as_array().is_some()),
                    "J" => got[key].as_array().is_some_and(|r| r.len() == 2),
                    _ => true,
                };
                assert!(shape_ok, "{key} must be row-major nested: {}", got[key]);
                for (x, y) in a.iter().zip(&b) {
                    assert!(
                        (x - y).abs() <= 1e-12 * (1.0 + y.abs()),
                        "case {i} {form} {key}: {x} vs {y}"
                    );
                }
            }
            checked += 1;
        }
    }
    assert!(checked >= 10);
}

#[test]
fn model_command_rejects_bad_parameter_files_by_name() {
    let dir = scratch("model-bad");
    let file = dir.join("arm.toml");
    std::fs::write(
        &file,
        "l = [0.4, 0.36, 0.3]\ng = 9.81\nm = [1.0, 1.0]\nlc = [0.1, 0.1, 0.1]\nI = [0.0, 0.0, 0.0]\n",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let out = bin()
        .args(["model", "--params"])
        .arg(&file)
        .args(["--q", "0,0,0"])
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("arm.toml") && err.contains("`m`") && err.contains("length 3"),
        "{err}"
    );
    let out = bin()
        .args(["model", "--params"])
        .arg(&file)
        .args(["--q", "0,zero,0"])
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(!out.status.success());
}

#[test]
fn csv_has_the_documented_schema_on_a_1ms_grid_in_si_units() {
    let dir = scratch("csv");
    let file = dir.join("short.toml");
    std::fs::write(
        &file,
        "base = \"paper-set2\"\nname = \"short\"\nduration = 0.05\n",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let out = bin()
        .arg("run")
        .arg(&file)
        .arg("--out")
        .arg(&dir)
        .arg("--no-figures")
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(dir.join("short.csv")).unwrap_or_else(|e| panic!("{e}"));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    assert_eq!(header, CSV_COLUMNS);
    let required = "t,theta1,theta2,theta3,dtheta1,dtheta2,dtheta3,x,z,xd,zd,e_x,e_z,y_s,tau1,tau2,tau3";
    assert!(header.join(",").starts_with(required));
    for i in 1..=12 {
        assert!(header.contains(&format!("phihat{i}").as_str()));
    }
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or(usize::MAX);
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.parse::<f64>().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    assert_eq!(rows.len(), 51, "0..=50 ms every 1 ms");
    let (l1, l2, l3) = (0.4, 0.36, 0.3);
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), header.len());
        assert!(r.iter().all(|v| v.is_finite()), "row {k}");
        assert!((r[col("t")] - k as f64 * 1e-3).abs() < 1e-12);
        // Radians and metres: x = f(θ) (eq. 47), e = x_d − x, y_s = θ₂ − 1.
        let (a, b, c) = (r[col("theta1")], r[col("theta2")], r[col("theta3")]);
        let x = l1 * a.cos() + l2 * (a + b).cos() + l3 * (a + b + c).cos();
        let z = l1 * a.sin() + l2 * (a + b).sin() + l3 * (a + b + c).sin();
        assert!((r[col("x")] - x).abs() < 1e-8 && (r[col("z")] - z).abs() < 1e-8);
        // Nine significant digits are written.
        assert!((r[col("e_x")] - (r[col("xd")] - r[col("x")])).abs() < 1e-8);
        assert!((r[col("e_z")] - (r[col("zd")] - r[col("z")])).abs() < 1e-8);
        assert!((r[col("y_s")] - (b - 1.0)).abs() < 1e-8);
    }
    // The paper's start: θ(0) = (0.1, 0.5, 1.5) at rest, φ̂(0) = 0, e(0) ≈ (−4.4, −0.2) cm.
    let first = &rows[0];
    assert_eq!(&first[col("theta1")..=col("theta3")], &[0.1, 0.5, 1.5]);
    assert!(
        (first[col("e_x")] * 100.0 + 4.37).abs() < 0.01,
        "{}",
        first[col("e_x")]
    );
    assert!(
        (first[col("e_z")] * 100.0 + 0.22).abs() < 0.01,
        "{}",
        first[col("e_z")]
    );
    assert!((col("phihat1")..=col("phihat12")).all(|c| first[c] == 0.0));
    // The metrics file exists and is JSON with the advertised fields.
    let m: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("short_metrics.json")).unwrap_or_default())
            .unwrap_or_else(|e| panic!("{e}"));
    for k in [
        "max_e_after_10s_m",
        "e_final_m",
        "max_ys_after_10s",
        "ys_final",
        "peak_tau_nm",
    ] {
        assert!(m.get(k).is_some(), "{k}");
    }
}

#[test]
fn a_bad_scenario_file_names_the_file_and_the_field() {
    let dir = scratch("bad");
    let file = dir.join("typo.toml");
    std::fs::write(
        &file,
        "base = \"paper-set2\"\n[controller.config.gains]\nk_r = [20.0, 20.0]\n",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let out = bin()
        .arg("run")
        .arg(&file)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("typo.toml"), "{err}");
    assert!(err.contains("`controller.config.gains.k_r`"), "{err}");
    assert!(err.contains("expected an array of length 3"), "{err}");
    let out = bin()
        .args(["run", "no-such-scenario"])
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("paper-set2"));
}

#[test]
fn robustness_writes_its_comparison_figures_and_metrics() {
    let dir = scratch("robustness");
    let snap = dir.join("snapshot");
    let out = bin()
        .args(["robustness", "--out"])
        .arg(&dir)
        .arg("--snapshot")
        .arg(&snap)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for stem in [
        "robustness_antiwindup",
        "robustness_projection",
        "robustness_payload",
        "robustness_faults",
    ] {
        for ext in ["png", "svg"] {
            let f = dir.join(format!("{stem}.{ext}"));
            let len = std::fs::metadata(&f).map(|m| m.len()).unwrap_or(0);
            assert!(len > 10_000, "{}: {len} bytes", f.display());
        }
        assert!(snap.join(format!("{stem}.png")).exists());
    }
    let text = std::fs::read_to_string(dir.join("robustness_metrics.json")).unwrap_or_default();
    let metrics: Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
    let runs = metrics.as_array().unwrap_or_else(|| panic!("not a list"));
    assert_eq!(runs.len(), 6);
    let get = |name: &str, key: &str| {
        runs.iter()
            .find(|r| r["name"] == name)
            .and_then(|r| r[key].as_f64())
            .unwrap_or_else(|| panic!("{name}.{key}"))
    };
    // The remedies must show in the numbers the figures are drawn from.
    assert!(
        get("saturation-antiwindup", "max_ys_after_10s") < get("saturation-windup", "max_ys_after_10s") / 5.0
    );
    assert!(
        get("noise-drift-projection", "max_e_after_10s_m") < get("noise-drift", "max_e_after_10s_m") / 10.0
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn run_with_a_supervisor_writes_its_metrics_and_animate_draws_a_gif() {
    // The fault matrix's wall: the tip meets it at 14.24 s going −X at 0.1 m/s.
    let dir = scratch("supervised");
    let file = dir.join("wall.toml");
    std::fs::write(
        &file,
        "base = \"paper-set2-sampled-10k\"\nduration = 14.8\n[noise]\ntheta_std = 1e-4\ndtheta_std = 0.01\n\
         encoder_bits = 14\nseed = 1\n[faults.collision]\ntime = 13.0\npoint = [0.49, 0.6]\nnormal = [1.0, 0.0]\n\
         stiffness = 1e4\ndamping = 50.0\n[supervisor]\nenabled = true\n",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let out = bin()
        .arg("run")
        .arg(&file)
        .arg("--out")
        .arg(&dir)
        .args(["--no-figures", "--animate"])
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        stdout.contains("supervisor: 1 event(s): collision on joint 3"),
        "{stdout}"
    );
    let metrics: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("wall_metrics.json")).unwrap_or_else(|e| panic!("{e}")),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let s = &metrics["supervisor"];
    assert_eq!(s["events"][0]["kind"], "collision");
    assert_eq!(s["events"][0]["joint"], 3);
    let t = s["events"][0]["time"].as_f64().unwrap_or(f64::NAN);
    assert_eq!(s["first_event_time"].as_f64(), Some(t));
    let latency = s["detection_latency"].as_f64().unwrap_or(f64::NAN);
    assert!(latency > 0.0 && latency < 0.02, "{latency}");
    assert!(s["tip_deviation_at_detection"].as_f64().is_some_and(|d| d < 0.01));
    assert!(s["peak_contact_force"].as_f64().is_some_and(|f| f > 0.0));
    assert!(s["stopped_at"].as_f64().is_some_and(|r| r > t));
    assert_eq!(s["false_alarms"], 0);
    let gif = std::fs::read(dir.join("wall.gif")).unwrap_or_else(|e| panic!("{e}"));
    assert!(gif.starts_with(b"GIF89a"), "not a GIF");
    assert!(gif.len() > 10_000, "{} bytes", gif.len());
    // A paper run without the table writes no supervisor object.
    let plain = bin()
        .args(["run", "paper-set2-sampled-10k", "--no-figures", "--out"])
        .arg(&dir)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(plain.status.success());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn faults_writes_the_summary_table_and_figures() {
    let dir = scratch("faults");
    let out = bin()
        .args(["faults", "--soak-seconds", "0", "--no-animate", "--out"])
        .arg(&dir)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("faults_summary.json")).unwrap_or_else(|e| panic!("{e}")),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let rows = summary["rows"].as_array().unwrap_or_else(|| panic!("no rows"));
    assert_eq!(rows.len(), 34, "17 cases, reporting only and with reactions");
    for r in rows {
        for key in [
            "events",
            "first_event_time",
            "detection_latency",
            "tip_deviation_at_detection",
            "peak_contact_force",
            "stopped_at",
            "false_alarms",
        ] {
            assert!(r.get(key).is_some(), "{}: no {key}", r["name"]);
        }
        assert_eq!(r["as_expected"], true, "{}", r["name"]);
    }
    assert!(summary["soak"].is_null());
    let table = std::fs::read_to_string(dir.join("faults_table.md")).unwrap_or_else(|e| panic!("{e}"));
    assert!(table.contains("| stuck_encoder | 2 |"), "{table}");
    for stem in ["faults_residual", "faults_tip_deviation", "faults_contact_force"] {
        assert!(dir.join(format!("{stem}.png")).exists(), "{stem}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
