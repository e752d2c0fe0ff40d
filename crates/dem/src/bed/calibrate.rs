//! Target packing fraction: the settle friction μₛ that prepares a bed of a
//! given interior packing fraction φ.
//!
//! Settling with less friction packs denser (φ ≈ 0.55 at μₛ 0.6 for these
//! spheres, towards random close packing at μₛ 0), so φ(μₛ) falls
//! monotonically and a root of φ(μₛ) − φ_target can be bracketed on
//! μₛ ∈ [0, [`MAX_SETTLE_FRICTION`]]. Settling the whole bed for every trial
//! would cost minutes each, so trials settle a *calibration column*
//! ([`calibration_column`]): the bed's depth and particles on a footprint of
//! [`COLUMN_DIAMETERS`] largest diameters at the bed's centre, with
//! frictionless side walls so that they carry none of its weight (a narrow
//! column with rough walls holds up part of its overburden, Janssen's
//! effect). The column does not pack exactly like the wide bed (measured on
//! the flagship's bed at μₛ 0.6: column 0.560, bed 0.546), so the column is
//! aimed at the target shifted by that offset, measured at the scene's own
//! friction on the bed settled with it: φ_col(μₛ) = φ_target − (φ_bed(μ) −
//! φ_col(μ)). The root is found by the Illinois variant of regula falsi in
//! √μₛ, in which φ is close to linear, starting from the scene's friction;
//! it stops when the column is within [`TOLERANCE`] of its aim or after
//! [`MAX_COLUMNS`] columns, keeping the closest. A bed within
//! [`BED_TOLERANCE`] of the target at the scene's friction is kept as it is.
//! Columns are ordinary beds: cached under their own keys, so a second run
//! repeats none of them.

use super::{load_or_settle, BedError, BedSpec};
use std::path::Path;

/// Footprint of the calibration column, in largest particle diameters per side.
pub const COLUMN_DIAMETERS: f64 = 12.0;
/// Accepted distance of the column's interior packing from the target.
pub const TOLERANCE: f64 = 0.0025;
/// Most columns settled for one target.
pub const MAX_COLUMNS: usize = 8;
/// Accepted distance of the bed settled with the scene's own friction from
/// the target: such a bed is used without calibration.
pub const BED_TOLERANCE: f64 = 0.005;
/// Highest settle friction tried (the loosest preparation).
pub const MAX_SETTLE_FRICTION: f64 = 2.0;

/// The outcome of a calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// Requested interior packing fraction.
    pub target: f64,
    /// Interior packing fraction of the bed settled with the scene's own
    /// friction.
    pub natural_packing_fraction: f64,
    /// That bed's packing less the column's at the same friction: the
    /// column is aimed at `target − column_offset`.
    pub column_offset: f64,
    /// Settle friction chosen.
    pub settle_friction: f64,
    /// Interior packing fraction of the calibration column at that friction.
    pub column_packing_fraction: f64,
    /// (settle friction, column interior packing fraction) of every column,
    /// in the order settled.
    pub trials: Vec<(f64, f64)>,
}

/// The calibration column of `spec` settled with friction `settle_friction`
/// (see the module documentation). Its particle count keeps the bed's count
/// per floor area, so it has the bed's depth.
pub fn calibration_column(spec: &BedSpec, settle_friction: f64) -> BedSpec {
    let width = COLUMN_DIAMETERS * 2.0 * spec.sizes.max_radius();
    let mut col = spec.clone();
    let mut area_ratio = 1.0;
    for k in 0..2 {
        let (lo, hi) = (spec.container_min[k], spec.container_max[k]);
        let half = (0.5 * width).min(0.5 * (hi - lo));
        let centre = 0.5 * (lo + hi);
        col.container_min[k] = centre - half;
        col.container_max[k] = centre + half;
        col.fill_min[k] = spec.fill_min[k].max(centre - half);
        col.fill_max[k] = spec.fill_max[k].min(centre + half);
        area_ratio *= 2.0 * half / (hi - lo);
    }
    col.count = ((spec.count as f64 * area_ratio).round() as usize).max(1);
    col.settle_friction = Some(settle_friction);
    col.settle_wall_friction = Some(0.0);
    col.target_packing_fraction = None;
    col
}

