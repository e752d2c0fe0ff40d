//! The plan of a sweep or study, `DIR/plan.json`: the scene, the variants
//! (each a folder and the `--set` overrides of its run) and the bed seeds.
//! A sweep or study writes it before running anything; `cosim collect DIR`
//! reads it back to build the same tables from the finished runs (those of
//! a `--emit-slurm` job array, or of a stopped sweep).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The plan's file in the sweep's or study's folder.
pub const PLAN_FILE: &str = "plan.json";

/// One variant: a run of the scene with overrides, into `DIR/<folder>`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Job {
    /// How the console and the messages name it (`restitution=0.3`, or a
    /// study setting's label).
    pub label: String,
    /// The sweep's parameter key, or the study's knob.
    pub group: String,
    /// The sweep's value text, or the study setting's own overrides
    /// (`key=value ...`).
    pub value: String,
    /// Its folder, relative to the sweep's.
    pub folder: String,
    /// Every override of its run: the preset's, the variant's and the DEM
    /// thread count.
    pub overrides: Vec<(String, String)>,
    /// Why the variant's scene was refused before running, if it was.
    pub refused: Option<String>,
}

/// A sweep or study as planned.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Plan {
    /// `sweep` or `study`.
    pub command: String,
    /// The scene file (absolute).
    pub scene: PathBuf,
    /// The preset's overrides, applied to the scene and every variant.
    pub base: Vec<(String, String)>,
    /// The sweep's parameters and their values, in order (none for a study).
    pub params: Vec<(String, Vec<String>)>,
    /// Bed seeds of every variant's ensemble; none for one run each.
    pub seeds: Option<Vec<u64>>,
    pub jobs: Vec<Job>,
}

/// Why a plan cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error("{}: cannot read it ({source}); is this the folder of a sweep or study (or of its --emit-slurm)?", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: not a plan of this cosim version: {source}", path.display())]
    Parse {
        path: PathBuf,
        source: serde_json::Error,
    },
}

impl Plan {
    /// The seeds as `cosim run --seeds` takes them.
    pub fn seeds_text(&self) -> Option<String> {
        self.seeds
            .as_ref()
            .map(|s| s.iter().map(u64::to_string).collect::<Vec<_>>().join(","))
    }

    /// Writes `dir/plan.json` (replaced whole).
    pub fn write(&self, dir: &Path) -> Result<(), crate::output::WriteError> {
        let json = serde_json::to_string_pretty(self).expect("json");
        crate::atomic_file::write(&dir.join(PLAN_FILE), format!("{json}\n").as_bytes())
    }

    /// Reads `dir/plan.json`.
    pub fn read(dir: &Path) -> Result<Self, PlanError> {
        let path = dir.join(PLAN_FILE);
        let text = std::fs::read_to_string(&path).map_err(|source| PlanError::Read {
            path: path.clone(),
            source,
        })?;
        serde_json::from_str(&text).map_err(|source| PlanError::Parse { path, source })
    }
}

/// The scene file as an absolute path, so a plan (and a job script) works
/// from any folder.
pub fn absolute(path: &Path) -> PathBuf {
    std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
}
