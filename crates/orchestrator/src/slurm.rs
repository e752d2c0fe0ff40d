//! `cosim sweep|study --emit-slurm DIR`: the variants as a Slurm job array,
//! run nothing. DIR gets the plan (`plan.json`), one scene file per variant
//! (`scenes/<variant>.toml`: the scene with the variant's overrides applied
//! and its file paths made absolute) and `job.slurm`, whose array task i
//! runs `cosim run` on the i-th variant scene into `DIR/<variant>/` (an
//! ensemble with `--seeds`). Once the tasks have ended, `cosim collect DIR`
//! builds the sweep's or study's tables and plots.

use std::path::Path;
use std::process::ExitCode;

use crate::plan::Plan;
use crate::variant_jobs::Execution;

/// The job script in DIR.
pub const SCRIPT: &str = "job.slurm";

/// The folder of the variant scenes in DIR.
pub const SCENES: &str = "scenes";

/// Why the job array could not be written.
#[derive(Debug, thiserror::Error)]
pub enum EmitError {
    #[error("variant {label}: {message}")]
    Scene { label: String, message: String },
    #[error("cannot prepare {}: {source}", path.display())]
    Prepare {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Write(#[from] crate::output::WriteError),
}

/// A shell word: `text` in single quotes.
pub fn shell_quote(text: &str) -> String {
    format!("'{}'", text.replace('\'', r"'\''"))
}

/// The variant's scene as a TOML file of its own: the scene loaded with
/// the variant's overrides, paths absolute, so it runs from anywhere.
fn variant_scene(plan: &Plan, overrides: &[(String, String)]) -> Result<String, String> {
    let mut scene =
        cosim_scene::load_with_overrides(&plan.scene, overrides).map_err(|e| e.to_string())?;
    scene.absolutize_paths(plan.scene.parent().unwrap_or(Path::new(".")));
    toml::to_string(&scene).map_err(|e| format!("cannot write it as TOML: {e}"))
}

/// Writes the plan, the variant scenes and the job script into `dir`;
/// returns the number of array tasks.
pub fn emit(dir: &Path, plan: &Plan, name: &str, exec: &Execution) -> Result<usize, EmitError> {
    let write = crate::atomic_file::write;
    let scenes = dir.join(SCENES);
    std::fs::create_dir_all(&scenes).map_err(|source| EmitError::Prepare {
        path: scenes.clone(),
        source,
    })?;
    let runnable: Vec<&crate::plan::Job> =
        plan.jobs.iter().filter(|j| j.refused.is_none()).collect();
    for job in &runnable {
        let text = variant_scene(plan, &job.overrides).map_err(|message| EmitError::Scene {
            label: job.label.clone(),
            message,
        })?;
        write(
            &scenes.join(format!("{}.toml", job.folder)),
            text.as_bytes(),
        )?;
    }
    plan.write(dir)?;
    let script = script(dir, plan, name, exec, &runnable);
    let path = dir.join(SCRIPT);
    write(&path, script.as_bytes())?;
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755))
        .map_err(|source| EmitError::Prepare { path, source })?;
    Ok(runnable.len())
}

