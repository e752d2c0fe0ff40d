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
    /// A metric from the summary, when present: a run's value, or an
    /// ensemble's mean over its completed seeds.
    pub fn metric(&self, name: &str) -> Option<f64> {
        match self.estimate(name) {
            Some(e) => e["mean"].as_f64(),
            None => self.summary.as_ref()?.get(name)?.as_f64(),
        }
    }

    /// An ensemble's statistics of a metric or bed figure (n, mean, sd,
    /// 95 % interval, as its `summary.json` gives them); none for one run.
    pub fn estimate(&self, name: &str) -> Option<&serde_json::Value> {
        let s = self.summary.as_ref()?;
        s.get("seeds_completed")?;
        s["metrics"].get(name).or_else(|| s["bed"].get(name))
    }
}

/// Runs `cosim run SCENE -o DIR --overwrite --single --set k=v ...` as a
/// child process: see [`run_child_as`].
pub fn run_child(scene: &Path, overrides: &[(String, String)], dir: &Path) -> VariantResult {
    run_child_as(scene, overrides, dir, None)
}

/// Runs `cosim run SCENE -o DIR --overwrite --single --set k=v ...` as a
/// child process (the current executable; one run even when the scene has
/// an `[ensemble]`), or with `seeds` an ensemble over those bed seeds
/// (`--seeds` instead of `--single`), its console output in the capped log
/// `DIR/console.log`: a variant's folder left by an earlier sweep or study
/// into the same folder is cleared. The child leads its own process group;
/// a stop request ([`crate::interrupt`]) reaches it as SIGINT, and it stops
/// by itself when this process dies.
pub fn run_child_as(
    scene: &Path,
    overrides: &[(String, String)],
    dir: &Path,
    seeds: Option<&str>,
) -> VariantResult {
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
        .env(crate::output_folder::CONSOLE_LOG_ENV, &log)
        .env(
            crate::interrupt::PARENT_PID_ENV,
            std::process::id().to_string(),
        )
        .process_group(0);
    match seeds {
        Some(s) => cmd.arg("--seeds").arg(s),
        None => cmd.arg("--single"),
    };
    for (k, v) in overrides {
        cmd.arg("--set").arg(format!("{k}={v}"));
    }
    let clock = Instant::now();
    let status = cmd
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        .spawn()
        .and_then(|mut child| {
            let mut told = false;
            loop {
                if let Some(s) = child.try_wait()? {
                    return Ok(s);
                }
                if !told && crate::interrupt::requested() {
                    told = true;
                    if let Some(pid) = rustix::process::Pid::from_raw(child.id() as i32) {
                        let _ =
                            rustix::process::kill_process_group(pid, rustix::process::Signal::INT);
                    }
                }
                std::thread::sleep(CHILD_POLL);
            }
        });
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
    let last_error =
        || last_console_error(&log).unwrap_or_else(|| format!("cosim run exited with {status}"));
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

/// How often a waiting sweep looks at its child and at a stop request.
const CHILD_POLL: std::time::Duration = std::time::Duration::from_millis(20);

/// The last `error: ` line of a console log, without the prefix.
fn last_console_error(log: &Path) -> Option<String> {
    std::fs::read_to_string(log).ok().and_then(|t| {
        t.lines()
            .rev()
            .find(|l| l.starts_with("error: "))
            .map(|l| l.trim_start_matches("error: ").to_string())
    })
}

impl VariantResult {
    /// A finished run read back from its folder, as [`run_child_as`] would
    /// have returned it (for `cosim collect`): `completed` or `failed` as
    /// its `summary.json` says; `running` while a process holds the
    /// folder's lock; `missing` when it has no summary (never run, or
    /// killed before it wrote one), with the console's last error if any.
    pub fn from_folder(dir: &Path) -> VariantResult {
        let missing = |status: &str, e: String| VariantResult {
            dir: dir.to_path_buf(),
            status: status.into(),
            error: Some(e),
            wall_time_s: f64::NAN,
            summary: None,
        };
        if let Err(e @ crate::output_folder::FolderError::Busy { .. }) =
            crate::output_folder::check(dir, crate::output_folder::Contents::Keep)
        {
            return missing("running", e.to_string());
        }
        let path = dir.join("summary.json");
        let Some(s) = std::fs::read_to_string(&path)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        else {
            let why = last_console_error(&dir.join("console.log")).map_or_else(
                || format!("no {}: not run, or not finished", path.display()),
                |e| format!("no {}: {e}", path.display()),
            );
            return missing("missing", why);
        };
        let completed = s["status"] == "completed";
        VariantResult {
            dir: dir.to_path_buf(),
            status: if completed { "completed" } else { "failed" }.into(),
            error: (!completed).then(|| {
                s["error"]
                    .as_str()
                    .map(String::from)
                    .or_else(|| last_console_error(&dir.join("console.log")))
                    .unwrap_or_else(|| format!("{}: status {}", path.display(), s["status"]))
            }),
            wall_time_s: s["wall_time_s"].as_f64().unwrap_or(f64::NAN),
            summary: Some(s),
        }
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
    /// With `--seeds`: per metric the ensemble's n, mean, sd and interval.
    #[serde(skip_serializing_if = "Option::is_none")]
    statistics: Option<serde_json::Map<String, serde_json::Value>>,
    /// With `--seeds`: seeds completed.
    #[serde(skip_serializing_if = "Option::is_none")]
    seeds_completed: Option<usize>,
    /// With `--seeds`: the metrics whose interval does not overlap that of
    /// the previous value of the same parameter.
    #[serde(skip_serializing_if = "Option::is_none")]
    resolved_from_previous: Option<String>,
    /// With `--seeds`: the sd and interval cells of each metric.
    #[serde(skip)]
    spread_cells: Vec<[String; 3]>,
}

/// The metric names of [`METRICS`].
fn metric_names() -> Vec<&'static str> {
    METRICS.iter().map(|(m, _)| *m).collect()
}

/// `cosim sweep`: exit 0 when the table was written (failed variants are
/// rows), 1 when stopped by Ctrl-C (after writing the table), 2 when a
/// parameter is refused for every value (a bad key) or the arguments are
/// wrong. With `--emit-slurm` it writes the job array and runs nothing.
///
/// `base` overrides (a preset's) apply to the scene and every variant.
pub fn sweep_command(
    scene_path: &Path,
    base: &[(String, String)],
    params: &[String],
    output: Option<PathBuf>,
    exec: &crate::variant_jobs::Execution,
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
    let seeds = match crate::variant_jobs::seeds_for(&base_scene, scene_path, exec) {
        Ok(s) => s,
        Err(code) => return code,
    };
    let threads = crate::variant_jobs::threads_for(exec);
    // Load every variant before running any: a key that exists for no value
    // is an error in the command, a value refused alone is a recorded row.
    let mut jobs: Vec<crate::plan::Job> = Vec::new();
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
            let mut overrides = with(&p.key, v);
            overrides.extend(crate::variant_jobs::dem_threads(
                scene_path, &overrides, threads,
            ));
            jobs.push(crate::plan::Job {
                label: format!("{}={v}", p.key),
                group: p.key.clone(),
                value: v.clone(),
                folder: variant_dir_name(&p.key, v),
                overrides,
                refused: s.err(),
            });
        }
    }
    let plan = crate::plan::Plan {
        command: "sweep".into(),
        scene: crate::plan::absolute(scene_path),
        base: base.to_vec(),
        params: params
            .iter()
            .map(|p| (p.key.clone(), p.values.clone()))
            .collect(),
        seeds,
        jobs,
    };
    let folder = exec.emit_slurm.clone().or(output);
    let (dir, _lock) = match crate::output_folder::take_for_children(
        folder,
        &format!("{}-sweep", base_scene.name),
    ) {
        Ok(taken) => taken,
        Err(code) => return code,
    };
    if exec.emit_slurm.is_some() {
        return crate::slurm::emit_command(&dir, &plan, &base_scene.name, exec);
    }
    if let Err(e) = plan.write(&dir) {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    crate::interrupt::install();
    let picked: Vec<usize> = (0..plan.jobs.len()).collect();
    let results = crate::variant_jobs::run(
        &plan,
        &dir,
        &picked,
        exec.jobs,
        &|i: usize, r: &VariantResult| crate::variant_jobs::report(&plan.jobs[i].label, r),
    );
    let code = tabulate(&dir, &plan, &results, &base_scene);
    crate::variant_jobs::finish(&dir, &plan, &results, "variants", code)
}

