//! The figures of a driven-wheel run (`[wheel]`, see `cosim_scene::Wheel`),
//! read from `bodies.csv` once the run ends: `wheel.csv` holds them against
//! time and `summary.json` their means over `wheel.steady_window`.
//!
//! Conventions (travel along world +x, axle along world +y):
//! * drawbar pull = the soil's force on the wheel along +x \[N\]: positive
//!   when the soil pushes the wheel forward (net traction, the carriage
//!   holds it back), negative when it resists (towed wheel, motion
//!   resistance larger than thrust);
//! * driving torque = minus the soil's torque on the wheel about its axle
//!   (+y, through the wheel's centre) \[N·m\]: the torque the motor applies in
//!   the direction of spin, exact while the driver holds ω constant (no
//!   angular acceleration, and gravity acts through the centre);
//! * sinkage = the bed's settled surface height minus the height of the
//!   rim's lowest point \[m\]: positive when the rim is below the surface;
//! * vertical force = the soil's force on the wheel along +z \[N\] (the load it
//!   carries, at steady sinkage the dead load).

use std::path::{Path, PathBuf};

use cosim_scene::{Scene, Wheel};

/// The file of the wheel's time histories in the run folder.
pub const FILE: &str = "wheel.csv";

/// The columns of [`FILE`].
const COLUMNS: [&str; 7] = [
    "t",
    "drawbar_pull_n",
    "driving_torque_n_m",
    "sinkage_m",
    "vertical_force_n",
    "travel_speed_m_s",
    "angular_velocity_rad_s",
];

/// Blocks the steady window is cut into for the standard error of a mean:
/// the rows are correlated over a contact's life, block means much less.
const BLOCKS: usize = 5;

/// Why the wheel figures could not be made.
#[derive(Debug, thiserror::Error)]
pub enum WheelFiguresError {
    #[error("{}: {source}", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: the header has no column {column:?}", path.display())]
    MissingColumn { path: PathBuf, column: String },
    #[error("{}: line {line}: column {column:?} holds {text:?}, not a number", path.display())]
    NotANumber {
        path: PathBuf,
        line: usize,
        column: String,
        text: String,
    },
    #[error("no rows in the steady window [{start}, {end}] s (the run stopped at {last} s)")]
    EmptyWindow { start: f64, end: f64, last: f64 },
    #[error(transparent)]
    Write(#[from] crate::output::WriteError),
}

/// The wheel's state and load at one recorded row.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Row {
    t: f64,
    drawbar_pull: f64,
    driving_torque: f64,
    sinkage: f64,
    vertical_force: f64,
    travel_speed: f64,
    angular_velocity: f64,
}

/// Mean and standard error (from [`BLOCKS`] block means) of one figure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mean {
    pub mean: f64,
    pub standard_error: f64,
}

/// The `summary.json` figures of a wheel run.
#[derive(Clone, Debug, PartialEq)]
pub struct WheelFigures {
    pub drawbar_pull_n: Mean,
    pub driving_torque_n_m: Mean,
    pub sinkage_m: Mean,
    pub vertical_force_n: Mean,
    /// The slip 1 − v/(ωR) of the means of v and ω over the window.
    pub measured_slip: f64,
    /// Rows averaged.
    pub rows: usize,
}

impl WheelFigures {
    /// The summary keys and values.
    pub fn json(&self, wheel: &Wheel) -> serde_json::Map<String, serde_json::Value> {
        let mut m = serde_json::Map::new();
        for (key, f) in [
            ("wheel_drawbar_pull_n", self.drawbar_pull_n),
            ("wheel_driving_torque_n_m", self.driving_torque_n_m),
            ("wheel_sinkage_m", self.sinkage_m),
            ("wheel_vertical_force_n", self.vertical_force_n),
        ] {
            m.insert(key.into(), serde_json::json!(f.mean));
            m.insert(format!("{key}_se"), serde_json::json!(f.standard_error));
        }
        m.insert("wheel_slip".into(), serde_json::json!(wheel.slip));
        m.insert(
            "wheel_measured_slip".into(),
            serde_json::json!(self.measured_slip),
        );
        m.insert(
            "wheel_steady_window_s".into(),
            serde_json::json!(wheel.steady_window),
        );
        m.insert("wheel_steady_rows".into(), serde_json::json!(self.rows));
        m
    }
}

