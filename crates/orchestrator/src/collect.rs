//! `cosim collect DIR`: the tables and plots of a sweep or study built from
//! its finished runs, by the same code the sweep or study uses, from the
//! plan in `DIR/plan.json` (written by the sweep or study, or by its
//! `--emit-slurm`). A variant whose folder holds no finished run (never
//! run, killed, or still running) is a row marked `missing` or `running`,
//! named on the console, and makes the exit status 1; a run that finished
//! and failed is a `failed` row, as in the sweep.

use std::path::Path;
use std::process::ExitCode;

use crate::plan::Plan;
use crate::sweep::VariantResult;
use crate::variant_jobs;

/// `cosim collect`: exit 0 when every variant had a finished run and the
/// table is written, 1 when some had none (the table is written with them
/// marked) or the table cannot be written, 2 when DIR holds no plan.
pub fn collect_command(dir: &Path) -> ExitCode {
    let plan = match Plan::read(dir) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let _lock = match crate::output_folder::take(dir, crate::output_folder::Contents::Keep) {
        Ok(lock) => lock,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let results: Vec<VariantResult> = plan
        .jobs
        .iter()
        .map(|j| match &j.refused {
            Some(e) => crate::variant_jobs::not_run(&dir.join(&j.folder), "refused", e.clone()),
            None => VariantResult::from_folder(&dir.join(&j.folder)),
        })
        .collect();
    let code = match plan.command.as_str() {
        "sweep" => variant_jobs::collect(dir, &plan, &results, crate::sweep::tabulate),
        "study" => variant_jobs::collect(dir, &plan, &results, crate::study::tabulate),
        other => {
            eprintln!(
                "error: {}: command {other:?} is neither a sweep nor a study",
                dir.join(crate::plan::PLAN_FILE).display()
            );
            return ExitCode::from(2);
        }
    };
    let unfinished: Vec<String> = plan
        .jobs
        .iter()
        .zip(&results)
        .filter(|(_, r)| r.status == "missing" || r.status == "running")
        .map(|(j, r)| format!("{} ({})", j.label, r.status))
        .collect();
    if !unfinished.is_empty() {
        eprintln!(
            "error: {} of {} variants have no finished run (marked in the table): {}",
            unfinished.len(),
            plan.jobs.len(),
            unfinished.join(", ")
        );
        return ExitCode::FAILURE;
    }
    code
}
