//! The kinetic energy a settling bed keeps under gravity, against
//! `bed.settle_ke_per_particle`: settling ends once the bed gains less than
//! that per particle in a window started from rest, an absolute energy in
//! joules, while what a jammed bed still gains grows with |g|. A threshold
//! below it ends bed preparation with "not settled" after its last step, so
//! it is refused before anything starts.
//!
//! The residual energy follows the elastic energy of a contact that carries
//! one particle's weight F = m g between two particles of the smallest
//! radius r (R* = r/2): U = (2/5) F δ with the Hertz depth
//! δ = (3F / (4 E* √R*))^(2/3), U = F² / (2 kₙ) with the linear law, so it
//! grows as |g|^(5/3) (Hertz). On the small scene (600 particles of 5 mm,
//! Hertz, E* = 2.2 MPa) settling with a threshold too low to end it keeps,
//! over its second half, a kinetic energy per particle whose lowest and
//! median values are 1.4e-4 U and 4.7e-4 U at |g| = 100 m/s², 2.3e-4 U and
//! 5.3e-4 U at 300, 2.1e-4 U and 5.2e-4 U at 700 (4.4e-5 U at lowest when
//! settled at the scene's step instead of the faster settling step).
//! [`UNREACHABLE_FRACTION`] lies below all of them; [`SUGGESTED_FRACTION`]
//! above every median.

use cosim_scene::Scene;

use crate::impact_overlap::{Model, SmallestParticle};
use crate::settling_overlap::static_depth;

/// A threshold below this fraction of U cannot be reached while settling.
pub const UNREACHABLE_FRACTION: f64 = 4e-5;

/// The fraction of U suggested as a threshold settling reaches.
pub const SUGGESTED_FRACTION: f64 = 2e-3;

/// Elastic energy \[J\] of a contact between two particles of radius `r`
/// \[m\] pressed by the force `f` \[N\].
fn contact_energy(model: &Model, r: f64, e_star: f64, f: f64) -> f64 {
    let depth = static_depth(model, 0.5 * r, e_star, f);
    match model {
        Model::Hertz => 0.4 * f * depth,
        Model::Linear { .. } => 0.5 * f * depth,
    }
}

/// Refuses a scene whose `bed.settle_ke_per_particle` is below the kinetic
/// energy its bed keeps while settling under the scene's gravity; the
/// message names the keys, the estimate and a threshold that settling
/// reaches.
pub fn check_settling_energy(scene: &Scene) -> Result<(), String> {
    let (Some(bed), Some(smallest)) = (&scene.bed, SmallestParticle::of(scene)) else {
        return Ok(());
    };
    let SmallestParticle {
        radius: r,
        mass,
        material_index: index,
        ref model,
        ..
    } = smallest;
    let g = scene.gravity.iter().map(|x| x * x).sum::<f64>().sqrt();
    let weight = mass * g;
    let e_star = smallest.e_star();
    let energy = contact_energy(model, r, e_star, weight);
    let residual = UNREACHABLE_FRACTION * energy;
    let threshold = bed.settle_ke_per_particle;
    if threshold < residual {
        let stiffness = match model {
            Model::Hertz => format!(
                "materials[{index}].shear_modulus, materials[{index}].poisson ({:?}: E* = \
                 {e_star:.3e} Pa)",
                smallest.material_name
            ),
            Model::Linear { kn } => format!("dem.linear.kn = {kn:e} N/m"),
        };
        return Err(format!(
            "bed.settle_ke_per_particle = {threshold:e} J is below the kinetic energy a settling \
             bed keeps under gravity = {:?} (|g| = {g} m/s²): at least about {residual:.1e} J per \
             particle ({UNREACHABLE_FRACTION:e} × the elastic energy {energy:.3e} J of a contact \
             between two particles of radius {r} m carrying one's weight, {weight:.3e} N; \
             {stiffness}), so bed preparation would end with \"not settled\"; set \
             bed.settle_ke_per_particle to {:.1e} J or more, or lower |g|",
            scene.gravity,
            SUGGESTED_FRACTION * energy
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settling_overlap::tests::small_scene;

    #[test]
    fn the_small_scene_reaches_its_threshold() {
        check_settling_energy(&small_scene(&[])).unwrap();
    }

    #[test]
    fn a_threshold_below_what_a_strong_gravity_leaves_is_refused() {
        // Measured: not settled after 400000 steps, the bed keeping 4.4e-9
        // to 7e-8 J per particle.
        let g = |v: &str| small_scene(&[("gravity = [0.0, 0.0, -9.81]", v)]);
        let err = check_settling_energy(&g("gravity = [0.0, 0.0, -700.0]")).unwrap_err();
        for w in [
            "bed.settle_ke_per_particle = 1e-9 J",
            "gravity = [0.0, 0.0, -700.0]",
            "|g| = 700 m/s²",
            "about 4.0e-9 J",
            "to 2.0e-7 J or more",
        ] {
            assert!(err.contains(w), "no {w:?} in {err}");
        }
        check_settling_energy(&g("gravity = [0.0, 0.0, -100.0]")).unwrap();
    }
}