/// Writes `dir/wheel.csv` from `dir/bodies.csv` and returns the means over
/// the steady window; none when the scene has no `[wheel]`.
/// `surface_height` is the settled bed's \[m\].
pub fn write(
    scene: &Scene,
    dir: &Path,
    surface_height: f64,
) -> Option<Result<WheelFigures, WheelFiguresError>> {
    let wheel = scene.wheel.as_ref()?;
    Some(figures(wheel, dir, surface_height))
}

fn figures(
    wheel: &Wheel,
    dir: &Path,
    surface_height: f64,
) -> Result<WheelFigures, WheelFiguresError> {
    let rows = read_rows(&dir.join(crate::record::BODIES_CSV), wheel, surface_height)?;
    let mut csv = COLUMNS.join(",");
    csv.push('\n');
    for r in &rows {
        let cells = [
            r.t,
            r.drawbar_pull,
            r.driving_torque,
            r.sinkage,
            r.vertical_force,
            r.travel_speed,
            r.angular_velocity,
        ];
        csv.push_str(
            &cells
                .iter()
                .map(|c| format!("{c}"))
                .collect::<Vec<_>>()
                .join(","),
        );
        csv.push('\n');
    }
    crate::atomic_file::write(&dir.join(FILE), csv.as_bytes())?;
    steady_means(wheel, &rows)
}

/// The means over the steady window of the rows inside it.
fn steady_means(wheel: &Wheel, rows: &[Row]) -> Result<WheelFigures, WheelFiguresError> {
    let [start, end] = wheel.steady_window;
    let inside: Vec<&Row> = rows.iter().filter(|r| r.t >= start && r.t <= end).collect();
    if inside.is_empty() {
        return Err(WheelFiguresError::EmptyWindow {
            start,
            end,
            last: rows.last().map_or(0.0, |r| r.t),
        });
    }
    let mean_of = |f: fn(&Row) -> f64| {
        let values: Vec<f64> = inside.iter().map(|r| f(r)).collect();
        block_mean(&values)
    };
    let v = mean_of(|r| r.travel_speed).mean;
    let w = mean_of(|r| r.angular_velocity).mean;
    Ok(WheelFigures {
        drawbar_pull_n: mean_of(|r| r.drawbar_pull),
        driving_torque_n_m: mean_of(|r| r.driving_torque),
        sinkage_m: mean_of(|r| r.sinkage),
        vertical_force_n: mean_of(|r| r.vertical_force),
        measured_slip: 1.0 - v / (w * wheel.radius),
        rows: inside.len(),
    })
}

/// The mean of `values` and its standard error from [`BLOCKS`] equal blocks
/// (NaN with fewer rows than blocks).
fn block_mean(values: &[f64]) -> Mean {
    let n = values.len();
    let mean = values.iter().sum::<f64>() / n as f64;
    if n < BLOCKS {
        return Mean {
            mean,
            standard_error: f64::NAN,
        };
    }
    let means: Vec<f64> = (0..BLOCKS)
        .map(|b| {
            let block = &values[b * n / BLOCKS..(b + 1) * n / BLOCKS];
            block.iter().sum::<f64>() / block.len() as f64
        })
        .collect();
    let m = means.iter().sum::<f64>() / BLOCKS as f64;
    let var = means.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (BLOCKS - 1) as f64;
    Mean {
        mean,
        standard_error: (var / BLOCKS as f64).sqrt(),
    }
}

