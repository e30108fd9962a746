//! Writes identified parameters as a lumped parameter file (`l, g, fd, beta, p, a`, the
//! format of `host-sim/params/paper-lumped.toml`), which `host-sim model --params` and a
//! scenario's `[plant]` accept (the same numbers go into `[controller.model.exact]` as `beta`, `p`,
//! `friction` = fd, `gravity_moment` = a); standard deviations go in
//! comments so the file stays loadable.

use crate::plant::ArmParams;
use controller_core::ArmGeometry;

/// The parameter file text for φ̂ (order of φ) with standard deviations `std`.
pub fn lumped_toml(
    geometry: &ArmGeometry<f64>,
    estimate: &[f64; 12],
    std: &[f64; 12],
    header: &str,
) -> Result<String, String> {
    let e = estimate;
    let params = ArmParams {
        l: geometry.link_lengths,
        g: geometry.gravity,
        fd: Some([e[6], e[7], e[8]]),
        m: None,
        lc: None,
        inertia: None,
        beta: Some([e[0], e[1], e[2]]),
        p: Some([e[3], e[4], e[5]]),
        a: Some([e[9], e[10], e[11]]),
    };
    let body = toml::to_string(&params).map_err(|e| format!("cannot serialise the parameters: {e}"))?;
    let fmt3 = |i: usize| format!("[{:.3e}, {:.3e}, {:.3e}]", std[i], std[i + 1], std[i + 2]);
    let mut out = String::new();
    for line in header.lines() {
        out.push_str(&format!("# {line}\n"));
    }
    out.push_str(&format!(
        "# standard deviations (1 sigma): fd {}, beta {}, p {}, a {}\n",
        fmt3(6),
        fmt3(0),
        fmt3(3),
        fmt3(9)
    ));
    out.push_str(&body);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_file_loads_back_as_the_same_parameters() {
        let phi: [f64; 12] = controller_core::DynamicParameters::<f64>::paper()
            .to_vector()
            .into();
        let text = lumped_toml(
            &ArmGeometry::paper(),
            &phi,
            &[0.01; 12],
            "from a test\nsecond line",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert!(text.starts_with("# from a test\n# second line\n# standard deviations"));
        let back = crate::model::parse_params(&text, "identified.toml").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back, ArmParams::paper());
    }
}
