//! `cosim calibrate SCENE --target FILE --param KEY=LO..HI ...`: fits scene
//! keys so the simulated impact metrics match measured ones.
//!
//! Objective: χ² = Σ ((simᵢ − targetᵢ)/σᵢ)² over the target's metrics, with
//! σᵢ² = σ²(target) + SE²(sim), SE the standard error of the ensemble mean
//! when each evaluation runs several bed seeds (`--seeds`), so the bed
//! realisation scatter counts as noise. Every evaluation runs the scene as
//! child `cosim run` processes (the sweep's [`run_child`]) into
//! `DIR/eval-K/` (`DIR/eval-K/seed-S/` with seeds).
//!
//! Optimiser: Nelder–Mead (argmin) in the logistic coordinates of
//! [`CalibrationParam`], from the middle of every range, stopped after
//! `--evaluations` runs of the objective or when the simplex's χ² values
//! agree within [`CHI2_TOLERANCE`] (a point the simplex returns to is not
//! run again: runs are deterministic). Uncertainty: the Gauss–Newton
//! covariance ([`crate::covariance`]) from central differences over
//! ±[`JACOBIAN_STEP`] of each range at the best point (2 evaluations per
//! parameter beyond the budget).
//!
//! Output in `DIR`: `evaluations.csv`, `calibration.json`,
//! `calibration.png` (target and fitted metrics) and `calibrated.toml` (the
//! scene with the fitted values).

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use argmin::core::{CostFunction, Executor, State};
use argmin::solver::neldermead::NelderMead;
use serde_json::{json, Value};

use crate::calibration_param::CalibrationParam;
use crate::calibration_target::{read_target, Target};
use crate::covariance;
use crate::stats::Estimate;
use crate::sweep::{csv_field, csv_number, run_child};

/// Nelder–Mead stops when the standard deviation of χ² over its simplex is
/// below this (χ² is dimensionless; 0.01 is far below its noise).
pub const CHI2_TOLERANCE: f64 = 0.01;

/// Half-width of the difference step of the Jacobian, as a share of each
/// range: wide enough to average over the impact's chaotic response to
/// small changes, narrow enough to stay near the optimum.
pub const JACOBIAN_STEP: f64 = 0.1;

/// Initial simplex: each vertex moves one coordinate by this (from the
/// middle of the range: 12 % of the range).
const SIMPLEX_STEP: f64 = 0.5;

/// The simulated metrics of one evaluation: mean and standard error.
#[derive(Clone, Debug)]
struct Simulated {
    mean: f64,
    /// Standard error of the mean over seeds (0 for one run).
    se: f64,
}

/// One run of the objective.
#[derive(Clone, Debug)]
struct Evaluation {
    /// `search` (optimiser) or `jacobian` (uncertainty).
    phase: &'static str,
    values: Vec<f64>,
    /// Per target metric (target order); None where no completed run gave it.
    metrics: Vec<Option<Simulated>>,
    chi2: f64,
    status: String,
    error: Option<String>,
}

impl Evaluation {
    /// The whitened residuals (sim − target)/σ, target order; none unless
    /// every run of the evaluation completed.
    fn residuals(&self, target: &Target) -> Option<Vec<f64>> {
        if self.status != "completed" {
            return None;
        }
        target
            .values()
            .zip(&self.metrics)
            .map(|(t, m)| {
                let m = m.as_ref()?;
                Some((m.mean - t.value) / (t.sigma * t.sigma + m.se * m.se).sqrt())
            })
            .collect()
    }
}

/// Runs evaluations and records them.
struct Evaluator<'a> {
    scene: &'a Path,
    base: &'a [(String, String)],
    params: &'a [CalibrationParam],
    target: &'a Target,
    seeds: Option<Vec<u64>>,
    dir: &'a Path,
    budget: usize,
    done: Vec<Evaluation>,
}

