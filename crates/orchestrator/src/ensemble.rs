//! `cosim run SCENE --seeds 1..5` (or a scene's `[ensemble] seeds`): a
//! granular impact is chaotic, so one run's peak is one draw from the
//! scatter over bed realisations. The ensemble runs the scene once per bed
//! seed, each as a child `cosim run --single --set bed.seed=N` process into
//! `DIR/seed-N/` (its bed generated or taken from the cache by that run), so
//! a seed that fails is recorded and the others go on.
//!
//! Output in `DIR`: `ensemble.csv` (one row per seed: its status, every
//! impact metric of its `summary.json`, its bed figures, wall times, error),
//! `summary.json` (per metric: n, mean, sample standard deviation and the
//! 95 % Student-t interval of the mean; against `output.reference_peak_g`
//! when the scene has one) and `ensemble_deceleration.png` (every seed's
//! deceleration curve, their mean and its 95 % band). The table and the
//! summary are rewritten after every seed, so a stopped ensemble keeps what
//! it had; Ctrl-C stops it after the seed in progress (which the same
//! Ctrl-C interrupts).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use cosim_scene::Scene;
use serde_json::{json, Value};

use crate::metrics::IMPACT_METRICS;
use crate::plot::{self, MeanCurve};
use crate::stats::{Estimate, CONFIDENCE};
use crate::sweep::{csv_field, csv_number, run_child, VariantResult, BED_COLUMNS};

/// One seed's run.
struct SeedRun {
    seed: u64,
    result: VariantResult,
    /// Wall time of the child process, bed preparation included \[s\].
    total_time_s: f64,
}

impl SeedRun {
    fn completed(&self) -> bool {
        self.result.status == "completed"
    }
}

/// The folder of one seed's run.
pub fn seed_dir(dir: &Path, seed: u64) -> PathBuf {
    dir.join(format!("seed-{seed}"))
}

