//! Checkpoints of a run, and where `cosim resume` finds the last one.
//!
//! Layout in the output folder:
//!
//! ```text
//! checkpoints/step-000000001200/dem.state           the DEM server's state
//!                               multibody.state     the multibody server's state
//!                               orchestrator.state  the coupling state, written last
//! ```
//!
//! The name is the number of coupling steps completed. Every file is
//! written atomically (temporary file, then rename) and starts with the
//! versioned header of [`cosim_protocol::checkpoint`]. The orchestrator's
//! file is written only once every server has confirmed its own, so a
//! folder without it (a run killed while checkpointing) is incomplete and
//! ignored. The two newest complete checkpoints are kept.
//!
//! A resume takes the newest complete checkpoint whose files are all
//! intact (frame, checksum and header of the orchestrator's file and of
//! every server's file it names): a damaged one (a flipped bit, a truncated,
//! foreign or missing file) is passed over for the one before, and reported.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use cosim_protocol::checkpoint::{
    read_file, verify_file, write_file, CheckpointError, CheckpointHeader,
};
use cosim_protocol::{BedReport, BodyPose, BodyWrench, Role};
use serde::{Deserialize, Serialize};

use crate::metrics::Sample;

/// Folder of the checkpoints inside the output folder.
pub const FOLDER: &str = "checkpoints";
/// The orchestrator's file of a checkpoint; its presence completes one.
pub const ORCHESTRATOR_FILE: &str = "orchestrator.state";
/// Complete checkpoints kept.
pub const KEEP: usize = 2;
/// Owner name in the orchestrator file's header.
pub const OWNER: &str = "orchestrator";

/// The file a server writes its state to.
pub fn server_file(folder: &Path, role: Role) -> PathBuf {
    folder.join(format!("{role}.state"))
}

/// The folder of the checkpoint after `step` completed steps.
pub fn step_folder(out: &Path, step: u64) -> PathBuf {
    out.join(FOLDER).join(format!("step-{step:012}"))
}

/// Length of one CSV file at the checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CsvMark {
    /// File name in the output folder.
    pub file: String,
    /// Bytes written up to the checkpoint.
    pub bytes: u64,
    /// Named figures per row (the `<role>_values.csv` files), 0 otherwise.
    pub values: u64,
}

/// The orchestrator's coupling state after a step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OrchestratorState {
    /// Coupling steps completed; the resumed run starts with this one.
    pub steps_completed: u64,
    /// The servers that wrote a state file, in link order.
    pub servers: Vec<Role>,
    /// Last pose and wrench of every body.
    pub poses: Vec<BodyPose>,
    pub wrenches: Vec<BodyWrench>,
    /// Every CSV file written so far.
    pub csv: Vec<CsvMark>,
    /// The impact body's samples (t, height, velocity, force, torque x y z),
    /// one per step.
    pub samples: Vec<[f64; 7]>,
    /// The bed the DEM server announced when the run started.
    pub bed: Option<BedReport>,
    /// Wall time of the run up to the checkpoint, earlier sessions included \[s\].
    pub wall_time_s: f64,
}

impl OrchestratorState {
    pub fn samples_from(samples: &[Sample]) -> Vec<[f64; 7]> {
        samples
            .iter()
            .map(|s| {
                let [tx, ty, tz] = s.torque;
                [s.t, s.height, s.velocity, s.force, tx, ty, tz]
            })
            .collect()
    }

    pub fn samples(&self) -> Vec<Sample> {
        self.samples
            .iter()
            .map(|&[t, height, velocity, force, tx, ty, tz]| Sample {
                t,
                height,
                velocity,
                force,
                torque: [tx, ty, tz],
            })
            .collect()
    }

    pub fn csv_mark(&self, file: &str) -> Option<&CsvMark> {
        self.csv.iter().find(|m| m.file == file)
    }
}

/// A checkpoint to continue from.
pub struct Resume {
    /// Its folder.
    pub folder: PathBuf,
    pub state: OrchestratorState,
    /// Newer complete checkpoints passed over because a file of theirs is
    /// damaged, newest first.
    pub skipped: Vec<Damaged>,
}

/// A complete checkpoint that cannot be resumed from because one of its
/// files is damaged.
#[derive(Debug)]
pub struct Damaged {
    /// Its folder.
    pub folder: PathBuf,
    /// What is wrong with the first damaged file (the error names it).
    pub reason: CheckpointError,
}

