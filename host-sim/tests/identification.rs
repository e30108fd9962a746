//! The identification chain end to end (`host-sim identification`): the targets on the
//! committed exciting run and its validation runs, and that the committed
//! host-sim/IDENTIFICATION.md is what the chain measures.

use host_sim::identification::batch::BatchOptions;
use host_sim::identification::report::identification;
use std::path::Path;

#[test]
fn identification_meets_its_targets_and_identification_md_is_current() {
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("identification");
    let r = identification(&out, None, &BatchOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    // Every identifiable parameter within 2 % of the truth, full rank.
    assert_eq!(r.rank, 12);
    assert!(r.worst_relative_error < 0.02, "{}", r.worst_relative_error);
    // The identified model predicts the filtered torque of fresh runs to below 2 % RMS.
    assert!(!r.validation.is_empty());
    for v in &r.validation {
        assert!(v.identified_total < 0.02, "{}: {}", v.run, v.identified_total);
    }
    let written = std::fs::read_to_string(out.join("IDENTIFICATION.md")).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        written == include_str!("../IDENTIFICATION.md"),
        "host-sim/IDENTIFICATION.md is stale: run `cargo run --profile ci -p host-sim -- identification \
         --out out/identification --snapshot host-sim`"
    );
}
