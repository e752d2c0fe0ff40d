//! What a run records, apart from the step loop: `bodies.csv`,
//! `diagnostics.csv`, each server's `<role>_values.csv` and the impacting
//! body's samples, every `output.every` coupling steps (samples every step).

use std::path::{Path, PathBuf};

use cosim_protocol::{BodyPose, BodyWrench, Diagnostics, Role};
use cosim_scene::Scene;

use crate::checkpoint::{CsvMark, Resume};
use crate::lockstep::{IntervalIterations, RunError, RunOutcome};
use crate::metrics::Sample;
use crate::output::CsvWriter;

pub const BODIES_CSV: &str = "bodies.csv";
pub const DIAGNOSTICS_CSV: &str = "diagnostics.csv";

const DIAGNOSTIC_COLUMNS: [&str; 9] = [
    "step",
    "t",
    "dem_kinetic_energy",
    "dem_dissipated_energy",
    "dem_contacts",
    "dem_max_overlap_ratio",
    "dem_step_wall_s",
    "multibody_kinetic_energy",
    "multibody_constraint_violation",
];

/// The columns scheme `implicit` adds to `diagnostics.csv`: the runs of
/// the interval and the residuals of its last run.
const ITERATION_COLUMNS: [&str; 3] = [
    "coupling_iterations",
    "coupling_wrench_residual",
    "coupling_pose_residual",
];

/// The per-body columns of `bodies.csv`, each prefixed by the body's name.
const BODY_COLUMNS: [&str; 20] = [
    "x",
    "y",
    "z",
    "qw",
    "qx",
    "qy",
    "qz",
    "vx",
    "vy",
    "vz",
    "wx",
    "wy",
    "wz",
    "fx",
    "fy",
    "fz",
    "tx",
    "ty",
    "tz",
    "peak_force",
];

fn body_columns(scene: &Scene) -> Vec<String> {
    let mut h = vec!["step".to_string(), "t".to_string()];
    for b in &scene.bodies {
        for c in BODY_COLUMNS {
            h.push(format!("{}_{c}", b.name));
        }
    }
    h
}

/// The name of a server's values file.
pub fn values_csv_name(role: Role) -> String {
    format!("{role}_values.csv")
}

/// The unit vector against gravity (+z without gravity).
pub fn up_axis(g: [f64; 3]) -> [f64; 3] {
    let n = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    if n > 0.0 {
        [-g[0] / n, -g[1] / n, -g[2] / n]
    } else {
        [0.0, 0.0, 1.0]
    }
}

pub fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// A CSV file of the run: new, or cut back to its length at the checkpoint.
fn csv_writer(
    dir: &Path,
    name: &str,
    header: &[String],
    resume: Option<&Resume>,
) -> Result<CsvWriter, RunError> {
    let path = dir.join(name);
    Ok(match resume.map(|r| r.state.csv_mark(name)) {
        None => CsvWriter::create(&path, header)?,
        Some(Some(mark)) => CsvWriter::resume(&path, mark.bytes)?,
        Some(None) => {
            return Err(RunError::Checkpoint(format!(
                "it records no length of {name}"
            )))
        }
    })
}

/// The run's time histories.
pub struct Recorder {
    dir: PathBuf,
    bodies: CsvWriter,
    diagnostics: CsvWriter,
    /// Each server's named figures (e.g. strut forces), one file per role
    /// with its width, created with the first row that has any.
    values: Vec<Option<(usize, CsvWriter)>>,
    roles: Vec<Role>,
    /// Rows every this many steps, and the last step's.
    every: u64,
    steps: u64,
    up: [f64; 3],
    impact_body: Option<usize>,
    row: Vec<f64>,
}