/// `cosim run` over bed seeds: exit 0 when every seed completed, 1 when one
/// or more did not (after writing everything), 2 when the scene is refused.
///
/// `overrides` (a preset's and `--set`'s) apply to every seed's run. Like a
/// sweep, an ensemble may be run again into its folder: each seed's folder
/// is replaced (so `--overwrite` changes nothing here).
pub fn ensemble_command(
    scene_path: &Path,
    overrides: &[(String, String)],
    seeds: &[u64],
    output: Option<PathBuf>,
) -> ExitCode {
    let scene = match cosim_scene::load_with_overrides(scene_path, overrides) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if scene.bed.is_none() {
        eprintln!(
            "error: {}: an ensemble needs a scene with a [bed] section (it runs the scene once per bed.seed)",
            scene_path.display()
        );
        return ExitCode::from(2);
    }
    let (dir, _lock) = match crate::output_folder::take_for_children(
        output,
        &format!("{}-ensemble", scene.name),
    ) {
        Ok(taken) => taken,
        Err(code) => return code,
    };
    crate::interrupt::install();
    let total = seeds.len();
    let mut runs: Vec<SeedRun> = Vec::new();
    let mut curves: Vec<(u64, Vec<(f64, f64)>)> = Vec::new();
    for (i, &seed) in seeds.iter().enumerate() {
        if crate::interrupt::requested() {
            break;
        }
        let sdir = seed_dir(&dir, seed);
        let mut with_seed = overrides.to_vec();
        with_seed.push(("bed.seed".into(), seed.to_string()));
        let clock = Instant::now();
        let result = run_child(scene_path, &with_seed, &sdir);
        let run = SeedRun {
            seed,
            result,
            total_time_s: clock.elapsed().as_secs_f64(),
        };
        match &run.result.error {
            None => eprintln!(
                "[{}/{total}] seed {seed}: peak {:.2} g; run {:.1} s ({:.1} s with the bed)",
                i + 1,
                run.result.metric("peak_deceleration_g").unwrap_or(f64::NAN),
                run.result.wall_time_s,
                run.total_time_s
            ),
            Some(e) => eprintln!(
                "[{}/{total}] seed {seed}: {}: {e}",
                i + 1,
                run.result.status
            ),
        }
        if run.completed() {
            match plot::deceleration_curve(&scene, &sdir) {
                Ok(Some(c)) => curves.push((seed, c)),
                Ok(None) => {}
                Err(e) => eprintln!("warning: seed {seed}: no deceleration curve: {e}"),
            }
        }
        runs.push(run);
        if let Err(e) = write_tables(&dir, &scene, seeds, &runs, "running") {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    }
    let status = if crate::interrupt::requested() {
        "interrupted"
    } else if runs.iter().all(SeedRun::completed) {
        "completed"
    } else {
        "failed"
    };
    if let Err(e) = write_tables(&dir, &scene, seeds, &runs, status) {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    let png = dir.join("ensemble_deceleration.png");
    if !curves.is_empty() {
        if let Err(e) = plot_curves(&png, &scene, &curves) {
            eprintln!("warning: {}: {e}", png.display());
        }
    }
    let done: Vec<&SeedRun> = runs.iter().filter(|r| r.completed()).collect();
    let peaks: Vec<f64> = done
        .iter()
        .filter_map(|r| r.result.metric("peak_deceleration_g"))
        .collect();
    println!(
        "{}",
        describe_peak(Estimate::of(&peaks), scene.output.reference_peak_g)
    );
    println!(
        "ensemble: {}/{total} seeds completed; table {}, summary {}{}",
        done.len(),
        dir.join("ensemble.csv").display(),
        dir.join("summary.json").display(),
        if curves.is_empty() {
            String::new()
        } else {
            format!(", plot {}", png.display())
        }
    );
    let failed: Vec<String> = runs
        .iter()
        .filter(|r| !r.completed())
        .map(|r| {
            format!(
                "seed {} {}: {}",
                r.seed,
                r.result.status,
                r.result.error.as_deref().unwrap_or("?")
            )
        })
        .collect();
    if crate::interrupt::requested() {
        eprintln!(
            "error: interrupted (Ctrl-C) after {} of {total} seeds; results so far in {}",
            runs.len(),
            dir.display()
        );
        ExitCode::FAILURE
    } else if failed.is_empty() {
        ExitCode::SUCCESS
    } else {
        eprintln!(
            "error: {} of {total} seeds did not complete ({}); the statistics are over the {} that did",
            failed.len(),
            failed.join("; "),
            done.len()
        );
        ExitCode::FAILURE
    }
}

/// The console's ensemble line: `peak deceleration 1097.3 g ± 7.8 % (95 %,
/// n = 3)`, and the mean's error against the measured peak when given.
pub fn describe_peak(peak: Option<Estimate>, reference_g: Option<f64>) -> String {
    let Some(e) = peak else {
        return "peak deceleration: no seed completed, no statistics".into();
    };
    let mut line = match &e.interval {
        Some(i) => format!(
            "peak deceleration {:.1} g ± {} ({:.0} %, n = {})",
            e.mean,
            i.percent_of_mean
                .map_or_else(|| format!("{:.1} g", i.half_width), |p| format!("{p:.1} %")),
            100.0 * CONFIDENCE,
            e.n
        ),
        None => format!(
            "peak deceleration {:.1} g (n = 1: no interval from one run; run more seeds)",
            e.mean
        ),
    };
    if let Some(r) = reference_g {
        let pct = |g: f64| 100.0 * (g - r) / r;
        line.push_str(&format!(
            "; against the measured {r} g: {:+.1} %",
            pct(e.mean)
        ));
        if let Some(i) = &e.interval {
            line.push_str(&format!(
                " (95 % interval {:+.1} % to {:+.1} %)",
                pct(i.low),
                pct(i.high)
            ));
        }
    }
    line
}

/// An estimate as `summary.json` gives it: n, mean, sd and the interval
/// (null where one value gives none, with a note saying so).
fn estimate_json(e: Option<Estimate>) -> Value {
    let Some(e) = e else {
        return json!({ "n": 0, "mean": null, "sd": null, "ci95_low": null, "ci95_high": null,
            "ci95_half_width": null, "ci95_percent_of_mean": null, "t_quantile": null });
    };
    let i = e.interval.as_ref();
    let mut v = json!({
        "n": e.n,
        "mean": e.mean,
        "sd": e.sd,
        "ci95_low": i.map(|i| i.low),
        "ci95_high": i.map(|i| i.high),
        "ci95_half_width": i.map(|i| i.half_width),
        "ci95_percent_of_mean": i.and_then(|i| i.percent_of_mean),
        "t_quantile": i.map(|i| i.t_quantile),
    });
    if e.n == 1 {
        v["note"] = json!("one value: no standard deviation or interval; run more seeds");
    }
    v
}

/// Statistics of one summary figure over the completed seeds.
fn figure_estimate(runs: &[SeedRun], name: &str) -> Option<Estimate> {
    let values: Vec<f64> = runs
        .iter()
        .filter(|r| r.completed())
        .filter_map(|r| r.result.metric(name))
        .collect();
    Estimate::of(&values)
}

/// `summary.json` of the ensemble; `status` is `running` until the last
/// seed, then `completed` (every seed), `failed` or `interrupted`.
fn summary_json(scene: &Scene, seeds: &[u64], runs: &[SeedRun], status: &str) -> Value {
    let completed: Vec<u64> = runs
        .iter()
        .filter(|r| r.completed())
        .map(|r| r.seed)
        .collect();
    let metrics: serde_json::Map<String, Value> = IMPACT_METRICS
        .iter()
        .map(|(m, _)| (m.to_string(), estimate_json(figure_estimate(runs, m))))
        .collect();
    let bed: serde_json::Map<String, Value> = BED_COLUMNS
        .iter()
        .map(|c| (c.to_string(), estimate_json(figure_estimate(runs, c))))
        .collect();
    let mut v = json!({
        "scene": scene.name,
        "status": status,
        "confidence": CONFIDENCE,
        "seeds": seeds,
        "seeds_completed": completed,
        "runs": runs.iter().map(|r| json!({
            "seed": r.seed,
            "status": r.result.status,
            "error": r.result.error,
            "dir": r.result.dir.display().to_string(),
            "wall_time_s": Some(r.result.wall_time_s).filter(|w| w.is_finite()),
            "total_time_s": r.total_time_s,
        })).collect::<Vec<_>>(),
        "metrics": metrics,
        "bed": bed,
        "wall_time_s": runs.iter().map(|r| r.total_time_s).sum::<f64>(),
    });
    let incomplete: Vec<u64> = runs
        .iter()
        .filter(|r| r.completed())
        .filter(|r| {
            r.result
                .summary
                .as_ref()
                .and_then(|s| s["pulse_complete"].as_bool())
                == Some(false)
        })
        .map(|r| r.seed)
        .collect();
    v["seeds_pulse_incomplete"] = json!(incomplete);
    if let Some(r) = scene.output.reference_peak_g {
        let pct = |g: f64| 100.0 * (g - r) / r;
        let peak = figure_estimate(runs, "peak_deceleration_g");
        v["reference_peak_g"] = json!(r);
        v["peak_error_percent"] = json!({
            "mean": peak.as_ref().map(|e| pct(e.mean)),
            "ci95_low": peak.as_ref().and_then(|e| e.interval.as_ref()).map(|i| pct(i.low)),
            "ci95_high": peak.as_ref().and_then(|e| e.interval.as_ref()).map(|i| pct(i.high)),
        });
        v["reference_within_ci95"] = json!(peak
            .as_ref()
            .and_then(|e| e.interval.as_ref())
            .map(|i| (i.low..=i.high).contains(&r)));
    }
    v
}

fn write_tables(
    dir: &Path,
    scene: &Scene,
    seeds: &[u64],
    runs: &[SeedRun],
    status: &str,
) -> Result<(), crate::output::WriteError> {
    let mut csv = String::from("seed,status");
    for (m, _) in IMPACT_METRICS {
        csv.push(',');
        csv.push_str(m);
    }
    csv.push_str(",pulse_complete,peak_error_percent");
    for c in BED_COLUMNS {
        csv.push(',');
        csv.push_str(c);
    }
    csv.push_str(",wall_time_s,total_time_s,error,dir\n");
    for r in runs {
        let m = |name: &str| csv_number(r.result.metric(name));
        let mut cells = vec![r.seed.to_string(), csv_field(&r.result.status)];
        cells.extend(IMPACT_METRICS.iter().map(|&(name, _)| m(name)));
        cells.push(
            r.result
                .summary
                .as_ref()
                .and_then(|s| s["pulse_complete"].as_bool())
                .map(|b| b.to_string())
                .unwrap_or_default(),
        );
        cells.push(m("peak_error_percent"));
        cells.extend(BED_COLUMNS.iter().map(|&c| m(c)));
        cells.push(csv_number(Some(r.result.wall_time_s)));
        cells.push(csv_number(Some(r.total_time_s)));
        cells.push(csv_field(r.result.error.as_deref().unwrap_or("")));
        cells.push(csv_field(&r.result.dir.display().to_string()));
        csv.push_str(&cells.join(","));
        csv.push('\n');
    }
    crate::atomic_file::write(&dir.join("ensemble.csv"), csv.as_bytes())?;
    let summary =
        serde_json::to_string_pretty(&summary_json(scene, seeds, runs, status)).expect("json");
    crate::atomic_file::write(&dir.join("summary.json"), format!("{summary}\n").as_bytes())
}

/// A curve's value at time `t`, linear between its samples and held
/// constant past its ends.
fn value_at(curve: &[(f64, f64)], t: f64) -> f64 {
    let i = curve.partition_point(|p| p.0 < t);
    if i == 0 {
        curve[0].1
    } else if i >= curve.len() {
        curve[curve.len() - 1].1
    } else {
        let ((t0, y0), (t1, y1)) = (curve[i - 1], curve[i]);
        if t1 > t0 {
            y0 + (y1 - y0) * (t - t0) / (t1 - t0)
        } else {
            y1
        }
    }
}

/// The mean of the curves at each time of the first one, with the
/// half-width of its 95 % interval there (NaN for a single curve).
pub fn mean_curve(curves: &[&[(f64, f64)]]) -> Vec<(f64, f64, f64)> {
    let Some(first) = curves.first() else {
        return Vec::new();
    };
    first
        .iter()
        .map(|&(t, _)| {
            let values: Vec<f64> = curves
                .iter()
                .filter(|c| !c.is_empty())
                .map(|c| value_at(c, t))
                .collect();
            match Estimate::of(&values) {
                Some(e) => (t, e.mean, e.interval.map_or(f64::NAN, |i| i.half_width)),
                None => (t, f64::NAN, f64::NAN),
            }
        })
        .collect()
}

fn plot_curves(
    path: &Path,
    scene: &Scene,
    curves: &[(u64, Vec<(f64, f64)>)],
) -> Result<(), String> {
    let slices: Vec<&[(f64, f64)]> = curves.iter().map(|(_, c)| c.as_slice()).collect();
    let n = curves.len();
    let mean = MeanCurve {
        label: format!("mean of {n} seeds"),
        band_label: if n > 1 {
            format!(
                "{:.0} % interval of the mean (Student t)",
                100.0 * CONFIDENCE
            )
        } else {
            "no interval from one run".into()
        },
        points: mean_curve(&slices),
    };
    let labelled: Vec<(String, Vec<(f64, f64)>)> = curves
        .iter()
        .map(|(s, c)| (format!("seed {s}"), c.clone()))
        .collect();
    plot::ensemble_png(
        path,
        &format!("{}: deceleration over {n} bed realisations", scene.name),
        &labelled,
        &mean,
        scene.output.reference_peak_g,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_console_line_gives_the_interval_as_a_percentage() {
        let e = Estimate::of(&[1060.0, 1104.1, 1127.9]);
        assert_eq!(
            describe_peak(e.clone(), None),
            "peak deceleration 1097.3 g ± 7.8 % (95 %, n = 3)"
        );
        assert_eq!(
            describe_peak(e, Some(1195.0)),
            "peak deceleration 1097.3 g ± 7.8 % (95 %, n = 3); against the measured 1195 g: -8.2 % (95 % interval -15.3 % to -1.0 %)"
        );
        let one = describe_peak(Estimate::of(&[1060.0]), Some(1195.0));
        assert!(
            one.contains("1060.0 g") && one.contains("no interval"),
            "{one}"
        );
        assert!(describe_peak(None, None).contains("no seed completed"));
    }

    #[test]
    fn the_mean_curve_is_the_pointwise_mean_with_its_band() {
        let a = [(0.0, 0.0), (1.0, 10.0), (2.0, 20.0)];
        let b = [(0.0, 2.0), (1.0, 14.0), (2.0, 22.0)];
        // A curve on another grid is interpolated at the first one's times.
        let c = [(0.0, 1.0), (2.0, 21.0)];
        let m = mean_curve(&[&a[..], &b[..], &c[..]]);
        assert_eq!(m.len(), 3);
        for (p, want) in m.iter().zip([1.0, 35.0 / 3.0, 21.0]) {
            assert!((p.1 - want).abs() < 1e-12, "{m:?}");
        }
        let half = Estimate::of(&[10.0, 14.0, 11.0])
            .unwrap()
            .interval
            .unwrap()
            .half_width;
        assert!((m[1].2 - half).abs() < 1e-12);
        let single = mean_curve(&[&a[..]]);
        assert_eq!(single[1].1, 10.0);
        assert!(single[1].2.is_nan());
    }
}