/// The job-array script: task i runs the i-th runnable variant.
fn script(
    dir: &Path,
    plan: &Plan,
    name: &str,
    exec: &Execution,
    runnable: &[&crate::plan::Job],
) -> String {
    let dir = crate::plan::absolute(dir);
    let q = |p: &Path| shell_quote(&p.display().to_string());
    let cpus = exec.cpus_per_task.unwrap_or_else(|| {
        cosim_scene::load_with_overrides(&plan.scene, &plan.base)
            .ok()
            .and_then(|s| s.dem.map(|d| d.threads))
            .unwrap_or(1)
    });
    let cwd = std::env::current_dir().unwrap_or_else(|_| dir.clone());
    let mode = match plan.seeds_text() {
        Some(s) => format!("--seeds {s}"),
        None => "--single".into(),
    };
    let mut cases = String::new();
    for (i, job) in runnable.iter().enumerate() {
        cases.push_str(&format!(
            "    {i}) variant={} ;;\n",
            shell_quote(&job.folder)
        ));
    }
    format!(
        "#!/bin/bash\n\
         # cosim {command} of {scene_name} as a Slurm job array: task i runs variant i\n\
         # (see {plan_file}); when all have ended: cosim collect {dir_q}\n\
         # Without Slurm: SLURM_ARRAY_TASK_ID=i bash {script_q}\n\
         #SBATCH --job-name={job_name}\n\
         #SBATCH --array=0-{last}\n\
         #SBATCH --cpus-per-task={cpus}\n\
         #SBATCH --output={out}\n\
         set -eu\n\
         COSIM=\"${{COSIM:-{exe}}}\"\n\
         DIR={dir_q}\n\
         cd {cwd}\n\
         case \"${{SLURM_ARRAY_TASK_ID:?set by Slurm for each task of the array}}\" in\n\
         {cases}    \
         *) echo \"error: task $SLURM_ARRAY_TASK_ID: this array has tasks 0 to {last}\" >&2; exit 2 ;;\n\
         esac\n\
         mkdir -p \"$DIR/$variant\"\n\
         export {console_env}=\"$DIR/$variant/console.log\"\n\
         exec \"$COSIM\" run \"$DIR/{scenes}/$variant.toml\" -o \"$DIR/$variant\" --overwrite {mode} \
         >\"${console_env}\" 2>&1\n",
        command = plan.command,
        scene_name = name,
        plan_file = crate::plan::PLAN_FILE,
        dir_q = q(&dir),
        script_q = q(&dir.join(SCRIPT)),
        job_name = shell_quote(&format!("{name}-{}", plan.command)),
        last = runnable.len().saturating_sub(1),
        out = shell_quote(&dir.join("slurm-%A_%a.out").display().to_string()),
        exe = crate::children::self_name(),
        cwd = q(&cwd),
        scenes = SCENES,
        console_env = crate::output_folder::CONSOLE_LOG_ENV,
    )
}

/// `--emit-slurm`: writes the job array into `dir` and says how to run it;
/// exit 0, or 1 when something could not be written.
pub fn emit_command(dir: &Path, plan: &Plan, name: &str, exec: &Execution) -> ExitCode {
    match emit(dir, plan, name, exec) {
        Ok(0) => {
            eprintln!("error: every variant was refused; no job array written");
            ExitCode::from(2)
        }
        Ok(n) => {
            println!(
                "{}: {n} array tasks in {}; submit with `sbatch {}`, then `cosim collect {}`",
                plan.command,
                dir.join(SCRIPT).display(),
                dir.join(SCRIPT).display(),
                dir.display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shell_words_survive_quotes() {
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
    }

    /// A variant scene written as TOML loads back as the same scene, so a
    /// Slurm task runs exactly what the sweep would have.
    #[test]
    fn a_variant_scene_file_loads_back_as_the_same_scene() {
        let scene = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../configs/sphere_drop_small.toml")
            .canonicalize()
            .unwrap();
        let overrides = vec![
            ("restitution".to_string(), "0.3".to_string()),
            ("dem.threads".to_string(), "2".to_string()),
        ];
        let plan = Plan {
            command: "sweep".into(),
            scene: scene.clone(),
            base: Vec::new(),
            params: Vec::new(),
            seeds: None,
            jobs: Vec::new(),
        };
        let text = variant_scene(&plan, &overrides).unwrap();
        let dir = std::env::temp_dir().join(format!("cosim-slurm-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("variant.toml");
        std::fs::write(&file, &text).unwrap();
        let mut back = cosim_scene::load(&file).unwrap();
        back.absolutize_paths(&dir);
        // A run resolves its scene's paths (the bed cache against the
        // working folder) before it uses them.
        let mut want = cosim_scene::load_with_overrides(&scene, &overrides).unwrap();
        want.absolutize_paths(scene.parent().unwrap());
        assert_eq!(back, want);
        assert_eq!(back.to_resolved_json(), want.to_resolved_json());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
