//! Prescribed (one-way) body motion, evaluated identically by the DEM server
//! (to move the body) and the orchestrator (to record it).

use std::path::Path;

use crate::schema::{Body, Motion};

/// Velocity history of a prescribed body: piecewise-linear velocity, so the
/// position (its exact integral) is piecewise quadratic; the same for the
/// angular velocity, whose rotation over a segment is that of its
/// integral (exact while ω keeps its direction through the segment, as a
/// constant spin or a spin-up about a fixed axle does).
#[derive(Clone, Debug, PartialEq)]
pub struct PrescribedMotion {
    /// Sample times [s], strictly increasing, first 0.
    times: Vec<f64>,
    /// Velocity at each sample [m/s]; held constant after the last.
    velocities: Vec<[f64; 3]>,
    /// Position at each sample [m].
    positions: Vec<[f64; 3]>,
    /// Angular velocity at each sample, world frame [rad/s]; held after the last.
    angular_velocities: Vec<[f64; 3]>,
    /// Orientation at each sample, unit quaternion (w, x, y, z).
    orientations: Vec<[f64; 4]>,
}

/// State of a body at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KinematicState {
    pub position: [f64; 3],
    pub orientation: [f64; 4],
    pub velocity: [f64; 3],
    pub angular_velocity: [f64; 3],
}

impl PrescribedMotion {
    /// The motion of a prescribed body; `base` resolves a relative CSV path.
    /// Without a CSV or an inline history the body keeps its initial
    /// velocity and angular velocity.
    pub fn from_body(body: &Body, base: &Path) -> Result<Self, String> {
        let Motion::Prescribed {
            velocity_csv,
            history,
        } = &body.motion
        else {
            return Err(format!("body {:?} is not prescribed", body.name));
        };
        let history = match velocity_csv {
            None if history.is_empty() => History {
                times: vec![0.0],
                velocities: vec![body.velocity],
                angular_velocities: vec![body.angular_velocity],
            },
            None => History {
                times: history.iter().map(|r| r[0]).collect(),
                velocities: history.iter().map(|r| [r[1], r[2], r[3]]).collect(),
                angular_velocities: history.iter().map(|r| [r[4], r[5], r[6]]).collect(),
            },
            Some(p) => read_csv(&base.join(p))?,
        };
        let History {
            times,
            velocities,
            angular_velocities,
        } = history;
        let mut positions = vec![body.position];
        let mut orientations = vec![body.orientation];
        for i in 1..times.len() {
            let h = times[i] - times[i - 1];
            let prev = positions[i - 1];
            positions.push(std::array::from_fn(|k| {
                prev[k] + 0.5 * h * (velocities[i - 1][k] + velocities[i][k])
            }));
            let turn: [f64; 3] = std::array::from_fn(|k| {
                0.5 * h * (angular_velocities[i - 1][k] + angular_velocities[i][k])
            });
            orientations.push(turned(orientations[i - 1], turn));
        }
        Ok(Self {
            times,
            velocities,
            positions,
            angular_velocities,
            orientations,
        })
    }

    /// State at time `t` \[s\].
    pub fn at(&self, t: f64) -> KinematicState {
        let i = self.times.partition_point(|&s| s <= t).saturating_sub(1);
        let h = t - self.times[i];
        let (s, next) = if i + 1 >= self.times.len() {
            (0.0, i)
        } else {
            (
                (t - self.times[i]) / (self.times[i + 1] - self.times[i]),
                i + 1,
            )
        };
        // Value at t and its integral from the sample before t, for a
        // quantity linear between samples (constant after the last).
        let linear = |x: &[[f64; 3]]| -> ([f64; 3], [f64; 3]) {
            let (x0, x1) = (x[i], x[next]);
            if next == i {
                (x0, std::array::from_fn(|k| h * x0[k]))
            } else {
                (
                    std::array::from_fn(|k| x0[k] + s * (x1[k] - x0[k])),
                    std::array::from_fn(|k| h * (x0[k] + 0.5 * s * (x1[k] - x0[k]))),
                )
            }
        };
        let (velocity, moved) = linear(&self.velocities);
        let (angular_velocity, turn) = linear(&self.angular_velocities);
        KinematicState {
            position: std::array::from_fn(|k| self.positions[i][k] + moved[k]),
            orientation: turned(self.orientations[i], turn),
            velocity,
            angular_velocity,
        }
    }
}

/// `q` (w, x, y, z) turned by the rotation vector `turn` (world frame,
/// angle = its length \[rad\]); exactly `q` when `turn` is zero.
fn turned(q: [f64; 4], turn: [f64; 3]) -> [f64; 4] {
    let angle = (turn[0] * turn[0] + turn[1] * turn[1] + turn[2] * turn[2]).sqrt();
    if angle == 0.0 {
        return q;
    }
    let (sin, cos) = (0.5 * angle).sin_cos();
    let [rw, rx, ry, rz] = [
        cos,
        sin * turn[0] / angle,
        sin * turn[1] / angle,
        sin * turn[2] / angle,
    ];
    let [w, x, y, z] = q;
    let p = [
        rw * w - rx * x - ry * y - rz * z,
        rw * x + rx * w + ry * z - rz * y,
        rw * y - rx * z + ry * w + rz * x,
        rw * z + rx * y - ry * x + rz * w,
    ];
    let n = p.iter().map(|c| c * c).sum::<f64>().sqrt();
    p.map(|c| c / n)
}

/// The samples of a velocity CSV.
struct History {
    times: Vec<f64>,
    velocities: Vec<[f64; 3]>,
    angular_velocities: Vec<[f64; 3]>,
}

fn read_csv(path: &Path) -> Result<History, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let mut times = Vec::new();
    let mut vels = Vec::new();
    let mut spins = Vec::new();
    let mut width = None;
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty()
            || line.starts_with('#')
            || (n == 0 && line.chars().next().is_some_and(|c| c.is_alphabetic()))
        {
            continue;
        }
        let cols: Result<Vec<f64>, _> = line.split(',').map(|c| c.trim().parse::<f64>()).collect();
        let cols = cols.map_err(|e| format!("{}:{}: {e}", path.display(), n + 1))?;
        if !matches!(cols.len(), 4 | 7) || cols.iter().any(|c| !c.is_finite()) {
            return Err(format!(
                "{}:{}: need 4 finite columns t, vx, vy, vz or 7 with wx, wy, wz, got {}",
                path.display(),
                n + 1,
                cols.len()
            ));
        }
        match width {
            Some(w) if w != cols.len() => {
                return Err(format!(
                    "{}:{}: {} columns after rows of {w}",
                    path.display(),
                    n + 1,
                    cols.len()
                ))
            }
            _ => width = Some(cols.len()),
        }
        if let Some(&last) = times.last() {
            if cols[0] <= last {
                return Err(format!(
                    "{}:{}: times must increase, got {} after {last}",
                    path.display(),
                    n + 1,
                    cols[0]
                ));
            }
        }
        times.push(cols[0]);
        vels.push([cols[1], cols[2], cols[3]]);
        spins.push(if cols.len() == 7 {
            [cols[4], cols[5], cols[6]]
        } else {
            [0.0; 3]
        });
    }
    if times.first() != Some(&0.0) {
        return Err(format!(
            "{}: the first row must be at t = 0",
            path.display()
        ));
    }
    Ok(History {
        times,
        velocities: vels,
        angular_velocities: spins,
    })
}