impl Evaluator<'_> {
    /// Runs the scene at `values` and records it.
    fn evaluate(&mut self, phase: &'static str, values: &[f64]) -> Evaluation {
        let k = self.done.len() + 1;
        let edir = self.dir.join(format!("eval-{k}"));
        let mut overrides = self.base.to_vec();
        for (p, v) in self.params.iter().zip(values) {
            overrides.push((p.key.clone(), format!("{v}")));
        }
        let runs: Vec<crate::sweep::VariantResult> = match &self.seeds {
            None => vec![run_child(self.scene, &overrides, &edir)],
            Some(seeds) => seeds
                .iter()
                .map(|s| {
                    let mut o = overrides.clone();
                    o.push(("bed.seed".into(), s.to_string()));
                    run_child(self.scene, &o, &crate::ensemble::seed_dir(&edir, *s))
                })
                .collect(),
        };
        let completed: Vec<_> = runs.iter().filter(|r| r.status == "completed").collect();
        let metrics: Vec<Option<Simulated>> = self
            .target
            .keys()
            .map(|name| {
                let values: Vec<f64> = completed.iter().filter_map(|r| r.metric(name)).collect();
                if values.len() < completed.len().max(1) {
                    return None;
                }
                let e = Estimate::of(&values)?;
                Some(Simulated {
                    mean: e.mean,
                    se: e.sd.map_or(0.0, |sd| sd / (e.n as f64).sqrt()),
                })
            })
            .collect();
        let failed = runs.iter().find(|r| r.status != "completed");
        let mut eval = Evaluation {
            phase,
            values: values.to_vec(),
            metrics,
            chi2: f64::INFINITY,
            status: if failed.is_some() {
                "failed"
            } else {
                "completed"
            }
            .into(),
            error: failed.and_then(|r| r.error.clone()),
        };
        if failed.is_none() {
            if let Some(r) = eval.residuals(self.target) {
                eval.chi2 = r.iter().map(|x| x * x).sum();
            }
        }
        let described: Vec<String> = self
            .params
            .iter()
            .zip(values)
            .map(|(p, v)| format!("{}={v:.6}", p.key))
            .chain(self.target.keys().zip(&eval.metrics).map(|(n, m)| match m {
                Some(m) => format!("{n} {:.5}", m.mean),
                None => format!("{n} -"),
            }))
            .collect();
        match &eval.error {
            None => eprintln!(
                "[{k}] {phase}: {}: chi2 {:.4}",
                described.join(", "),
                eval.chi2
            ),
            Some(e) => eprintln!(
                "[{k}] {phase}: {}: {}: {e}",
                described.join(", "),
                eval.status
            ),
        }
        self.done.push(eval.clone());
        if let Err(e) = write_evaluations(self.dir, self.params, self.target, &self.done) {
            eprintln!("warning: {e}");
        }
        eval
    }

    fn searches(&self) -> usize {
        self.done.iter().filter(|e| e.phase == "search").count()
    }
}

/// Signals that the evaluation budget is spent (ends the optimiser).
#[derive(Debug, thiserror::Error)]
#[error("the evaluation budget is spent")]
struct BudgetSpent;

/// The objective as argmin sees it: χ² of the logistic coordinates.
struct Objective<'a, 'b> {
    evaluator: &'b RefCell<Evaluator<'a>>,
}

impl CostFunction for Objective<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, u: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        let mut ev = self.evaluator.borrow_mut();
        if ev.searches() >= ev.budget {
            return Err(BudgetSpent.into());
        }
        let values: Vec<f64> = ev.params.iter().zip(u).map(|(p, &u)| p.value(u)).collect();
        // The simplex may come back to a vertex it has run: the runs are
        // deterministic, so the recorded χ² is the answer.
        if let Some(seen) = ev
            .done
            .iter()
            .find(|e| e.phase == "search" && e.values == values)
        {
            return Ok(seen.chi2);
        }
        Ok(ev.evaluate("search", &values).chi2)
    }
}

/// Why a calibration is refused before any run; each names the problem.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    #[error(transparent)]
    Param(#[from] crate::calibration_param::ParamError),
    #[error(transparent)]
    Target(#[from] crate::calibration_target::TargetError),
    #[error(transparent)]
    Seeds(#[from] crate::seeds::SeedsError),
    #[error("{0}")]
    Scene(String),
    #[error("--param {key}={low}..{high}: the scene is refused at {key}={value}: {message}")]
    RangeEnd {
        key: String,
        low: f64,
        high: f64,
        value: f64,
        message: String,
    },
    #[error(
        "--evaluations {0}: needs at least {1} (the initial simplex: one more than the parameters)"
    )]
    TooFewEvaluations(usize, usize),
}

