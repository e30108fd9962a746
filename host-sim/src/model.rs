//! `host-sim model`: the arm's model at one state, as JSON.

use crate::plant::ArmParams;
use controller_core::model::dynamics::{self, CoriolisForm};
use controller_core::model::kinematics::Kinematics;
use controller_core::model::trig::JointTrig;
use nalgebra::Vector3;
use serde_json::{json, Value};

/// Reads an arm parameter file (physical `m`, `lc`, `I` or lumped `beta`, `p`, `a`; plus
/// `l`, `g`, optional `fd`).
pub fn load_params(path: &str) -> Result<ArmParams, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: cannot read the file: {e}"))?;
    parse_params(&text, path)
}

/// Parses an arm parameter file; errors name the file and the field.
pub fn parse_params(text: &str, source: &str) -> Result<ArmParams, String> {
    let table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| format!("{source}: not valid TOML: {e}"))?;
    let params: ArmParams = serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
        let path = e.path().to_string();
        if path == "." {
            format!("{source}: {}", e.into_inner())
        } else {
            format!("{source}: field `{path}`: {}", e.into_inner())
        }
    })?;
    params.resolve().map_err(|e| format!("{source}: {e}"))?;
    Ok(params)
}

/// Parses "a,b,c" into three numbers; `what` names the option in errors.
pub fn parse_triple(s: &str, what: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!(
            "{what}: expected three comma-separated numbers, got `{s}`"
        ));
    }
    let mut out = [0.0; 3];
    for (o, p) in out.iter_mut().zip(&parts) {
        *o = p
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("{what}: `{p}` is not a finite number"))?;
    }
    Ok(out)
}

/// M, C(θ,θ̇)θ̇, G, x, J at (q, qd) as JSON (matrices as row-major nested arrays).
pub fn model_json(params: &ArmParams, q: [f64; 3], qd: [f64; 3]) -> Result<Value, String> {
    let (geometry, p) = params.resolve()?;
    let q = Vector3::from(q);
    let qd = Vector3::from(qd);
    let trig = JointTrig::new(&q);
    let m = dynamics::inertia(&p, &trig);
    let cqd = dynamics::coriolis_times(&p, &trig, &qd, &qd, CoriolisForm::Christoffel);
    let g = dynamics::gravity(&geometry, &p, &trig);
    let kin = Kinematics::new(&geometry, &trig, &qd);
    let rows = |r: usize, c: usize, f: &dyn Fn(usize, usize) -> f64| -> Vec<Vec<f64>> {
        (0..r).map(|i| (0..c).map(|j| f(i, j)).collect()).collect()
    };
    Ok(json!({
        "q": q.as_slice(),
        "qd": qd.as_slice(),
        "M": rows(3, 3, &|i, j| m[(i, j)]),
        "Cqd": cqd.as_slice(),
        "G": g.as_slice(),
        "x": kin.position.as_slice(),
        "J": rows(2, 3, &|i, j| kin.jacobian[(i, j)]),
        "lumped": {
            "beta": p.beta, "p": p.p, "fd": p.friction, "a": p.gravity_moment,
            "l": geometry.link_lengths, "g": geometry.gravity
        }
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_parameter_files_parse_and_give_the_documented_lumps() {
        let phys = parse_params(
            include_str!("../params/paper-physical.toml"),
            "paper-physical.toml",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let (_, p) = phys.resolve().unwrap_or_else(|e| panic!("{e}"));
        // The notes: the paper's masses and mid-point COMs give a = (2.56, 1.188, 0.30) kg·m.
        for (x, y) in p.gravity_moment.iter().zip([2.56, 1.188, 0.30]) {
            assert!((x - y).abs() < 1e-12, "{x} vs {y}");
        }
        let lumped = parse_params(include_str!("../params/paper-lumped.toml"), "paper-lumped.toml")
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(lumped, crate::plant::ArmParams::paper());
    }

    #[test]
    fn triples_are_parsed_strictly() {
        assert_eq!(parse_triple("0.1, -0.5,1.5", "--q"), Ok([0.1, -0.5, 1.5]));
        assert!(parse_triple("1,2", "--q").is_err_and(|e| e.contains("three")));
        assert!(parse_triple("1,2,nan", "--q").is_err_and(|e| e.contains("`nan`")));
    }
}
