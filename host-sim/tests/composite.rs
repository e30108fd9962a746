//! Composite adaptation in the closed loop (`host-sim composite`): the convergence target
//! on the exciting trajectory with the HIL's noise and no projection, the prediction term's
//! share in it, set 2's tracking against the plain law, the estimate following a 1 kg payload
//! step, and that the committed host-sim/COMPOSITE.md is what the runs measure.

use host_sim::identification::composite::{composite, markdown, TARGET_ERROR, TARGET_TIME};
use std::path::Path;

#[test]
fn composite_estimate_converges_on_the_exciting_trajectory_and_composite_md_is_current() {
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("composite");
    let r = composite(&out, None).unwrap_or_else(|e| panic!("{e}"));
    let [c, plain] = &r.exciting;
    println!("{}", markdown(&r));
    // Below 5 % by 30 s and staying there to the end (60 s).
    let from = c.below_target_from.unwrap_or(f64::INFINITY);
    assert!(from <= TARGET_TIME, "below {TARGET_ERROR} only from {from} s");
    assert!(c.max_error_after_target_time < TARGET_ERROR, "{c:?}");
    assert!(r.exciting_target_met);
    // The same Γ without the prediction term does not get there: the term does the work.
    assert!(plain.below_target_from.is_none(), "{plain:?}");
    assert!(plain.error_at[2] > 10.0 * c.error_at[2], "{plain:?} vs {c:?}");
    // Set 2 (the paper's scenario): the least-squares gain tracks no worse than the plain law
    // (max ‖e‖ after 10 s); the gain-Γ form does worse, the counter-example COMPOSITE.md shows.
    let [least_squares, gradient, plain2] = &r.set2;
    assert!(r.set2_tracking_no_worse);
    assert!(least_squares.max_task_error_after_10s <= plain2.max_task_error_after_10s);
    assert!(gradient.max_task_error_after_10s > plain2.max_task_error_after_10s);
    // A 1 kg payload at 30 s: the estimate follows to the new lumps.
    let p = &r.payload;
    assert!(
        p.settle_time.is_some() && p.error_after[3] < TARGET_ERROR,
        "{p:?}"
    );
    let committed = include_str!("../COMPOSITE.md");
    assert!(
        committed == markdown(&r),
        "host-sim/COMPOSITE.md is stale: run `cargo run --profile ci -p host-sim -- composite --out \
         out/composite --snapshot host-sim`"
    );
}
