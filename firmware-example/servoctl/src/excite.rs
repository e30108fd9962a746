//! The exciting trajectory of a scenario file (`host-sim excite` writes one), as the
//! firmware's [`TrajectorySpec::Fourier`]: `servoctl excite --file host-sim/scenarios/excite.toml`.
//!
//! Only the `[trajectory.fourier]` table is read (controller-core's `FourierTrajectory`,
//! the same type host-sim deserialises); the rest of the scenario (plant, law, noise) is the
//! simulation's and is ignored here: on the board the law is the one built in.

use controller_core::identification::excitation::FourierTrajectory;
use firmware_example::protocol::messages::TrajectorySpec;
use serde::Deserialize;

#[derive(Deserialize)]
struct Scenario {
    trajectory: Option<TrajectoryTable>,
}

#[derive(Deserialize)]
struct TrajectoryTable {
    fourier: Option<FourierTrajectory<f64>>,
}

/// The `[trajectory.fourier]` of the scenario `text`, to be blended to in `lead_in` s.
pub fn fourier_from_scenario(text: &str, lead_in: f32) -> Result<TrajectorySpec, String> {
    let scenario: Scenario = toml::from_str(text).map_err(|e| e.to_string())?;
    let f = scenario
        .trajectory
        .and_then(|t| t.fourier)
        .ok_or("no [trajectory.fourier] table (write one with `host-sim excite --out DIR`)")?;
    let f32s = |a: [f64; 2]| a.map(|v| v as f32);
    Ok(TrajectorySpec::Fourier {
        center: f32s(f.center),
        base_frequency: f.base_frequency as f32,
        sine: f.sine.map(f32s),
        cosine: f.cosine.map(f32s),
        ramp_rate: f.ramp_rate as f32,
        lead_in,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_circle_scenario_has_no_series_and_says_so() {
        let text = "[trajectory.circle]\ncenter = [0.5, 0.5]\n";
        let e = fourier_from_scenario(text, 2.0).expect_err("no series");
        assert!(e.contains("[trajectory.fourier]"), "{e}");
        let typo = "[trajectory.fourier]\ncentre = [0.5, 0.5]\n";
        assert!(fourier_from_scenario(typo, 2.0).is_err());
    }
}
