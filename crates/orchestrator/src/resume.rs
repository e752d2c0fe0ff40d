//! `cosim resume DIR`: continue a killed run from its last checkpoint.
//!
//! The run's own resolved scene (`DIR/scene.resolved.json`, with every
//! `--set` override applied) is run again from the newest complete
//! checkpoint of `DIR/checkpoints` whose files are intact: the servers
//! restore their states, the CSV files are cut back to their length at the
//! checkpoint and continued, and summary.json and the plot are written as
//! for a whole run. A newer checkpoint with a damaged file is passed over
//! with a warning naming the file (console and run.log) and removed (the
//! resumed run writes that step again). Refused, with the reason, when the
//! folder holds no run, no complete checkpoint, only damaged ones (each
//! named), a checkpoint of another format or protocol version or of another
//! scene, or a run that already completed, and refused at once, touching
//! nothing, while the folder's lock is held (the run is still alive).

use std::path::Path;
use std::process::ExitCode;

use tracing::{info, warn};

use crate::checkpoint::latest;
use crate::lockstep::{init_logging, prepare, run_and_report};

/// The resolved scene a run folder holds.
pub const RESOLVED_SCENE: &str = "scene.resolved.json";

pub fn resume_command(dir: &Path, verbose: u8) -> ExitCode {
    let refuse = |why: String| {
        eprintln!("error: cannot resume {}: {why}", dir.display());
        ExitCode::from(2)
    };
    let scene_path = dir.join(RESOLVED_SCENE);
    if !scene_path.is_file() {
        return refuse(format!(
            "it holds no {RESOLVED_SCENE}, so it is not a cosim run folder"
        ));
    }
    let _lock = match crate::output_folder::take(dir, crate::output_folder::Contents::Keep) {
        Ok(lock) => lock,
        Err(e) => return refuse(e.to_string()),
    };
    let (scene, bytes) = match cosim_scene::load_resolved_json(&scene_path) {
        Ok(s) => s,
        Err(e) => return refuse(e.to_string()),
    };
    let digest = cosim_scene::scene_digest(&bytes);
    if let Ok(text) = std::fs::read_to_string(dir.join("summary.json")) {
        let completed = serde_json::from_str::<serde_json::Value>(&text)
            .is_ok_and(|s| s["status"] == "completed");
        if completed {
            return refuse("the run already completed (summary.json)".into());
        }
    }
    let resume = match latest(dir, &digest) {
        Ok(r) => r,
        Err(e) => return refuse(e.to_string()),
    };
    for damaged in &resume.skipped {
        if let Err(e) = std::fs::remove_dir_all(&damaged.folder) {
            return refuse(format!(
                "cannot remove the damaged checkpoint {}: {e}",
                damaged.folder.display()
            ));
        }
    }
    if let Err(e) = crate::checkpoint::prune(dir) {
        return refuse(format!("cannot remove incomplete checkpoints: {e}"));
    }
    if let Err(code) = prepare(&scene, &scene_path) {
        return code;
    }
    init_logging(dir, verbose, true);
    for damaged in &resume.skipped {
        warn!(
            folder = %damaged.folder.display(),
            reason = %damaged.reason,
            "passed over (and removed) a damaged checkpoint for the one before"
        );
    }
    let step = resume.state.steps_completed;
    info!(step, folder = %resume.folder.display(), "resuming");
    eprintln!(
        "resuming {} at step {step} of {} from {}",
        scene.name,
        scene.coupling_steps(),
        resume.folder.display()
    );
    let scene_dir = dir.to_path_buf();
    run_and_report(&scene, &scene_dir, &digest, dir, Some(&resume))
}
