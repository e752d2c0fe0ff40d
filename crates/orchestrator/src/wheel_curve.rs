//! A sweep over a driven-wheel scene (`[wheel]`) tabulates the wheel's
//! steady-state figures beside the impact table: `DIR/wheel_curve.csv`
//! (one row per variant) and one plot per figure against each swept key,
//! `DIR/[<key>.]wheel_drawbar_pull_n.png` and so on, with bars of ± 2
//! standard errors of the block means. Over `wheel.slip` this is the
//! drawbar-pull–slip curve.

use std::path::Path;

use cosim_scene::Scene;

use crate::plan::Plan;
use crate::plot;
use crate::sweep::{csv_field, csv_number, VariantResult};

/// The table of a wheel sweep.
pub const FILE: &str = "wheel_curve.csv";

/// The figures tabulated and plotted (their `summary.json` keys), with
/// their axis labels.
const FIGURES: [(&str, &str); 4] = [
    (
        "wheel_drawbar_pull_n",
        "drawbar pull [N] (soil force along travel)",
    ),
    ("wheel_driving_torque_n_m", "driving torque [N·m]"),
    ("wheel_sinkage_m", "sinkage [m]"),
    ("wheel_vertical_force_n", "vertical soil force [N]"),
];

/// Writes the table and plots; the scene has a `[wheel]`.
pub fn write(
    dir: &Path,
    plan: &Plan,
    results: &[VariantResult],
    base: &Scene,
) -> Result<(), String> {
    let mut csv = String::from("parameter,value,wheel_slip,wheel_measured_slip");
    for (f, _) in FIGURES {
        csv.push_str(&format!(",{f},{f}_se"));
    }
    csv.push_str(",status\n");
    for (job, r) in plan.jobs.iter().zip(results) {
        let mut cells = vec![
            csv_field(&job.group),
            csv_field(&job.value),
            csv_number(r.metric("wheel_slip")),
            csv_number(r.metric("wheel_measured_slip")),
        ];
        for (f, _) in FIGURES {
            cells.push(csv_number(r.metric(f)));
            cells.push(csv_number(r.metric(&format!("{f}_se"))));
        }
        cells.push(csv_field(&r.status));
        csv.push_str(&cells.join(","));
        csv.push('\n');
    }
    crate::atomic_file::write(&dir.join(FILE), csv.as_bytes()).map_err(|e| e.to_string())?;
    for (key, values) in &plan.params {
        let prefix = if plan.params.len() == 1 {
            String::new()
        } else {
            format!("{key}.")
        };
        let numeric = values.iter().all(|v| v.parse::<f64>().is_ok());
        let x_of = |value: &str| {
            if numeric {
                value.parse::<f64>().unwrap_or(f64::NAN)
            } else {
                values.iter().position(|v| v == value).unwrap_or(0) as f64
            }
        };
        let ticks = (!numeric).then_some(&values[..]);
        let mine: Vec<(f64, &VariantResult)> = plan
            .jobs
            .iter()
            .zip(results)
            .filter(|(j, _)| &j.group == key)
            .map(|(j, r)| (x_of(&j.value), r))
            .collect();
        for (f, desc) in FIGURES {
            let points: Vec<(f64, f64)> = mine
                .iter()
                .filter_map(|(x, r)| Some((*x, r.metric(f)?)))
                .collect();
            let bars: Vec<(f64, f64, f64)> = mine
                .iter()
                .filter_map(|(x, r)| {
                    let (m, se) = (r.metric(f)?, r.metric(&format!("{f}_se"))?);
                    Some((*x, m - 2.0 * se, m + 2.0 * se))
                })
                .collect();
            plot::metric_png(
                &dir.join(format!("{prefix}{f}.png")),
                &format!("{}: steady {desc} against {key}", base.name),
                key,
                desc,
                &points,
                &bars,
                ticks,
            )?;
        }
    }
    Ok(())
}
