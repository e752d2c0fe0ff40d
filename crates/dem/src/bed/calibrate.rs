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
//! effect). The root is found by the Illinois variant of regula falsi in
//! √μₛ, in which φ is close to linear, starting from the scene's friction;
//! it stops when the column is within [`TOLERANCE`] of its aim or after
//! [`MAX_COLUMNS`] columns, keeping the closest.
//!
//! A column does not always pack like the wide bed: a bed with rough walls
//! packs looser (measured on the flagship's 2.4 m bed at μₛ 0.6: column
//! 0.560, bed 0.546 with walls of μ 0.6, 0.562 with frictionless walls).
//! So [`generate_or_load`](super::generate_or_load) aims the column at the
//! target itself, settles the bed with the friction found, and only if that
//! bed misses the target by more than [`BED_TOLERANCE`] aims the columns
//! again at the target shifted by the measured column-to-bed offset,
//! φ_col(μₛ) = φ_target − (φ_bed(μ₁) − φ_col(μ₁)), and settles the bed a
//! second time. Columns are ordinary beds: cached under their own keys, so
//! the second search and a second run repeat none of them.
//!
//! The friction that gives a packing is a property of the spec, not of one
//! realisation: how a seed's column or bed packs at a given friction is
//! scatter, and a search per seed let that scatter decide how many columns
//! and beds each seed settled (the flagship's seed 2 took four columns and
//! two beds, seeds 1 and 3–5 one of each). So the calibration above is made once per spec, on the
//! columns and bed of [`CALIBRATION_SEED`] whatever the spec's seed, and
//! every seed's bed is settled once with the friction found: an ensemble
//! over seeds shares one calibration (cached with its columns and bed,
//! whose keys hold the code's fingerprint), and a seed's own bed packs
//! within the bed scatter of the calibration bed.

use super::progress::{BedProgress, Preparing};
use super::{load_or_settle, BedError, BedSpec};
use std::path::Path;

/// Footprint of the calibration column, in largest particle diameters per side.
pub const COLUMN_DIAMETERS: f64 = 12.0;
/// Accepted distance of the column's interior packing from the target.
pub const TOLERANCE: f64 = 0.0025;
/// Most columns settled for one target.
pub const MAX_COLUMNS: usize = 8;
/// Accepted distance of a settled bed's interior packing from the target:
/// a bed this close is not settled again with a corrected column aim.
pub const BED_TOLERANCE: f64 = 0.005;
/// Highest settle friction tried (the loosest preparation).
pub const MAX_SETTLE_FRICTION: f64 = 2.0;
/// The seed whose columns and bed calibrate the settle friction for every
/// seed of a spec: the scenes' default `bed.seed`, so a scene left at its
/// default seed settles no bed beyond its own.
pub const CALIBRATION_SEED: u64 = 1;

/// The outcome of a calibration.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// Requested interior packing fraction.
    pub target: f64,
    /// Seed of the columns and beds settled for the calibration
    /// ([`CALIBRATION_SEED`] in a preparation).
    pub seed: u64,
    /// Bed packing less column packing assumed by the search: the column is
    /// aimed at `target − column_offset` (0 in the first search, measured
    /// on the first bed in the second).
    pub column_offset: f64,
    /// Settle friction chosen.
    pub settle_friction: f64,
    /// Interior packing fraction of the calibration column at that friction.
    pub column_packing_fraction: f64,
    /// (settle friction, column interior packing fraction) of every column
    /// of the last search, in the order tried.
    pub trials: Vec<(f64, f64)>,
    /// (settle friction, bed interior packing fraction) of every full bed
    /// of seed `seed` settled for the target, in order: one, or two when
    /// the first missed by more than [`BED_TOLERANCE`]. The last one's
    /// friction is `settle_friction`.
    pub beds: Vec<(f64, f64)>,
}

/// The calibration column of `spec` settled with friction `settle_friction`
/// (see the module documentation). Its particle count keeps the bed's count
/// per floor area, so it has the bed's depth.
pub fn calibration_column(spec: &BedSpec, settle_friction: f64) -> BedSpec {
    let width = COLUMN_DIAMETERS * 2.0 * spec.max_particle_radius();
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

/// Finds the settle friction whose calibration column packs to
/// `target − column_offset` (see the module documentation); `beds` of the
/// result is left empty for the caller. Fails when the target lies outside
/// what settling with friction 0 to [`MAX_SETTLE_FRICTION`] gives. The
/// columns take `spec`'s seed. `columns` counts the columns of the whole preparation (for `progress`).
pub fn calibrate_settle_friction(
    spec: &BedSpec,
    target: f64,
    column_offset: f64,
    cache_dir: &Path,
    columns: &mut usize,
    progress: &mut dyn BedProgress,
) -> Result<Calibration, BedError> {
    let mut trials: Vec<(f64, f64)> = Vec::new();
    let mut column = |mu: f64, progress: &mut dyn BedProgress| {
        *columns += 1;
        let what = Preparing::Column {
            index: *columns,
            settle_friction: mu,
        };
        load_or_settle(&calibration_column(spec, mu), cache_dir, what, progress)
    };
    let mu0 = spec.pair.friction.clamp(0.0, MAX_SETTLE_FRICTION);
    let column0 = column(mu0, progress)?.stats.interior_packing_fraction;
    trials.push((mu0, column0));
    // The column's aim, and the bed packing a column packing stands for.
    let aim = target - column_offset;
    let bed_of = |column: f64| column + column_offset;
    // Residual φ_col(μ) − aim of one column.
    let mut residual = |mu: f64, trials: &mut Vec<(f64, f64)>| -> Result<f64, BedError> {
        let bed = column(mu, progress)?;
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
    Ok(Calibration {
        target,
        seed: spec.seed,
        column_offset,
        settle_friction,
        column_packing_fraction,
        trials,
        beds: Vec::new(),
    })
}
