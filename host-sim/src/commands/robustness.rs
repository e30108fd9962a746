//! `host-sim robustness`: anti-windup, projection, the payload step and the single faults side
//! by side (the runs and figures are [`crate::robustness`]'s).

use crate::output::{copy_figures, write_json};
use std::path::Path;

/// Runs the comparison into `out`; with `snapshot`, copies its figures there too.
pub fn robustness(out: &Path, snapshot: Option<&Path>) -> Result<(), String> {
    let (metrics, stems) = crate::robustness::robustness(out)?;
    let path = out.join("robustness_metrics.json");
    write_json(&path, &metrics)?;
    if let Some(dir) = snapshot {
        copy_figures(out, dir, &stems)?;
        println!("copied {} figures to {}", stems.len(), dir.display());
    }
    println!(
        "wrote {} and {} (.png+.svg) in {}",
        path.display(),
        stems.join(", "),
        out.display()
    );
    Ok(())
}
