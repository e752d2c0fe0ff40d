//! The settled soil bed a DEM server runs on, reported once, in its
//! `Ready` answer.

use serde::{Deserialize, Serialize};

/// The figures of the bed a DEM server built its model on (the part of it
/// the run keeps), as `summary.json` and `cosim sweep` quote them. A figure
/// that does not apply is NaN.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BedReport {
    /// Particles in the run.
    pub particles: u64,
    /// Height of the settled bed above the container floor \[m\].
    pub height: f64,
    /// Median height of the free surface above the floor \[m\].
    pub surface_height: f64,
    /// Solid fraction of the whole bed.
    pub packing_fraction: f64,
    /// Solid fraction away from the walls, floor and surface.
    pub interior_packing_fraction: f64,
    /// Solid fraction of the bed column under the first body (NaN: none).
    pub impact_zone_packing_fraction: f64,
    /// Kinetic energy per particle left when settling stopped \[J\].
    pub residual_ke_per_particle_j: f64,
    /// Inter-particle friction the bed was settled with.
    pub settle_friction: f64,
}

impl BedReport {
    /// Each figure under its `summary.json` key (`particles` apart), in a
    /// fixed order.
    pub fn named(&self) -> [(&'static str, f64); 7] {
        [
            ("bed_height", self.height),
            ("bed_surface_height", self.surface_height),
            ("bed_packing_fraction", self.packing_fraction),
            (
                "bed_interior_packing_fraction",
                self.interior_packing_fraction,
            ),
            (
                "bed_impact_zone_packing_fraction",
                self.impact_zone_packing_fraction,
            ),
            (
                "bed_residual_ke_per_particle_j",
                self.residual_ke_per_particle_j,
            ),
            ("bed_settle_friction", self.settle_friction),
        ]
    }
}
