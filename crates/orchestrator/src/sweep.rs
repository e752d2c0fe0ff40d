//! `cosim sweep`: the sensitivity study as one command. Each `--param
//! key=v1,v2,...` is varied on its own from the scene's values (one at a
//! time, not a Cartesian product); every variant runs as a child `cosim run
//! --set key=value` process into `DIR/<key>=<value>/`, so a crash or a refused
//! variant is recorded in the table and the sweep goes on.
//!
//! Output: `DIR/sweep.csv` and `DIR/sweep.json` (one row per variant: the
//! parameter, its value, the impact metrics, wall time, status, error), and
//! plots: `DIR/<metric>.png` (metric against the parameter) and
//! `DIR/curves.png` (overlaid deceleration curves). With several parameters
//! the plots are prefixed by the key: `DIR/<key>.<metric>.png`.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::Instant;

use cosim_scene::Scene;
use serde::Serialize;

use crate::plot;

/// The metrics of a variant tabulated and plotted, with their units.
pub const METRICS: [(&str, &str); 5] = [
    ("peak_deceleration_g", "peak deceleration [g]"),
    ("time_of_peak_s", "time of peak [s]"),
    ("rebound_velocity_m_s", "rebound velocity [m/s]"),
    ("impact_duration_s", "impact duration [s]"),
    ("max_penetration_m", "max penetration [m]"),
];

/// The bed figures of a variant tabulated beside the metrics (from
/// `summary.json`), so a sweep shows whether the packing was held.
pub const BED_COLUMNS: [&str; 4] = [
    "particles",
    "bed_interior_packing_fraction",
    "bed_impact_zone_packing_fraction",
    "bed_settle_friction",
];

/// One swept parameter and its values (value text as given).
#[derive(Clone, Debug, PartialEq)]
pub struct Param {
    pub key: String,
    pub values: Vec<String>,
}

/// Splits `v1,v2,...` at commas outside brackets, braces and quotes, so
/// inline tables and arrays are one value.
pub fn split_values(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut depth = 0i32;
    let mut quote: Option<char> = None;
    let mut cur = String::new();
    for c in text.chars() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => depth -= 1,
            (None, ',') if depth == 0 => {
                out.push(cur.trim().to_string());
                cur.clear();
                continue;
            }
            _ => {}
        }
        cur.push(c);
    }
    out.push(cur.trim().to_string());
    out.retain(|v| !v.is_empty());
    out
}

/// Parses one `--param key=v1,v2,...`.
pub fn parse_param(text: &str) -> Result<Param, String> {
    let (key, values) = cosim_scene::overrides::split_assignment(text)
        .map_err(|e| format!("--param: {e} (KEY=V1,V2,...)"))?;
    let values = split_values(&values);
    if values.is_empty() {
        return Err(format!("--param {key}: no values"));
    }
    Ok(Param { key, values })
}

