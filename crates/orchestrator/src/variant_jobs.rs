//! The variants of a sweep or a study are independent runs: `--jobs N` runs
//! N of them at once, each a child `cosim run` with its own run id (so its
//! own iceoryx2 services) and its own folder. The results come back in the
//! plan's order whatever order the runs end in, so the tables do not depend
//! on N. Ctrl-C or SIGTERM starts no new variant and stops the running ones
//! (see [`crate::interrupt`]); those never started are rows marked
//! `interrupted`.

use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use cosim_scene::Scene;

use crate::plan::{Job, Plan};
use crate::sweep::{run_child_as, VariantResult};

/// How a sweep or study runs its variants (`--jobs`, `--seeds`,
/// `--emit-slurm`, `--cpus-per-task`).
#[derive(Clone, Debug, Default)]
pub struct Execution {
    /// Variants run at once on this machine (1: one after another).
    pub jobs: usize,
    /// Bed seeds: each variant runs as an ensemble over them (`--seeds`).
    pub seeds: Option<String>,
    /// Write a Slurm job array into this folder instead of running.
    pub emit_slurm: Option<std::path::PathBuf>,
    /// CPUs per Slurm task (default: the scene's DEM threads).
    pub cpus_per_task: Option<usize>,
}

/// `dem.threads` for a variant's run when the scene leaves it to us: the
/// machine's cores split over the jobs run at once (at least 1), or the
/// CPUs of a Slurm task. None (the scene's own value) when the scene file,
/// a preset or the variant sets `dem.threads`, or when one job runs alone.
pub fn dem_threads(
    scene_path: &Path,
    overrides: &[(String, String)],
    per_job: Option<usize>,
) -> Option<(String, String)> {
    let threads = per_job?;
    let in_scene = std::fs::read_to_string(scene_path)
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .is_some_and(|t| {
            t.get("dem")
                .and_then(|d| d.as_table())
                .is_some_and(|d| d.contains_key("threads"))
        });
    let overridden = overrides.iter().any(|(k, _)| k == "dem.threads");
    (!in_scene && !overridden).then(|| ("dem.threads".to_string(), threads.to_string()))
}

/// The DEM threads of one of `jobs` runs at once on this machine: None for
/// one job (the scene decides), else cores / jobs, at least 1.
pub fn threads_per_job(jobs: usize) -> Option<usize> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    (jobs > 1).then(|| (cores / jobs).max(1))
}

/// A variant that did not run: refused before it started, or never
/// started because the command was stopped.
pub fn not_run(dir: &Path, status: &str, error: String) -> VariantResult {
    VariantResult {
        dir: dir.to_path_buf(),
        status: status.into(),
        error: Some(error),
        wall_time_s: f64::NAN,
        summary: None,
    }
}

/// Runs `picked` jobs of the plan (indices into `plan.jobs`), `jobs` at
/// once, into `dir`'s variant folders; `done(i, result)` is called as each
/// ends (from the worker thread). Returns the results in `picked`'s order.
pub fn run(
    plan: &Plan,
    dir: &Path,
    picked: &[usize],
    jobs: usize,
    done: &(dyn Fn(usize, &VariantResult) + Sync),
) -> Vec<VariantResult> {
    let seeds = plan.seeds_text();
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<VariantResult>>> = Mutex::new(vec![None; picked.len()]);
    let total = plan.jobs.len();
    let worker = || loop {
        let n = next.fetch_add(1, Ordering::Relaxed);
        let Some(&i) = picked.get(n) else { break };
        let job: &Job = &plan.jobs[i];
        let vdir = dir.join(&job.folder);
        let r = if let Some(e) = &job.refused {
            not_run(&vdir, "refused", e.clone())
        } else if crate::interrupt::requested() {
            not_run(
                &vdir,
                "interrupted",
                "not run: the command was stopped (Ctrl-C or SIGTERM)".into(),
            )
        } else {
            eprintln!("[{}/{total}] {} ...", i + 1, job.label);
            run_child_as(&plan.scene, &job.overrides, &vdir, seeds.as_deref())
        };
        done(i, &r);
        results.lock().expect("no worker panics")[n] = Some(r);
    };
    std::thread::scope(|s| {
        for _ in 0..jobs.clamp(1, picked.len().max(1)) {
            s.spawn(worker);
        }
    });
    results
        .into_inner()
        .expect("no worker panics")
        .into_iter()
        .map(|r| r.expect("every job ran"))
        .collect()
}