/// The inputs of a calibration once checked: the parameters, the target,
/// the seeds (none: one run per evaluation) and the scene as loaded.
type CheckedInputs = (
    Vec<CalibrationParam>,
    Target,
    Option<Vec<u64>>,
    cosim_scene::Scene,
);

/// Checks the command's inputs: the params, the target and the scene at
/// every range end (loaded and preflighted like `cosim validate`).
fn check_inputs(
    scene_path: &Path,
    base: &[(String, String)],
    params: &[String],
    target: &Path,
    seeds: Option<&str>,
    evaluations: usize,
) -> Result<CheckedInputs, CalibrateError> {
    let params = CalibrationParam::parse_all(params)?;
    let target = read_target(target)?;
    let seeds = seeds.map(crate::seeds::parse_seeds).transpose()?;
    if evaluations < params.len() + 1 {
        return Err(CalibrateError::TooFewEvaluations(
            evaluations,
            params.len() + 1,
        ));
    }
    let scene = cosim_scene::load_with_overrides(scene_path, base)
        .map_err(|e| CalibrateError::Scene(e.to_string()))?;
    if seeds.is_some() && scene.bed.is_none() {
        return Err(CalibrateError::Scene(format!(
            "{}: --seeds needs a scene with a [bed] section",
            scene_path.display()
        )));
    }
    let folder = scene_path.parent().unwrap_or(Path::new("."));
    for p in &params {
        for value in [p.low, p.high] {
            let mut o = base.to_vec();
            o.push((p.key.clone(), format!("{value}")));
            let refused = |message: String| CalibrateError::RangeEnd {
                key: p.key.clone(),
                low: p.low,
                high: p.high,
                value,
                message,
            };
            let s = cosim_scene::load_with_overrides(scene_path, &o)
                .map_err(|e| refused(e.to_string()))?;
            crate::lockstep::preflight(&s, folder).map_err(refused)?;
        }
    }
    Ok((params, target, seeds, scene))
}

