//! The model against 20 cases computed by Pinocchio (an independent rigid-body library).
#![allow(clippy::needless_range_loop)]

use controller_core::model::dynamics::{coriolis_times, gravity, inertia, CoriolisForm};
use controller_core::model::kinematics::Kinematics;
use controller_core::model::trig::JointTrig;
use controller_core::PhysicalParameters;
use nalgebra::Vector3;
use serde_json::Value;

fn arr(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn arr3(v: &Value) -> [f64; 3] {
    let a = arr(v);
    [a[0], a[1], a[2]]
}

#[test]
fn model_matches_pinocchio_to_1e_12() {
    let text = include_str!("data/dynamics-pinocchio.json");
    let doc: Value = serde_json::from_str(text).expect("valid JSON");
    let cases = doc["cases"].as_array().expect("cases");
    assert_eq!(cases.len(), 20);
    let mut worst = 0.0f64;
    for (i, case) in cases.iter().enumerate() {
        let ph = &case["physical"];
        let physical = PhysicalParameters {
            mass: arr3(&ph["m"]),
            com_distance: arr3(&ph["lc"]),
            com_inertia: arr3(&ph["I"]),
            length: arr3(&ph["l"]),
            gravity: ph["g"].as_f64().expect("g"),
        };
        let (geometry, params) = physical.to_lumped([0.0; 3]);
        // The lumped map itself against the file's lumped values.
        let lumped = &case["lumped"];
        let expect_lumped = [
            ("b1", params.beta[0]),
            ("b2", params.beta[1]),
            ("b3", params.beta[2]),
            ("p1", params.p[0]),
            ("p2", params.p[1]),
            ("p3", params.p[2]),
            ("a1", params.gravity_moment[0]),
            ("a2", params.gravity_moment[1]),
            ("a3", params.gravity_moment[2]),
        ];
        for (k, v) in expect_lumped {
            let want = lumped[k].as_f64().expect("lumped value");
            assert!(
                (v - want).abs() <= 1e-12,
                "case {i}: {k} = {v}, Pinocchio's file says {want}"
            );
        }
        let q = Vector3::from(arr3(&case["q"]));
        let qd = Vector3::from(arr3(&case["qd"]));
        let trig = JointTrig::new(&q);
        let kin = Kinematics::new(&geometry, &trig, &qd);
        let m = inertia(&params, &trig);
        let cqd = coriolis_times(&params, &trig, &qd, &qd, CoriolisForm::Christoffel);
        let cqd_paper = coriolis_times(&params, &trig, &qd, &qd, CoriolisForm::Paper);
        let g = gravity(&geometry, &params, &trig);
        let mut check = |name: &str, got: f64, want: f64| {
            let err = (got - want).abs();
            worst = worst.max(err);
            assert!(
                err <= 1e-12,
                "case {i}: {name} = {got:.17}, Pinocchio {want:.17}, error {err:e}"
            );
        };
        for r in 0..3 {
            let row = arr(&case["M"][r]);
            for c in 0..3 {
                check("M", m[(r, c)], row[c]);
            }
        }
        let want_cqd = arr(&case["Cqd"]);
        let want_g = arr(&case["G"]);
        for k in 0..3 {
            check("Cqd", cqd[k], want_cqd[k]);
            check("Cqd (paper C)", cqd_paper[k], want_cqd[k]);
            check("G", g[k], want_g[k]);
        }
        let want_x = arr(&case["x"]);
        check("x", kin.position.x, want_x[0]);
        check("z", kin.position.y, want_x[1]);
        for r in 0..2 {
            let row = arr(&case["J"][r]);
            for c in 0..3 {
                check("J", kin.jacobian[(r, c)], row[c]);
            }
        }
    }
    println!("worst deviation from Pinocchio over 20 cases: {worst:e}");
}