/// The console line of a finished variant, named so a failure among
/// interleaved jobs is read at once.
pub fn report(label: &str, r: &VariantResult) {
    match &r.error {
        None => eprintln!(
            "    {label}: completed in {:.2} s: peak {:.2} g, rebound {:.4} m/s",
            r.wall_time_s,
            r.metric("peak_deceleration_g").unwrap_or(f64::NAN),
            r.metric("rebound_velocity_m_s").unwrap_or(f64::NAN)
        ),
        Some(e) => eprintln!("    {label}: {}: {e}", r.status),
    }
}

/// The variants that did not complete, by name, for the command's last line.
pub fn not_completed(plan: &Plan, results: &[VariantResult]) -> Vec<String> {
    plan.jobs
        .iter()
        .zip(results)
        .filter(|(_, r)| r.status != "completed")
        .map(|(j, r)| format!("{} ({})", j.label, r.status))
        .collect()
}

/// The end of a sweep or study whose table is written (`code`): names the
/// variants that did not complete, and turns a Ctrl-C or SIGTERM into exit 1
/// (the table then holds the `variants` run so far).
pub fn finish(
    dir: &Path,
    plan: &Plan,
    results: &[VariantResult],
    variants: &str,
    code: ExitCode,
) -> ExitCode {
    let not_done = not_completed(plan, results);
    if !not_done.is_empty() {
        eprintln!("not completed: {}", not_done.join(", "));
    }
    if crate::interrupt::requested() {
        eprintln!(
            "error: interrupted (Ctrl-C or SIGTERM); the table holds the {variants} run so far, {}",
            dir.display()
        );
        return ExitCode::FAILURE;
    }
    code
}

/// Signature of a sweep's or study's table writer.
pub type Tabulate = fn(&Path, &Plan, &[VariantResult], &Scene) -> ExitCode;

/// `cosim collect`: the plan's scene with its base overrides, then the
/// command's own table writer over the finished variants' results.
pub fn collect(dir: &Path, plan: &Plan, results: &[VariantResult], tabulate: Tabulate) -> ExitCode {
    match cosim_scene::load_with_overrides(&plan.scene, &plan.base) {
        Ok(scene) => tabulate(dir, plan, results, &scene),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

/// The bed seeds of `--seeds`, checked before anything runs: refused (exit
/// 2) when the list is bad or the scene has no bed to reseed.
pub fn seeds_for(
    scene: &Scene,
    scene_path: &Path,
    exec: &Execution,
) -> Result<Option<Vec<u64>>, ExitCode> {
    let Some(text) = &exec.seeds else {
        return Ok(None);
    };
    let seeds = crate::seeds::parse_seeds(text).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(2)
    })?;
    if scene.bed.is_none() {
        eprintln!(
            "error: {}: --seeds needs a scene with a [bed] section (each variant runs once per bed.seed)",
            scene_path.display()
        );
        return Err(ExitCode::from(2));
    }
    Ok(Some(seeds))
}

/// The DEM threads of each variant's run where the scene leaves them open
/// (see [`dem_threads`]): a Slurm task's CPUs with `--emit-slurm
/// --cpus-per-task`, else the cores split over `--jobs`.
pub fn threads_for(exec: &Execution) -> Option<usize> {
    if exec.emit_slurm.is_some() {
        exec.cpus_per_task
    } else {
        threads_per_job(exec.jobs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The jobs choose the DEM threads only where nobody else did.
    #[test]
    fn threads_are_split_only_where_the_scene_leaves_them_open() {
        let small =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sphere_drop_small.toml");
        assert_eq!(dem_threads(&small, &[], Some(3)), None, "the scene sets 1");
        let dir = std::env::temp_dir().join(format!("cosim-jobs-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let open = dir.join("open.toml");
        let text = std::fs::read_to_string(&small).unwrap();
        std::fs::write(&open, text.replace("threads = 1\n", "")).unwrap();
        assert_eq!(
            dem_threads(&open, &[], Some(3)),
            Some(("dem.threads".into(), "3".into()))
        );
        assert_eq!(dem_threads(&open, &[], None), None, "one job: the scene's");
        let preset = vec![("dem.threads".to_string(), "4".to_string())];
        assert_eq!(dem_threads(&open, &preset, Some(3)), None);
        assert_eq!(threads_per_job(1), None);
        assert!(threads_per_job(1000).is_some_and(|t| t == 1));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