/// `cosim calibrate`: exit 0 with a fit, 1 when no evaluation completed or
/// the outputs could not be written, 2 when the inputs are refused.
pub fn calibrate_command(
    scene_path: &Path,
    base: &[(String, String)],
    params: &[String],
    target_path: &Path,
    seeds: Option<&str>,
    evaluations: usize,
    output: Option<PathBuf>,
) -> ExitCode {
    let (params, target, seeds, scene) =
        match check_inputs(scene_path, base, params, target_path, seeds, evaluations) {
            Ok(checked) => checked,
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(2);
            }
        };
    let (dir, _lock) =
        match crate::output_folder::take_for_children(output, &format!("{}-calibrate", scene.name))
        {
            Ok(taken) => taken,
            Err(code) => return code,
        };
    eprintln!(
        "calibrate: {} parameter(s), {} metric(s), at most {evaluations} evaluations{}",
        params.len(),
        target.len(),
        seeds
            .as_ref()
            .map(|s| format!(" of {} seeds each", s.len()))
            .unwrap_or_default()
    );
    let evaluator = RefCell::new(Evaluator {
        scene: scene_path,
        base,
        params: &params,
        target: &target,
        seeds,
        dir: &dir,
        budget: evaluations,
        done: Vec::new(),
    });
    let start = vec![0.0; params.len()];
    let mut simplex = vec![start.clone()];
    for j in 0..params.len() {
        let mut v = start.clone();
        v[j] += SIMPLEX_STEP;
        simplex.push(v);
    }
    let solver = NelderMead::new(simplex)
        .with_sd_tolerance(CHI2_TOLERANCE)
        .expect("a positive tolerance");
    let result = Executor::new(
        Objective {
            evaluator: &evaluator,
        },
        solver,
    )
    .configure(|s| s.max_iters(evaluations as u64))
    .run();
    let search_status = match &result {
        Ok(r) => match r.state().get_termination_reason() {
            Some(reason) => reason.text().to_string(),
            None => "stopped".into(),
        },
        Err(e) if e.downcast_ref::<BudgetSpent>().is_some() => {
            "evaluation budget spent".to_string()
        }
        Err(e) => format!("optimiser error: {e}"),
    };
    let mut evaluator = evaluator.into_inner();
    let Some(best) = evaluator
        .done
        .iter()
        .filter(|e| e.chi2.is_finite())
        .min_by(|a, b| a.chi2.total_cmp(&b.chi2))
        .cloned()
    else {
        eprintln!(
            "error: no evaluation completed; see the runs' console.log in {}",
            dir.display()
        );
        return ExitCode::FAILURE;
    };
    let steps: Vec<f64> = params.iter().map(|p| JACOBIAN_STEP * p.width()).collect();
    let bounds: Vec<(f64, f64)> = params.iter().map(|p| (p.low, p.high)).collect();
    let target_ref = &target;
    let jacobian = covariance::difference_jacobian(&best.values, &steps, &bounds, |x| {
        evaluator.evaluate("jacobian", x).residuals(target_ref)
    });
    let cov = jacobian
        .as_ref()
        .and_then(covariance::gauss_newton_covariance);
    let sigmas = cov.as_ref().map(covariance::standard_errors);
    let status = match (&jacobian, &cov) {
        (None, _) => "fitted; no uncertainty (a difference evaluation failed)",
        (Some(_), None) => {
            "fitted; no uncertainty (the parameters are not identifiable from the target: JᵀJ is singular)"
        }
        _ => "fitted",
    };
    let report = calibration_json(
        scene_path,
        &params,
        &target,
        &best,
        sigmas.as_deref(),
        cov.as_ref(),
        &search_status,
        status,
        &evaluator,
    );
    let mut failed = false;
    let mut write = |name: &str, bytes: &[u8]| {
        if let Err(e) = crate::atomic_file::write(&dir.join(name), bytes) {
            eprintln!("error: {e}");
            failed = true;
        }
    };
    write(
        "calibration.json",
        format!("{}\n", serde_json::to_string_pretty(&report).expect("json")).as_bytes(),
    );
    match calibrated_scene(scene_path, base, &params, &best.values) {
        Ok(text) => write("calibrated.toml", text.as_bytes()),
        Err(e) => {
            eprintln!("error: calibrated.toml: {e}");
            failed = true;
        }
    }
    let bars: Vec<crate::plot::FitBar> = target
        .iter()
        .zip(&best.metrics)
        .map(|((name, t), m)| crate::plot::FitBar {
            name: name.clone(),
            target: t.value,
            target_sigma: t.sigma,
            fitted: m.as_ref().map_or(f64::NAN, |m| m.mean),
            fitted_se: m.as_ref().map_or(0.0, |m| m.se),
        })
        .collect();
    let png = dir.join("calibration.png");
    if let Err(e) = crate::plot::calibration_png(
        &png,
        &format!("{}: target and fitted metrics", scene.name),
        &bars,
    ) {
        eprintln!("warning: {}: {e}", png.display());
    }
    for (j, p) in params.iter().enumerate() {
        match &sigmas {
            Some(s) => println!("{} = {} ± {} (1σ)", p.key, best.values[j], s[j]),
            None => println!("{} = {} (no uncertainty)", p.key, best.values[j]),
        }
    }
    println!(
        "calibrate: chi2 {:.4} after {} evaluations ({search_status}; {status}); calibration.json, evaluations.csv, calibration.png, calibrated.toml in {}",
        best.chi2,
        evaluator.done.len(),
        dir.display()
    );
    if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