impl std::fmt::Display for Damaged {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.folder.display(), self.reason)
    }
}

/// Whether `e` says a file's bytes are damaged or missing, so that an
/// older checkpoint may serve instead. A file of another version or scene,
/// or one that cannot be read, is no such case: an older checkpoint would
/// be refused alike, or the cause is the user's to fix.
fn is_damage(e: &CheckpointError) -> bool {
    match e {
        CheckpointError::Checksum { .. }
        | CheckpointError::Malformed { .. }
        | CheckpointError::NotACheckpoint { .. } => true,
        CheckpointError::Read { source, .. } => source.kind() == std::io::ErrorKind::NotFound,
        _ => false,
    }
}

/// When the scene asks for checkpoints.
pub struct Policy {
    every_steps: Option<u64>,
    every: Option<Duration>,
    last: Instant,
}

impl Policy {
    /// The scene's policy, or `None` when it asks for no checkpoints.
    pub fn of(scene: &cosim_scene::Scene) -> Option<Self> {
        let k = scene.checkpoint.as_ref()?;
        Some(Self {
            every_steps: k.every_steps,
            every: k.every_seconds.map(Duration::from_secs_f64),
            last: Instant::now(),
        })
    }

    /// Whether a checkpoint is due after `completed` of `total` steps.
    pub fn due(&self, completed: u64, total: u64) -> bool {
        completed < total
            && (self
                .every_steps
                .is_some_and(|n| completed.is_multiple_of(n))
                || self.every.is_some_and(|d| self.last.elapsed() >= d))
    }

    /// A checkpoint was just written.
    pub fn written(&mut self) {
        self.last = Instant::now();
    }
}

/// Writes the orchestrator's file, completing the checkpoint in `folder`.
pub fn complete(
    folder: &Path,
    digest: &str,
    state: &OrchestratorState,
) -> Result<(), CheckpointError> {
    let header = CheckpointHeader {
        owner: OWNER.to_string(),
        step: state.steps_completed,
        scene_digest: digest.to_string(),
    };
    write_file(&folder.join(ORCHESTRATOR_FILE), &header, state).map(|_| ())
}

/// Step folders of `out`, newest first, with whether each is complete.
fn step_folders(out: &Path) -> std::io::Result<Vec<(u64, PathBuf, bool)>> {
    let dir = out.join(FOLDER);
    let mut found = Vec::new();
    let entries = match std::fs::read_dir(&dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(found),
        Err(e) => return Err(e),
    };
    for entry in entries {
        let path = entry?.path();
        let step = path
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.strip_prefix("step-"))
            .and_then(|n| n.parse::<u64>().ok());
        if let (Some(step), true) = (step, path.is_dir()) {
            let complete = path.join(ORCHESTRATOR_FILE).is_file();
            found.push((step, path, complete));
        }
    }
    found.sort_by_key(|f| std::cmp::Reverse(f.0));
    Ok(found)
}

/// Removes every step folder but the [`KEEP`] newest complete ones.
pub fn prune(out: &Path) -> std::io::Result<()> {
    let mut kept = 0;
    for (_, path, complete) in step_folders(out)? {
        if complete && kept < KEEP {
            kept += 1;
        } else {
            std::fs::remove_dir_all(&path)?;
        }
    }
    Ok(())
}