/// Writes the sweep's table and plots from its variants' results (in the
/// plan's order); exit 0 once the table is written.
pub(crate) fn tabulate(
    dir: &Path,
    plan: &crate::plan::Plan,
    results: &[VariantResult],
    base_scene: &Scene,
) -> ExitCode {
    let seeds = plan.seeds.is_some();
    let names = metric_names();
    let mut rows: Vec<Row> = Vec::new();
    let mut curves: Vec<Curve> = Vec::new();
    for (i, (job, r)) in plan.jobs.iter().zip(results).enumerate() {
        if job.refused.is_none() && r.summary.is_some() {
            if let Ok(s) = cosim_scene::load_with_overrides(&plan.scene, &job.overrides) {
                if let Some(c) = crate::variant_stats::curve(&s, r, seeds) {
                    curves.push((job.group.clone(), job.value.clone(), c));
                }
            }
        }
        let previous = (i > 0 && plan.jobs[i - 1].group == job.group).then(|| &results[i - 1]);
        rows.push(Row {
            parameter: job.group.clone(),
            value: job.value.clone(),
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
            statistics: seeds
                .then(|| crate::variant_stats::statistics_json(r, &names))
                .flatten(),
            seeds_completed: seeds
                .then(|| crate::variant_stats::seeds_completed(r))
                .flatten(),
            resolved_from_previous: seeds.then(|| {
                previous.map_or_else(String::new, |p| {
                    crate::variant_stats::resolved_list(p, r, &names)
                })
            }),
            spread_cells: if seeds {
                names
                    .iter()
                    .map(|m| crate::variant_stats::cells(r, m))
                    .collect()
            } else {
                Vec::new()
            },
        });
    }
    if let Err(e) = write_tables(dir, &rows, seeds) {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    for (key, values) in &plan.params {
        let p = Param {
            key: key.clone(),
            values: values.clone(),
        };
        let prefix = if plan.params.len() == 1 {
            String::new()
        } else {
            format!("{}.", variant_dir_name(&p.key, "").trim_end_matches('='))
        };
        if let Err(e) = plot_param(dir, &prefix, &p, &rows, &curves, base_scene) {
            eprintln!("warning: plots of {}: {e}", p.key);
        }
    }
    if base_scene.wheel.is_some() {
        if let Err(e) = crate::wheel_curve::write(dir, plan, results, base_scene) {
            eprintln!("warning: the wheel's table and plots: {e}");
        }
    }
    let done = rows.iter().filter(|r| r.status == "completed").count();
    println!(
        "sweep: {done}/{} variants completed; table {} and plots in {}",
        rows.len(),
        dir.join("sweep.csv").display(),
        dir.display()
    );
    ExitCode::SUCCESS
}

fn write_tables(dir: &Path, rows: &[Row], seeds: bool) -> Result<(), crate::output::WriteError> {
    let mut csv = String::from("parameter,value");
    for (m, _) in METRICS {
        csv.push(',');
        csv.push_str(m);
        if seeds {
            for h in crate::variant_stats::header(m) {
                csv.push(',');
                csv.push_str(&h);
            }
        }
    }
    for c in BED_COLUMNS {
        csv.push(',');
        csv.push_str(c);
    }
    if seeds {
        csv.push_str(",seeds_completed,resolved_from_previous");
    }
    csv.push_str(",wall_time_s,status,error\n");
    for r in rows {
        let means = [
            r.peak_deceleration_g,
            r.time_of_peak_s,
            r.rebound_velocity_m_s,
            r.impact_duration_s,
            r.max_penetration_m,
        ];
        let mut cells = vec![csv_field(&r.parameter), csv_field(&r.value)];
        for (k, mean) in means.iter().enumerate() {
            cells.push(csv_number(*mean));
            if let Some(spread) = r.spread_cells.get(k) {
                cells.extend(spread.iter().cloned());
            }
        }
        cells.extend([
            csv_number(r.particles),
            csv_number(r.bed_interior_packing_fraction),
            csv_number(r.bed_impact_zone_packing_fraction),
            csv_number(r.bed_settle_friction),
        ]);
        if seeds {
            cells.push(r.seeds_completed.map(|n| n.to_string()).unwrap_or_default());
            cells.push(csv_field(r.resolved_from_previous.as_deref().unwrap_or("")));
        }
        cells.extend([
            csv_number(r.wall_time_s),
            csv_field(&r.status),
            csv_field(r.error.as_deref().unwrap_or("")),
        ]);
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
        // With --seeds: each mean's 95 % interval as an error bar.
        let bars: Vec<(f64, f64, f64)> = mine
            .iter()
            .filter_map(|r| {
                let s = r.statistics.as_ref()?.get(m)?;
                Some((
                    x_of(&r.value),
                    s["ci95_low"].as_f64()?,
                    s["ci95_high"].as_f64()?,
                ))
            })
            .collect();
        plot::metric_png(
            &dir.join(format!("{prefix}{m}.png")),
            &format!("{}: {desc} against {}", base.name, p.key),
            &p.key,
            desc,
            &points,
            &bars,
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