/// The scene file with every fitted value written in (after the base
/// overrides), as TOML.
fn calibrated_scene(
    scene_path: &Path,
    base: &[(String, String)],
    params: &[CalibrationParam],
    values: &[f64],
) -> Result<String, String> {
    let mut table = cosim_scene::load::read_table(scene_path).map_err(|e| e.to_string())?;
    for (k, v) in base {
        cosim_scene::overrides::apply_override(&mut table, k, v)?;
    }
    for (p, v) in params.iter().zip(values) {
        cosim_scene::overrides::apply_override(&mut table, &p.key, &format!("{v}"))?;
    }
    let body = toml::to_string(&table).map_err(|e| e.to_string())?;
    let fitted: Vec<String> = params
        .iter()
        .zip(values)
        .map(|(p, v)| format!("# {} = {v}", p.key))
        .collect();
    Ok(format!(
        "# {} calibrated by cosim calibrate; fitted values:\n{}\n{body}",
        scene_path.display(),
        fitted.join("\n")
    ))
}

#[allow(clippy::too_many_arguments)]
fn calibration_json(
    scene_path: &Path,
    params: &[CalibrationParam],
    target: &Target,
    best: &Evaluation,
    sigmas: Option<&[f64]>,
    cov: Option<&nalgebra::DMatrix<f64>>,
    search_status: &str,
    status: &str,
    evaluator: &Evaluator<'_>,
) -> Value {
    let parameters: Vec<Value> = params
        .iter()
        .enumerate()
        .map(|(j, p)| {
            json!({
                "key": p.key,
                "low": p.low,
                "high": p.high,
                "start": p.value(0.0),
                "value": best.values[j],
                "sigma": sigmas.map(|s| s[j]),
            })
        })
        .collect();
    let metrics: serde_json::Map<String, Value> = target
        .iter()
        .zip(&best.metrics)
        .map(|((name, t), m)| {
            (
                name.clone(),
                json!({
                    "target": t.value,
                    "target_sigma": t.sigma,
                    "fitted": m.as_ref().map(|m| m.mean),
                    "fitted_standard_error": m.as_ref().map(|m| m.se),
                }),
            )
        })
        .collect();
    let covariance: Option<Vec<Vec<f64>>> = cov.map(|c| {
        (0..c.nrows())
            .map(|r| (0..c.ncols()).map(|s| c[(r, s)]).collect())
            .collect()
    });
    json!({
        "scene": scene_path.display().to_string(),
        "status": status,
        "search": search_status,
        "method": "Nelder–Mead (argmin) on chi2 in logistic coordinates; 1σ from the Gauss–Newton covariance (JᵀWJ)⁻¹ by central differences over ±10 % of each range",
        "chi2": best.chi2,
        "evaluations": evaluator.done.len(),
        "search_evaluations": evaluator.searches(),
        "seeds": evaluator.seeds,
        "parameters": parameters,
        "covariance": covariance,
        "metrics": metrics,
    })
}

/// Writes `evaluations.csv`: every evaluation's phase, parameters, metrics
/// (mean, and standard error with seeds), χ² and status.
fn write_evaluations(
    dir: &Path,
    params: &[CalibrationParam],
    target: &Target,
    done: &[Evaluation],
) -> Result<(), crate::output::WriteError> {
    let mut header = vec!["evaluation".to_string(), "phase".to_string()];
    header.extend(params.iter().map(|p| p.key.clone()));
    for name in target.keys() {
        header.push(name.clone());
        header.push(format!("{name}_standard_error"));
    }
    header.extend(["chi2", "status", "error"].map(String::from));
    let mut csv = header
        .iter()
        .map(|h| csv_field(h))
        .collect::<Vec<_>>()
        .join(",");
    csv.push('\n');
    for (k, e) in done.iter().enumerate() {
        let mut cells = vec![(k + 1).to_string(), e.phase.to_string()];
        cells.extend(e.values.iter().map(|v| format!("{v}")));
        for m in &e.metrics {
            cells.push(csv_number(m.as_ref().map(|m| m.mean)));
            cells.push(csv_number(m.as_ref().map(|m| m.se)));
        }
        cells.push(csv_number(Some(e.chi2)));
        cells.push(csv_field(&e.status));
        cells.push(csv_field(e.error.as_deref().unwrap_or("")));
        csv.push_str(&cells.join(","));
        csv.push('\n');
    }
    crate::atomic_file::write(&dir.join("evaluations.csv"), csv.as_bytes())
}
