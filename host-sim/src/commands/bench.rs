//! `host-sim bench`: control steps per second of the paper scenario in sampled data, and the
//! continuous-time run's cost.

use crate::sim::{run, Outcome, RunOptions};
use crate::{scenario, stability};

/// Times paper-set2 at `rate` Hz, best of `repeat`.
pub fn bench(rate: f64, repeat: usize) -> Result<(), String> {
    let base = scenario::load("paper-set2").map_err(|e| e.to_string())?;
    let s = stability::at_rate(&base, rate);
    let steps = (s.duration * rate).round();
    println!(
        "paper-set2, sampled data at {rate} Hz, {} s: {steps} control steps (controller step + RK4 plant, no logging)",
        s.duration
    );
    let quiet = RunOptions {
        no_samples: true,
        abort_error: None,
    };
    let mut best = f64::INFINITY;
    for i in 0..repeat.max(1) {
        let r = run(&s, quiet)?;
        if r.outcome != Outcome::Completed {
            return Err(format!("benchmark run did not complete: {:?}", r.outcome));
        }
        println!(
            "  run {}: {:.3} s, {:.0} steps/s",
            i + 1,
            r.wall_seconds,
            r.control_evaluations as f64 / r.wall_seconds
        );
        best = best.min(r.wall_seconds);
    }
    println!(
        "best: {best:.3} s for {steps} steps = {:.0} steps/s ({:.2} µs per step)",
        steps / best,
        best / steps * 1e6
    );
    let c = run(&base, quiet)?;
    println!(
        "paper-set2 in continuous time (Dormand–Prince, rtol 1e-9): {:.3} s, {} right-hand-side evaluations",
        c.wall_seconds, c.control_evaluations
    );
    Ok(())
}