/// A folder name for a variant: `key=value` with characters outside
/// `[A-Za-z0-9._=+-]` replaced by `_`.
pub fn variant_dir_name(key: &str, value: &str) -> String {
    format!("{key}={value}")
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._=+-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// What one child run gave.
#[derive(Clone, Debug, Serialize)]
pub struct VariantResult {
    /// Output folder of the run.
    pub dir: PathBuf,
    /// `completed`, `failed` (the run, or its bed preparation, stopped
    /// early) or `refused` (the scene or the variant was not accepted).
    pub status: String,
    pub error: Option<String>,
    /// Wall time of the lock-step run (bed preparation excluded) \[s\].
    pub wall_time_s: f64,
    /// The child's `summary.json`, when it wrote one.
    pub summary: Option<serde_json::Value>,
}

impl VariantResult {
    /// A metric from the summary, when present.
    pub fn metric(&self, name: &str) -> Option<f64> {
        self.summary.as_ref()?.get(name)?.as_f64()
    }
}

/// Runs `cosim run SCENE -o DIR --overwrite --single --set k=v ...` as a
/// child process (the current executable; one run even when the scene has
/// an `[ensemble]`), its console output in the capped log `DIR/console.log`:
/// a variant's folder left by an earlier sweep or study into the same folder
/// is cleared.
pub fn run_child(scene: &Path, overrides: &[(String, String)], dir: &Path) -> VariantResult {
    let refused = |e: String| VariantResult {
        dir: dir.to_path_buf(),
        status: "refused".into(),
        error: Some(e),
        wall_time_s: f64::NAN,
        summary: None,
    };
    if let Err(e) = std::fs::create_dir_all(dir) {
        return refused(format!("cannot create {}: {e}", dir.display()));
    }
    let log = dir.join("console.log");
    let (mut pump, out, err) = match crate::capped_log::LogPump::start(&log, false) {
        Ok(p) => p,
        Err(e) => return refused(format!("cannot create {}: {e}", log.display())),
    };
    let mut cmd = Command::new(crate::children::SELF_EXE);
    cmd.arg0(crate::children::self_name())
        .arg("run")
        .arg(scene)
        .arg("-o")
        .arg(dir)
        .arg("--overwrite")
        .arg("--single")
        .env(crate::output_folder::CONSOLE_LOG_ENV, &log);
    for (k, v) in overrides {
        cmd.arg("--set").arg(format!("{k}={v}"));
    }
    let clock = Instant::now();
    let status = cmd.stdin(Stdio::null()).stdout(out).stderr(err).status();
    let elapsed = clock.elapsed().as_secs_f64();
    // The command holds the pipe's write ends until dropped; the pump ends
    // once they are all closed.
    drop(cmd);
    pump.finish(crate::capped_log::PUMP_GRACE);
    let status = match status {
        Ok(s) => s,
        Err(e) => return refused(format!("cannot start cosim run: {e}")),
    };
    let summary: Option<serde_json::Value> = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let last_error = || {
        std::fs::read_to_string(&log)
            .ok()
            .and_then(|t| {
                t.lines()
                    .rev()
                    .find(|l| l.starts_with("error: "))
                    .map(|l| l.trim_start_matches("error: ").to_string())
            })
            .unwrap_or_else(|| format!("cosim run exited with {status}"))
    };
    match (status.success(), summary) {
        (true, Some(s)) => VariantResult {
            dir: dir.to_path_buf(),
            status: "completed".into(),
            error: None,
            wall_time_s: s["wall_time_s"].as_f64().unwrap_or(elapsed),
            summary: Some(s),
        },
        (_, Some(s)) => VariantResult {
            dir: dir.to_path_buf(),
            status: "failed".into(),
            error: s["error"]
                .as_str()
                .map(String::from)
                .or_else(|| Some(last_error())),
            wall_time_s: s["wall_time_s"].as_f64().unwrap_or(elapsed),
            summary: Some(s),
        },
        (_, None) if status.code() == Some(2) => refused(last_error()),
        (_, None) => VariantResult {
            status: "failed".into(),
            ..refused(last_error())
        },
    }
}

/// Quotes a CSV field when it needs it.
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Formats an optional number for a CSV cell (empty when absent).
pub fn csv_number(v: Option<f64>) -> String {
    v.filter(|x| x.is_finite())
        .map(|x| format!("{x}"))
        .unwrap_or_default()
}

/// One row of the sweep table.
#[derive(Clone, Debug, Serialize)]
struct Row {
    parameter: String,
    value: String,
    peak_deceleration_g: Option<f64>,
    time_of_peak_s: Option<f64>,
    rebound_velocity_m_s: Option<f64>,
    impact_duration_s: Option<f64>,
    max_penetration_m: Option<f64>,
    particles: Option<f64>,
    bed_interior_packing_fraction: Option<f64>,
    bed_impact_zone_packing_fraction: Option<f64>,
    bed_settle_friction: Option<f64>,
    wall_time_s: Option<f64>,
    status: String,
    error: Option<String>,
    dir: String,
}

/// `cosim sweep`: exit 0 when the table was written (failed variants are
/// rows), 2 when a parameter is refused for every value (a bad key) or the
/// arguments are wrong.
///
/// `base` overrides (a preset's) apply to the scene and every variant.
pub fn sweep_command(
    scene_path: &Path,
    base: &[(String, String)],
    params: &[String],
    output: Option<PathBuf>,
) -> ExitCode {
    let params: Vec<Param> = match params.iter().map(|p| parse_param(p)).collect() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let with = |k: &str, v: &str| {
        let mut o = base.to_vec();
        o.push((k.to_string(), v.to_string()));
        o
    };
    let base_scene = match cosim_scene::load_with_overrides(scene_path, base) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    // Load every variant before running any: a key that exists for no value
    // is an error in the command, a value refused alone is a recorded row.
    let mut variants: Vec<(String, String, Result<Scene, String>)> = Vec::new();
    for p in &params {
        let loaded: Vec<Result<Scene, String>> = p
            .values
            .iter()
            .map(|v| {
                cosim_scene::load_with_overrides(scene_path, &with(&p.key, v))
                    .map_err(|e| e.to_string())
            })
            .collect();
        if let Some(Err(first)) = loaded.iter().find(|r| r.is_err()) {
            if loaded.iter().all(Result::is_err) {
                eprintln!("error: --param {}: {first}", p.key);
                return ExitCode::from(2);
            }
        }
        for (v, s) in p.values.iter().zip(loaded) {
            variants.push((p.key.clone(), v.clone(), s));
        }
    }
    let (dir, _lock) = match crate::output_folder::take_for_children(
        output,
        &format!("{}-sweep", base_scene.name),
    ) {
        Ok(taken) => taken,
        Err(code) => return code,
    };
    let total = variants.len();
    let mut rows = Vec::new();
    let mut curves: Vec<Curve> = Vec::new();
    for (i, (key, value, scene)) in variants.iter().enumerate() {
        let vdir = dir.join(variant_dir_name(key, value));
        eprintln!("[{}/{total}] {key}={value} ...", i + 1);
        let r = match scene {
            Ok(_) => run_child(scene_path, &with(key, value), &vdir),
            Err(e) => VariantResult {
                dir: vdir.clone(),
                status: "refused".into(),
                error: Some(e.clone()),
                wall_time_s: f64::NAN,
                summary: None,
            },
        };
        match &r.error {
            None => eprintln!(
                "    completed in {:.2} s: peak {:.2} g, rebound {:.4} m/s",
                r.wall_time_s,
                r.metric("peak_deceleration_g").unwrap_or(f64::NAN),
                r.metric("rebound_velocity_m_s").unwrap_or(f64::NAN)
            ),
            Some(e) => eprintln!("    {}: {e}", r.status),
        }
        if let Ok(s) = scene {
            if r.summary.is_some() {
                if let Ok(Some(c)) = plot::deceleration_curve(s, &vdir) {
                    curves.push((key.clone(), value.clone(), c));
                }
            }
        }
        rows.push(Row {
            parameter: key.clone(),
            value: value.clone(),
            peak_deceleration_g: r.metric("peak_deceleration_g"),
            time_of_peak_s: r.metric("time_of_peak_s"),
            rebound_velocity_m_s: r.metric("rebound_velocity_m_s"),
            impact_duration_s: r.metric("impact_duration_s"),
            max_penetration_m: r.metric("max_penetration_m"),
            particles: r.metric(BED_COLUMNS[0]),
            bed_interior_packing_fraction: r.metric(BED_COLUMNS[1]),
            bed_impact_zone_packing_fraction: r.metric(BED_COLUMNS[2]),
            bed_settle_friction: r.metric(BED_COLUMNS[3]),
            wall_time_s: Some(r.wall_time_s).filter(|w| w.is_finite()),
            status: r.status.clone(),
            error: r.error.clone(),
            dir: r.dir.display().to_string(),
        });
    }
    if let Err(e) = write_tables(&dir, &rows) {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    for p in &params {
        let prefix = if params.len() == 1 {
            String::new()
        } else {
            format!("{}.", variant_dir_name(&p.key, "").trim_end_matches('='))
        };
        if let Err(e) = plot_param(&dir, &prefix, p, &rows, &curves, &base_scene) {
            eprintln!("warning: plots of {}: {e}", p.key);
        }
    }
    let done = rows.iter().filter(|r| r.status == "completed").count();
    println!(
        "sweep: {done}/{total} variants completed; table {} and plots in {}",
        dir.join("sweep.csv").display(),
        dir.display()
    );
    ExitCode::SUCCESS
}

fn write_tables(dir: &Path, rows: &[Row]) -> Result<(), crate::output::WriteError> {
    let mut csv = String::from("parameter,value");
    for (m, _) in METRICS {
        csv.push(',');
        csv.push_str(m);
    }
    for c in BED_COLUMNS {
        csv.push(',');
        csv.push_str(c);
    }
    csv.push_str(",wall_time_s,status,error\n");
    for r in rows {
        let cells = [
            csv_field(&r.parameter),
            csv_field(&r.value),
            csv_number(r.peak_deceleration_g),
            csv_number(r.time_of_peak_s),
            csv_number(r.rebound_velocity_m_s),
            csv_number(r.impact_duration_s),
            csv_number(r.max_penetration_m),
            csv_number(r.particles),
            csv_number(r.bed_interior_packing_fraction),
            csv_number(r.bed_impact_zone_packing_fraction),
            csv_number(r.bed_settle_friction),
            csv_number(r.wall_time_s),
            csv_field(&r.status),
            csv_field(r.error.as_deref().unwrap_or("")),
        ];
        csv.push_str(&cells.join(","));
        csv.push('\n');
    }
    crate::atomic_file::write(&dir.join("sweep.csv"), csv.as_bytes())?;
    let json = serde_json::to_string_pretty(rows).expect("json");
    crate::atomic_file::write(&dir.join("sweep.json"), format!("{json}\n").as_bytes())
}

/// One variant's deceleration curve: its key, its value and the (t \[s\], g) points.
type Curve = (String, String, Vec<(f64, f64)>);

fn plot_param(
    dir: &Path,
    prefix: &str,
    p: &Param,
    rows: &[Row],
    curves: &[Curve],
    base: &Scene,
) -> Result<(), String> {
    let mine: Vec<&Row> = rows.iter().filter(|r| r.parameter == p.key).collect();
    let numeric: Option<Vec<f64>> = p.values.iter().map(|v| v.parse::<f64>().ok()).collect();
    let x_of = |value: &str| match &numeric {
        Some(_) => value.parse::<f64>().unwrap_or(f64::NAN),
        None => p.values.iter().position(|v| v == value).unwrap_or(0) as f64,
    };
    let ticks: Option<&[String]> = if numeric.is_some() {
        None
    } else {
        Some(&p.values)
    };
    for (m, desc) in METRICS {
        let points: Vec<(f64, f64)> = mine
            .iter()
            .filter_map(|r| {
                let y = match m {
                    "peak_deceleration_g" => r.peak_deceleration_g,
                    "time_of_peak_s" => r.time_of_peak_s,
                    "rebound_velocity_m_s" => r.rebound_velocity_m_s,
                    "impact_duration_s" => r.impact_duration_s,
                    _ => r.max_penetration_m,
                }?;
                Some((x_of(&r.value), y))
            })
            .collect();
        plot::metric_png(
            &dir.join(format!("{prefix}{m}.png")),
            &format!("{}: {desc} against {}", base.name, p.key),
            &p.key,
            desc,
            &points,
            ticks,
        )?;
    }
    let overlaid: Vec<(String, Vec<(f64, f64)>)> = curves
        .iter()
        .filter(|(k, _, _)| *k == p.key)
        .map(|(k, v, c)| (format!("{k} = {v}"), c.clone()))
        .collect();
    plot::curves_png(
        &dir.join(format!("{prefix}curves.png")),
        &format!("{}: deceleration for each {}", base.name, p.key),
        &overlaid,
        base.output.reference_peak_g,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_split_outside_brackets() {
        assert_eq!(split_values("0.3, 0.9"), vec!["0.3", "0.9"]);
        assert_eq!(
            split_values("{kn=1,kt=2},[1,2],\"a,b\""),
            vec!["{kn=1,kt=2}", "[1,2]", "\"a,b\""]
        );
        let p = parse_param("particles.radius=15e-3,20e-3").unwrap();
        assert_eq!(p.key, "particles.radius");
        assert_eq!(p.values.len(), 2);
        assert!(parse_param("restitution=").is_err());
        assert!(parse_param("restitution").is_err());
    }

    #[test]
    fn variant_folders_are_plain_names() {
        assert_eq!(variant_dir_name("restitution", "0.3"), "restitution=0.3");
        assert_eq!(
            variant_dir_name("dem.linear", "{kn=1, kt=2}"),
            "dem.linear=_kn=1__kt=2_"
        );
    }
}