/// The wheel's rows of `bodies.csv`, by column name.
fn read_rows(
    path: &Path,
    wheel: &Wheel,
    surface_height: f64,
) -> Result<Vec<Row>, WheelFiguresError> {
    let text = std::fs::read_to_string(path).map_err(|source| WheelFiguresError::Read {
        path: path.to_owned(),
        source,
    })?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let index = |column: String| {
        header
            .iter()
            .position(|h| *h == column)
            .map(|i| (i, column.clone()))
            .ok_or_else(|| WheelFiguresError::MissingColumn {
                path: path.to_owned(),
                column,
            })
    };
    let of = |c: &str| index(format!("{}_{c}", wheel.body));
    let columns = [
        index("t".into())?,
        of("fx")?,
        of("ty")?,
        of("z")?,
        of("fz")?,
        of("vx")?,
        of("wy")?,
    ];
    let mut rows = Vec::new();
    for (k, line) in lines.enumerate() {
        let fields: Vec<&str> = line.split(',').collect();
        let mut v = [0.0; 7];
        for (slot, (i, column)) in v.iter_mut().zip(&columns) {
            let text = fields.get(*i).copied().unwrap_or_default();
            *slot = text.parse().map_err(|_| WheelFiguresError::NotANumber {
                path: path.to_owned(),
                line: k + 2,
                column: column.clone(),
                text: text.to_owned(),
            })?;
        }
        let [t, fx, ty, z, fz, vx, wy] = v;
        rows.push(Row {
            t,
            drawbar_pull: fx,
            driving_torque: -ty,
            sinkage: surface_height - (z - wheel.radius),
            vertical_force: fz,
            travel_speed: vx,
            angular_velocity: wy,
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wheel() -> Wheel {
        Wheel {
            body: "w".into(),
            radius: 0.05,
            angular_velocity: 4.0,
            slip: 0.2,
            steady_window: [0.1, 0.3],
            plunge: None,
            travel_driver: None,
            spin_driver: None,
        }
    }

    #[test]
    fn figures_follow_the_stated_signs_and_window() {
        let dir = tempfile::tempdir().unwrap();
        let mut csv = String::from("step,t,w_z,w_vx,w_wy,w_fx,w_fz,w_ty\n");
        for k in 0..40 {
            let t = 0.01 * k as f64;
            // Outside the window the wheel is in the air: no load.
            let on = (0.1..=0.3).contains(&t);
            let (fx, fz, ty) = if on {
                (3.0, 19.6, -0.4)
            } else {
                (0.0, 0.0, 0.0)
            };
            csv.push_str(&format!("{k},{t},0.09,0.16,4.0,{fx},{fz},{ty}\n"));
        }
        std::fs::write(dir.path().join("bodies.csv"), csv).unwrap();
        let f = write_for(&wheel(), dir.path(), 0.05).unwrap();
        assert!((f.drawbar_pull_n.mean - 3.0).abs() < 1e-12);
        assert!((f.driving_torque_n_m.mean - 0.4).abs() < 1e-12);
        assert!((f.sinkage_m.mean - 0.01).abs() < 1e-12);
        assert!((f.vertical_force_n.mean - 19.6).abs() < 1e-12);
        assert!((f.measured_slip - 0.2).abs() < 1e-12);
        assert_eq!(f.drawbar_pull_n.standard_error, 0.0);
        assert_eq!(f.rows, 21);
        let written = std::fs::read_to_string(dir.path().join(FILE)).unwrap();
        assert!(written.starts_with("t,drawbar_pull_n,driving_torque_n_m,sinkage_m"));
        assert_eq!(written.lines().count(), 41);
    }

    #[test]
    fn a_window_past_the_rows_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join("bodies.csv"),
            "step,t,w_z,w_vx,w_wy,w_fx,w_fz,w_ty\n0,0.01,0.1,0,0,0,0,0\n",
        )
        .unwrap();
        let err = write_for(&wheel(), dir.path(), 0.05)
            .unwrap_err()
            .to_string();
        assert!(err.contains("steady window"), "{err}");
        std::fs::write(dir.path().join("bodies.csv"), "step,t,w_z\n0,0.2,0.1\n").unwrap();
        let err = write_for(&wheel(), dir.path(), 0.05)
            .unwrap_err()
            .to_string();
        assert!(err.contains("w_fx"), "{err}");
    }

    fn write_for(w: &Wheel, dir: &Path, surface: f64) -> Result<WheelFigures, WheelFiguresError> {
        figures(w, dir, surface)
    }
}