/// Finds the settle friction that gives `spec`'s bed the interior packing
/// fraction `target`, given the packing `natural` of its bed settled with the
/// scene's own friction (see the module documentation). Fails when the
/// target lies outside what settling with friction 0 to
/// [`MAX_SETTLE_FRICTION`] gives.
pub fn calibrate_settle_friction(
    spec: &BedSpec,
    target: f64,
    natural: f64,
    cache_dir: &Path,
) -> Result<Calibration, BedError> {
    let mut trials: Vec<(f64, f64)> = Vec::new();
    let mu0 = spec.pair.friction.clamp(0.0, MAX_SETTLE_FRICTION);
    let column0 = load_or_settle(&calibration_column(spec, mu0), cache_dir)?
        .stats
        .interior_packing_fraction;
    trials.push((mu0, column0));
    let column_offset = natural - column0;
    let result =
        |settle_friction: f64, column_packing_fraction: f64, trials: Vec<(f64, f64)>| Calibration {
            target,
            natural_packing_fraction: natural,
            column_offset,
            settle_friction,
            column_packing_fraction,
            trials,
        };
    if (natural - target).abs() <= BED_TOLERANCE {
        return Ok(result(spec.pair.friction, column0, trials));
    }
    // The column's aim, and the bed packing a column packing stands for.
    let aim = target - column_offset;
    let bed_of = |column: f64| column + column_offset;
    // Residual φ_col(μ) − aim of one column.
    let residual = |mu: f64, trials: &mut Vec<(f64, f64)>| -> Result<f64, BedError> {
        let bed = load_or_settle(&calibration_column(spec, mu), cache_dir)?;
        let phi = bed.stats.interior_packing_fraction;
        trials.push((mu, phi));
        Ok(phi - aim)
    };
    let f0 = column0 - aim;
    if f0.abs() > TOLERANCE {
        // φ falls with μ: a bed too loose (f < 0) needs less friction.
        let mu_end = if f0 < 0.0 { 0.0 } else { MAX_SETTLE_FRICTION };
        let f_end = residual(mu_end, &mut trials)?;
        if f_end.abs() > TOLERANCE && f_end.signum() == f0.signum() {
            let phi = |f: f64| bed_of(f + aim);
            let (loosest, densest) = if f0 < 0.0 {
                (phi(f0), phi(f_end))
            } else {
                (phi(f_end), phi(f0))
            };
            return Err(BedError::TargetPacking {
                target,
                loosest,
                densest,
                max_friction: if f0 < 0.0 {
                    spec.pair.friction
                } else {
                    MAX_SETTLE_FRICTION
                },
            });
        }
        if f_end.abs() > TOLERANCE {
            // Bracket [a, b] in x = √μ with f(a) > 0 > f(b), a < b.
            let (x0, x_end) = (mu0.sqrt(), mu_end.sqrt());
            let (mut a, mut fa, mut b, mut fb) = if f0 < 0.0 {
                (x_end, f_end, x0, f0)
            } else {
                (x0, f0, x_end, f_end)
            };
            let mut last_side = 0;
            while trials.len() < MAX_COLUMNS {
                let x = if fa > fb {
                    (a * fb - b * fa) / (fb - fa)
                } else {
                    0.5 * (a + b)
                };
                let f = residual(x * x, &mut trials)?;
                if f.abs() <= TOLERANCE {
                    break;
                }
                if f > 0.0 {
                    a = x;
                    fa = f;
                    if last_side == 1 {
                        fb *= 0.5;
                    }
                    last_side = 1;
                } else {
                    b = x;
                    fb = f;
                    if last_side == -1 {
                        fa *= 0.5;
                    }
                    last_side = -1;
                }
            }
        }
    }
    let &(settle_friction, column_packing_fraction) = trials
        .iter()
        .min_by(|p, q| (p.1 - aim).abs().total_cmp(&(q.1 - aim).abs()))
        .expect("at least one column");
    Ok(result(settle_friction, column_packing_fraction, trials))
}
