//! How many particles a bed's container can hold: the bed is poured into the
//! container, so its particles' solid volume cannot exceed the container's
//! volume times the densest random packing of spheres.

use std::f64::consts::PI;

use super::Checker;
use crate::schema::{Bed, SizeDistribution};

/// Random close packing of spheres: no poured bed is denser.
pub const RANDOM_CLOSE_PACKING: f64 = 0.64;

/// Mean volume of one particle of a size distribution \[m³\] (number
/// fractions: a discrete entry's weight counts particles, not volume).
pub fn mean_particle_volume(size: &SizeDistribution) -> Option<f64> {
    let mean_r3 = match size {
        SizeDistribution::Mono { radius } => radius.powi(3),
        // E[r³] for r uniform in [a, b]: (b⁴ − a⁴) / (4 (b − a)).
        SizeDistribution::Uniform { min, max } => (min + max) * (min * min + max * max) / 4.0,
        SizeDistribution::Discrete { radii, fractions } => {
            let total: f64 = fractions.iter().sum();
            radii
                .iter()
                .zip(fractions)
                .map(|(r, f)| f * r.powi(3))
                .sum::<f64>()
                / total
        }
        SizeDistribution::Sieve { .. } => {
            super::sieve_curve::number_mean_diameter_power(size, 3.0)? / 8.0
        }
    };
    let v = 4.0 / 3.0 * PI * mean_r3;
    (v.is_finite() && v > 0.0).then_some(v)
}

/// Most particles of the distribution the container holds at
/// [`RANDOM_CLOSE_PACKING`].
pub fn max_particles(bed: &Bed, size: &SizeDistribution) -> Option<f64> {
    let volume: f64 = (0..3)
        .map(|k| bed.container_max[k] - bed.container_min[k])
        .product();
    let per_particle = mean_particle_volume(size)?;
    (volume.is_finite() && volume > 0.0)
        .then(|| (RANDOM_CLOSE_PACKING * volume / per_particle).floor())
}

/// Refuses a `bed.count` the container cannot hold.
pub(super) fn check_bed_capacity(c: &mut Checker, bed: &Bed, size: &SizeDistribution) {
    let Some(most) = max_particles(bed, size) else {
        return;
    };
    if bed.count as f64 > most {
        c.push(
            "bed.count",
            format!(
                "{} particles do not fit in the container: at random close packing \
                 ({RANDOM_CLOSE_PACKING}) it holds at most {most:.0} of mean volume {:.3e} m³ \
                 (the random insertion jams well before, near 0.38 for equal spheres)",
                bed.count,
                mean_particle_volume(size).unwrap_or(f64::NAN),
            ),
        );
    }
}