/// Why a run folder cannot be resumed.
#[derive(Debug, thiserror::Error)]
pub enum ResumeError {
    #[error("{0} has no complete checkpoint (checkpoints/step-*/orchestrator.state); a run writes them when its scene has a [checkpoint] section with every_steps or every_seconds")]
    NoCheckpoint(PathBuf),
    #[error("cannot list the checkpoints of {0}: {1}")]
    List(PathBuf, std::io::Error),
    #[error("{} has no intact checkpoint:{}", .out.display(), list(.damaged))]
    AllDamaged {
        out: PathBuf,
        /// Every complete checkpoint, newest first, with what is wrong.
        damaged: Vec<Damaged>,
    },
    #[error(transparent)]
    File(#[from] CheckpointError),
}

/// One indented line per damaged checkpoint.
fn list(damaged: &[Damaged]) -> String {
    damaged.iter().map(|d| format!("\n  {d}")).collect()
}

/// The newest complete checkpoint of the run in `out` whose files are all
/// intact, checked against the run's scene digest; the newer ones passed
/// over for damage are in [`Resume::skipped`]. A file of another format or
/// protocol version or of another scene is refused, naming it (an older
/// checkpoint is no better); so is a run whose every checkpoint is damaged,
/// naming each.
pub fn latest(out: &Path, digest: &str) -> Result<Resume, ResumeError> {
    let folders = step_folders(out).map_err(|e| ResumeError::List(out.to_path_buf(), e))?;
    let mut skipped = Vec::new();
    for (step, folder, _) in folders.into_iter().filter(|f| f.2) {
        match intact(&folder, step, digest) {
            Ok(state) => {
                return Ok(Resume {
                    folder,
                    state,
                    skipped,
                })
            }
            Err(reason) if is_damage(&reason) => skipped.push(Damaged { folder, reason }),
            Err(e) => return Err(e.into()),
        }
    }
    Err(if skipped.is_empty() {
        ResumeError::NoCheckpoint(out.to_path_buf())
    } else {
        ResumeError::AllDamaged {
            out: out.to_path_buf(),
            damaged: skipped,
        }
    })
}

/// The orchestrator's state of the complete checkpoint after `step` steps
/// in `folder`, once its file and every server's file it names pass their
/// checks (frame, checksum, owner, step, scene).
fn intact(folder: &Path, step: u64, digest: &str) -> Result<OrchestratorState, CheckpointError> {
    let path = folder.join(ORCHESTRATOR_FILE);
    let (header, state): (CheckpointHeader, OrchestratorState) = read_file(&path)?;
    header.expect(&path, OWNER, Some(step), digest)?;
    if state.steps_completed != step {
        return Err(CheckpointError::Malformed {
            path,
            detail: format!(
                "it records {} completed steps, its folder {step}",
                state.steps_completed
            ),
        });
    }
    for &role in &state.servers {
        let path = server_file(folder, role);
        verify_file(&path)?.expect(&path, role.as_str(), Some(step), digest)?;
    }
    Ok(state)
}

#[cfg(test)]
mod tests {
    use super::*;
    use cosim_protocol::checkpoint::CHECKPOINT_FORMAT_VERSION;
    use cosim_protocol::PROTOCOL_VERSION;

