//! `host-sim model`: M, C(θ, θ̇)θ̇, G, x and J at one state, as JSON.

/// Prints the model at `q`, `qd` (comma-separated triples) for the parameter file `params`.
pub fn model(params: &str, q: &str, qd: &str) -> Result<(), String> {
    let p = crate::model::load_params(params)?;
    let q = crate::model::parse_triple(q, "--q")?;
    let qd = crate::model::parse_triple(qd, "--qd")?;
    let v = crate::model::model_json(&p, q, qd)?;
    println!("{}", serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?);
    Ok(())
}
