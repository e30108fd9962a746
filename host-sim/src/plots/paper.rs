//! The paper's figures from the runs of `host-sim paper`: Fig. 1 and 2 as the paper shows
//! them (set 1 above set 2, vertical and horizontal plane), and the comparisons of the sub-task
//! error (law 23 against Remark 4 and the exact model) and of the task-space error.

use super::{decimate, save, Chart, Legend, Series, PALETTE};
use crate::scenario::PAPER_SET;
use crate::sim::Sample;
use std::collections::BTreeMap;
use std::path::Path;

/// Writes the paper's figures into `out` from `runs` (samples by scenario name; a missing
/// run draws as an empty series).
pub fn paper_figures(out: &Path, runs: &BTreeMap<String, Vec<Sample>>) -> Result<(), String> {
    let get = |n: &str| runs.get(n).map(Vec::as_slice).unwrap_or(&[]);
    let series = |n: &str, color, f: &dyn Fn(&Sample) -> f64| {
        let d = decimate(get(n), 2500);
        Series::solid(n, color, d.iter().map(|s| (s.t, f(s))).collect())
    };
    for (suffix, s1, s2) in [
        ("", "paper-set1", "paper-set2"),
        ("_horizontal", "paper-set1-horizontal", "paper-set2-horizontal"),
    ] {
        let err = |n: &str, title: &str| Chart {
            title: format!("{title} ({n}): position error"),
            x_label: "time [s]".into(),
            y_label: "(x_d − x) [cm]".into(),
            series: {
                let d = decimate(get(n), 2500);
                vec![
                    Series::solid(
                        "error (X_d − X)",
                        PALETTE[0],
                        d.iter().map(|s| (s.t, s.e[0] * 100.0)).collect(),
                    ),
                    Series::solid(
                        "error (Z_d − Z)",
                        PALETTE[1],
                        d.iter().map(|s| (s.t, s.e[1] * 100.0)).collect(),
                    ),
                ]
            },
            legend: Legend::LowerRight,
            ..Chart::default()
        };
        save(
            &out.join(format!("paper_fig1{suffix}")),
            &[
                err(s1, "Set 1, without sub-task"),
                err(s2, "Set 2, with sub-task"),
            ],
            (1000, 800),
        )?;
        let joints = |n: &str, title: &str| Chart {
            title: format!("{title} ({n}): joint positions"),
            x_label: "time [s]".into(),
            y_label: "[rad]".into(),
            series: (0..3)
                .map(|i| series(n, PALETTE[i], &|s| s.theta[i]))
                .zip(["θ1", "θ2", "θ3"])
                .map(|(mut s, l)| {
                    s.label = l.into();
                    s
                })
                .collect(),
            legend: Legend::MiddleRight,
            ..Chart::default()
        };
        save(
            &out.join(format!("paper_fig2{suffix}")),
            &[
                joints(s1, "Set 1, without sub-task"),
                joints(s2, "Set 2, with sub-task"),
            ],
            (1000, 800),
        )?;
    }
    // The paper's claim: asymptotic (law 23) versus ultimately bounded (Remark 4) sub-task error.
    let set2 = [
        "paper-set2",
        "paper-set2-remark4",
        "paper-set2-emk",
        "paper-set2-horizontal",
        "paper-set1",
    ];
    save(
        &out.join("paper_subtask_comparison"),
        &[Chart {
            title: "sub-task error |y_s| = |θ2 − 1| (paper-set1: not controlled)".into(),
            legend: Legend::LowerRight,
            x_label: "time [s]".into(),
            y_label: "|y_s| [rad]".into(),
            series: set2
                .iter()
                .enumerate()
                .map(|(i, n)| series(n, PALETTE[i], &|s| s.ys.abs()))
                .collect(),
            log_y: true,
            ..Chart::default()
        }],
        (1000, 550),
    )?;
    save(
        &out.join("paper_error_comparison"),
        &[Chart {
            title: "task-space error ‖e‖".into(),
            legend: Legend::MiddleRight,
            x_label: "time [s]".into(),
            y_label: "‖e‖ [m]".into(),
            series: PAPER_SET
                .iter()
                .enumerate()
                .map(|(i, n)| series(n, PALETTE[i % 6], &|s| s.e[0].hypot(s.e[1])))
                .collect(),
            log_y: true,
            ..Chart::default()
        }],
        (1000, 550),
    )
}