    fn out(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("cosim-ckpt-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn state(step: u64) -> OrchestratorState {
        OrchestratorState {
            steps_completed: step,
            servers: vec![Role::Multibody, Role::Dem],
            poses: vec![BodyPose::default()],
            wrenches: vec![BodyWrench::default()],
            csv: vec![CsvMark {
                file: "bodies.csv".into(),
                bytes: 123,
                values: 0,
            }],
            samples: vec![[0.1, 0.2, -1.0, 3.5, 0.0, 0.5, -0.25]],
            bed: Some(BedReport {
                particles: 600,
                height: 0.1,
                surface_height: 0.11,
                packing_fraction: 0.6,
                interior_packing_fraction: 0.62,
                impact_zone_packing_fraction: 0.63,
                residual_ke_per_particle_j: 1e-9,
                settle_friction: 0.5,
            }),
            wall_time_s: 1.5,
        }
    }

    /// A complete checkpoint: the servers' files (a stand-in payload), then
    /// the orchestrator's.
    fn write(out: &Path, step: u64) {
        let folder = step_folder(out, step);
        std::fs::create_dir_all(&folder).unwrap();
        for role in state(step).servers {
            let header = CheckpointHeader {
                owner: role.as_str().into(),
                step,
                scene_digest: "d1".into(),
            };
            write_file(&server_file(&folder, role), &header, &vec![1.5f64; 8]).unwrap();
        }
        complete(&folder, "d1", &state(step)).unwrap();
    }

    fn flip_a_bit(path: &Path) {
        let mut bytes = std::fs::read(path).unwrap();
        let mid = bytes.len() / 2;
        bytes[mid] ^= 0x04;
        std::fs::write(path, &bytes).unwrap();
    }

    #[test]
    fn a_damaged_checkpoint_is_passed_over_for_the_one_before() {
        let out = out("damaged");
        for step in [100, 200, 300] {
            write(&out, step);
        }
        let dem = server_file(&step_folder(&out, 300), Role::Dem);
        flip_a_bit(&dem);
        let missing = server_file(&step_folder(&out, 200), Role::Multibody);
        std::fs::remove_file(&missing).unwrap();
        let r = latest(&out, "d1").unwrap();
        assert_eq!(r.folder, step_folder(&out, 100));
        assert_eq!(r.state, state(100));
        let skipped: Vec<(PathBuf, String)> = r
            .skipped
            .iter()
            .map(|d| (d.folder.clone(), d.to_string()))
            .collect();
        assert_eq!(skipped.len(), 2, "{skipped:?}");
        assert_eq!(skipped[0].0, step_folder(&out, 300));
        assert!(
            skipped[0].1.contains(&dem.display().to_string()) && skipped[0].1.contains("corrupt"),
            "{}",
            skipped[0].1
        );
        assert_eq!(skipped[1].0, step_folder(&out, 200));
        assert!(
            skipped[1].1.contains(&missing.display().to_string()),
            "{}",
            skipped[1].1
        );
        // The last intact one damaged too: refused, naming all three.
        flip_a_bit(&step_folder(&out, 100).join(ORCHESTRATOR_FILE));
        let err = latest(&out, "d1").err().unwrap();
        assert!(matches!(err, ResumeError::AllDamaged { .. }), "{err}");
        let text = err.to_string();
        for step in [300, 200, 100] {
            let folder = step_folder(&out, step).display().to_string();
            assert!(text.contains(&format!("\n  {folder}: ")), "{text}");
        }
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn a_server_file_of_another_scene_is_refused_not_passed_over() {
        let out = out("server-digest");
        write(&out, 100);
        write(&out, 200);
        let folder = step_folder(&out, 200);
        let header = CheckpointHeader {
            owner: "dem".into(),
            step: 200,
            scene_digest: "another".into(),
        };
        write_file(&server_file(&folder, Role::Dem), &header, &0u8).unwrap();
        assert!(matches!(
            latest(&out, "d1"),
            Err(ResumeError::File(CheckpointError::Digest { .. }))
        ));
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn the_newest_complete_checkpoint_is_found_and_two_are_kept() {
        let out = out("latest");
        assert!(matches!(
            latest(&out, "d1"),
            Err(ResumeError::NoCheckpoint(_))
        ));
        for step in [100, 200, 300] {
            write(&out, step);
        }
        // Killed while checkpointing step 400: no orchestrator file.
        std::fs::create_dir_all(step_folder(&out, 400)).unwrap();
        let r = latest(&out, "d1").unwrap();
        assert_eq!(r.folder, step_folder(&out, 300));
        assert_eq!(r.state, state(300));
        prune(&out).unwrap();
        let left: Vec<u64> = step_folders(&out).unwrap().iter().map(|f| f.0).collect();
        assert_eq!(left, vec![300, 200]);
        assert!(matches!(
            latest(&out, "other"),
            Err(ResumeError::File(CheckpointError::Digest { .. }))
        ));
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn a_checkpoint_of_another_version_is_refused_naming_both_versions() {
        let out = out("version");
        write(&out, 100);
        let path = step_folder(&out, 100).join(ORCHESTRATOR_FILE);
        let good = std::fs::read(&path).unwrap();
        for (offset, ours) in [(8, CHECKPOINT_FORMAT_VERSION), (12, PROTOCOL_VERSION)] {
            let mut bytes = good.clone();
            bytes[offset..offset + 4].copy_from_slice(&(ours + 1).to_le_bytes());
            std::fs::write(&path, &bytes).unwrap();
            let text = latest(&out, "d1").err().unwrap().to_string();
            let what = if offset == 8 { "format" } else { "protocol" };
            assert!(
                text.contains(&format!("{what} version {}", ours + 1))
                    && text.contains(&format!("{what} version {ours} only")),
                "{text}"
            );
        }
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn checkpoints_are_due_every_n_steps_and_never_after_the_last() {
        let p = Policy {
            every_steps: Some(100),
            every: None,
            last: Instant::now(),
        };
        let due: Vec<u64> = (1..=300).filter(|&k| p.due(k, 300)).collect();
        assert_eq!(due, vec![100, 200]);
        let timed = Policy {
            every_steps: None,
            every: Some(Duration::ZERO),
            last: Instant::now(),
        };
        assert!(timed.due(1, 300) && !timed.due(300, 300));
    }
}