impl Recorder {
    /// Opens the files of a run of `scene` with servers `roles` in `dir`:
    /// new, or cut back to the checkpoint `resume`.
    pub fn open(
        scene: &Scene,
        dir: &Path,
        roles: &[Role],
        resume: Option<&Resume>,
    ) -> Result<Self, RunError> {
        let bodies = csv_writer(dir, BODIES_CSV, &body_columns(scene), resume)?;
        let mut diagnostic_columns = DIAGNOSTIC_COLUMNS.map(String::from).to_vec();
        if scene.coupling.scheme == cosim_scene::Scheme::Implicit {
            diagnostic_columns.extend(ITERATION_COLUMNS.map(String::from));
        }
        let diagnostics = csv_writer(dir, DIAGNOSTICS_CSV, &diagnostic_columns, resume)?;
        let mut values = Vec::new();
        for &role in roles {
            let name = values_csv_name(role);
            values.push(match resume.and_then(|r| r.state.csv_mark(&name)) {
                Some(mark) => Some((
                    mark.values as usize,
                    CsvWriter::resume(&dir.join(&name), mark.bytes)?,
                )),
                None => None,
            });
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            bodies,
            diagnostics,
            values,
            roles: roles.to_vec(),
            every: scene.output.every,
            steps: scene.coupling_steps(),
            up: up_axis(scene.gravity),
            impact_body: scene.bodies.iter().position(|b| b.shape.is_some()),
            row: Vec::with_capacity(2 + BODY_COLUMNS.len() * scene.bodies.len()),
        })
    }

    /// Records step `k`, which ended at `t_end` \[s\] with `poses` and
    /// `wrenches`; `diagnostics` are each server's, in role order, and
    /// `coupling` the interval's runs (scheme `implicit`). The impact
    /// sample goes to `outcome`.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        k: u64,
        t_end: f64,
        poses: &[BodyPose],
        wrenches: &[BodyWrench],
        diagnostics: &[Diagnostics],
        coupling: Option<IntervalIterations>,
        outcome: &mut RunOutcome,
    ) -> Result<(), RunError> {
        if let Some(b) = self.impact_body {
            outcome.samples.push(Sample {
                t: t_end,
                height: dot(&poses[b].position, &self.up),
                velocity: dot(&poses[b].velocity, &self.up),
                force: dot(&wrenches[b].force, &self.up),
                torque: wrenches[b].torque,
            });
        }
        if !(k.is_multiple_of(self.every) || k + 1 == self.steps) {
            return Ok(());
        }
        let row = &mut self.row;
        row.clear();
        row.extend([k as f64, t_end]);
        for (p, w) in poses.iter().zip(wrenches) {
            row.extend(p.position);
            row.extend(p.orientation);
            row.extend(p.velocity);
            row.extend(p.angular_velocity);
            row.extend(w.force);
            row.extend(w.torque);
            row.push(w.peak_force);
        }
        self.bodies.row(row)?;
        let empty = Diagnostics::default();
        let of = |role| {
            self.roles
                .iter()
                .position(|r| *r == role)
                .map_or(&empty, |i| &diagnostics[i])
        };
        let (dem, mb) = (of(Role::Dem), of(Role::Multibody));
        let mut cells = vec![
            k as f64,
            t_end,
            dem.kinetic_energy,
            dem.dissipated_energy,
            dem.contacts as f64,
            dem.max_overlap_ratio,
            dem.step_wall_s,
            mb.kinetic_energy,
            mb.constraint_violation,
        ];
        if let Some(c) = coupling {
            cells.extend([f64::from(c.runs), c.wrench_residual, c.pose_residual]);
        }
        self.diagnostics.row(&cells)?;
        for (i, &role) in self.roles.iter().enumerate() {
            let values = &diagnostics[i].values;
            if self.values[i].is_none() && !values.is_empty() {
                let mut header = vec!["step".to_string(), "t".to_string()];
                header.extend(values.iter().map(|(name, _)| name.clone()));
                self.values[i] = Some((
                    values.len(),
                    CsvWriter::create(&self.dir.join(values_csv_name(role)), &header)?,
                ));
            }
            if let Some((width, csv)) = &mut self.values[i] {
                if values.len() == *width {
                    row.clear();
                    row.extend([k as f64, t_end]);
                    row.extend(values.iter().map(|(_, v)| *v));
                    csv.row(row)?;
                }
            }
        }
        Ok(())
    }

    /// Flushes every file and returns its length, for a checkpoint.
    pub fn marks(&mut self) -> Result<Vec<CsvMark>, RunError> {
        self.bodies.flush()?;
        self.diagnostics.flush()?;
        let mut marks = vec![
            CsvMark {
                file: BODIES_CSV.into(),
                bytes: self.bodies.bytes_written(),
                values: 0,
            },
            CsvMark {
                file: DIAGNOSTICS_CSV.into(),
                bytes: self.diagnostics.bytes_written(),
                values: 0,
            },
        ];
        for (&role, slot) in self.roles.iter().zip(self.values.iter_mut()) {
            if let Some((width, w)) = slot {
                w.flush()?;
                marks.push(CsvMark {
                    file: values_csv_name(role),
                    bytes: w.bytes_written(),
                    values: *width as u64,
                });
            }
        }
        Ok(marks)
    }
}
