//! Beds of clumps: the shapes a bed mixes, how each particle draws its
//! shape, size and orientation, and the clump records of a snapshot.
//!
//! Each particle draws its template by the number fractions, then its
//! volume-equivalent radius from the bed's size distribution (so a sieve
//! curve grades clumps by the diameter of the sphere of the same volume),
//! then a uniformly random orientation. Templates share the size
//! distribution, so a template's expected share of the mass equals its
//! number fraction. Insertion places the clumps' bounding spheres apart
//! (see [`super::insert_particles`]), which inserts them looser than
//! spheres; settling closes the gaps.

use crate::clump::{ClumpTemplate, TemplateError, TemplateSphere};
use crate::rng::Rng;
use crate::world::{ClumpInit, World};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

type V3 = Vector3<f64>;

/// The clump shapes of a bed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClumpShapes {
    /// Templates: spheres as `[x, y, z, r]` in any frame and unit (each is
    /// reduced to volume-equivalent radius 1, [`ClumpTemplate`]).
    pub templates: Vec<Vec<[f64; 4]>>,
    /// Number fraction of each template (sum 1).
    pub fractions: Vec<f64>,
}

impl ClumpShapes {
    /// The reduced templates, in order.
    pub fn reduced(&self) -> Result<Vec<ClumpTemplate>, (usize, TemplateError)> {
        self.templates
            .iter()
            .enumerate()
            .map(|(k, spheres)| {
                let s: Vec<TemplateSphere> = spheres
                    .iter()
                    .map(|&[x, y, z, r]| TemplateSphere {
                        center: V3::new(x, y, z),
                        radius: r,
                    })
                    .collect();
                ClumpTemplate::new(&s).map_err(|e| (k, e))
            })
            .collect()
    }

    /// Draws a template index by the number fractions.
    pub fn draw_template(&self, rng: &mut Rng) -> u32 {
        let total: f64 = self.fractions.iter().sum();
        let mut u = rng.uniform() * total;
        for (k, f) in self.fractions.iter().enumerate() {
            if u < *f {
                return k as u32;
            }
            u -= f;
        }
        (self.fractions.len() - 1) as u32
    }
}

/// A uniformly random rotation (Shoemake, Graphics Gems III, 1992).
pub fn random_orientation(rng: &mut Rng) -> UnitQuaternion<f64> {
    let (u1, u2, u3) = (rng.uniform(), rng.uniform(), rng.uniform());
    let tau = 2.0 * std::f64::consts::PI;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    UnitQuaternion::from_quaternion(Quaternion::new(
        b * (tau * u3).cos(),
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
    ))
}

/// One clump of a snapshot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClumpRecord {
    /// Template index.
    pub template: u32,
    /// Particle id of its first component (the others follow).
    pub first_id: u32,
    /// Volume-equivalent radius \[m\].
    pub radius: f64,
    /// Centre of mass \[m\].
    pub position: V3,
    /// Orientation as (w, x, y, z).
    pub orientation: [f64; 4],
    /// Velocity [m/s].
    pub velocity: V3,
    /// Angular velocity [rad/s].
    pub angular_velocity: V3,
    /// Angular momentum [kg·m²/s].
    pub angular_momentum: V3,
    /// Force of the last step \[N\].
    pub force: V3,
    /// Torque of the last step [N·m].
    pub torque: V3,
}

impl ClumpRecord {
    /// Bytes of a record in a snapshot file.
    pub const BYTES: usize = 2 * 4 + 8 + 4 * 8 + 6 * 24;
}

/// The clump records of a world, by index (ids ascending).
pub fn records_of(w: &World) -> Vec<ClumpRecord> {
    let Some(c) = w.clumps() else {
        return Vec::new();
    };
    (0..c.len())
        .map(|k| {
            let q = c.orientation[k].quaternion();
            ClumpRecord {
                template: c.template[k],
                first_id: c.first_id[k],
                radius: c.radius[k],
                position: c.pos[k],
                orientation: [q.w, q.i, q.j, q.k],
                velocity: c.vel[k],
                angular_velocity: c.omega[k],
                angular_momentum: c.ang_mom[k],
                force: c.force[k],
                torque: c.torque[k],
            }
        })
        .collect()
}

/// Adds the clumps of `records` to `w` (its templates registered in the
/// records' order) and returns the map from each record's component ids to
/// the new ones as (old first id, new first id, components).
pub fn restore_clumps(w: &mut World, records: &[ClumpRecord]) -> Vec<(u32, u32, u32)> {
    let mut map = Vec::with_capacity(records.len());
    for r in records {
        let [qw, qx, qy, qz] = r.orientation;
        let c = w.add_clump(ClumpInit {
            template: r.template,
            radius: r.radius,
            position: r.position,
            orientation: UnitQuaternion::new_unchecked(Quaternion::new(qw, qx, qy, qz)),
            velocity: r.velocity,
            angular_velocity: r.angular_velocity,
        });
        w.set_clump_state(c, r.angular_momentum, r.force, r.torque);
        let cs = w.clumps().expect("clumps");
        map.push((r.first_id, cs.first_id[c], cs.count[c]));
    }
    map
}
