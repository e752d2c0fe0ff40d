//! Prescribed (one-way) body motion, evaluated identically by the DEM server
//! (to move the body) and the orchestrator (to record it).

use std::path::Path;

use crate::schema::{Body, Motion};

/// Velocity history of a prescribed body: piecewise-linear velocity, so the
/// position (its exact integral) is piecewise quadratic.
#[derive(Clone, Debug, PartialEq)]
pub struct PrescribedMotion {
    orientation: [f64; 4],
    /// Sample times [s], strictly increasing, first 0.
    times: Vec<f64>,
    /// Velocity at each sample [m/s]; held constant after the last.
    velocities: Vec<[f64; 3]>,
    /// Position at each sample [m].
    positions: Vec<[f64; 3]>,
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
    /// Without a CSV the body keeps its initial velocity.
    pub fn from_body(body: &Body, base: &Path) -> Result<Self, String> {
        let Motion::Prescribed { velocity_csv } = &body.motion else {
            return Err(format!("body {:?} is not prescribed", body.name));
        };
        let (times, velocities) = match velocity_csv {
            None => (vec![0.0], vec![body.velocity]),
            Some(p) => read_csv(&base.join(p))?,
        };
        let mut positions = vec![body.position];
        for i in 1..times.len() {
            let h = times[i] - times[i - 1];
            let prev = positions[i - 1];
            positions.push(std::array::from_fn(|k| {
                prev[k] + 0.5 * h * (velocities[i - 1][k] + velocities[i][k])
            }));
        }
        Ok(Self {
            orientation: body.orientation,
            times,
            velocities,
            positions,
        })
    }

    /// State at time `t` \[s\].
    pub fn at(&self, t: f64) -> KinematicState {
        let i = self.times.partition_point(|&s| s <= t).saturating_sub(1);
        let (position, velocity) = if i + 1 >= self.times.len() {
            let h = t - self.times[i];
            let v = self.velocities[i];
            (std::array::from_fn(|k| self.positions[i][k] + h * v[k]), v)
        } else {
            let (t0, t1) = (self.times[i], self.times[i + 1]);
            let s = (t - t0) / (t1 - t0);
            let (v0, v1) = (self.velocities[i], self.velocities[i + 1]);
            let h = t - t0;
            (
                std::array::from_fn(|k| {
                    self.positions[i][k] + h * (v0[k] + 0.5 * s * (v1[k] - v0[k]))
                }),
                std::array::from_fn(|k| v0[k] + s * (v1[k] - v0[k])),
            )
        };
        KinematicState {
            position,
            orientation: self.orientation,
            velocity,
            angular_velocity: [0.0; 3],
        }
    }
}

fn read_csv(path: &Path) -> Result<(Vec<f64>, Vec<[f64; 3]>), String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let mut times = Vec::new();
    let mut vels = Vec::new();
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
        if cols.len() < 4 || cols.iter().any(|c| !c.is_finite()) {
            return Err(format!(
                "{}:{}: need 4 finite columns t, vx, vy, vz",
                path.display(),
                n + 1
            ));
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
    }
    if times.first() != Some(&0.0) {
        return Err(format!(
            "{}: the first row must be at t = 0",
            path.display()
        ));
    }
    Ok((times, vels))
}
