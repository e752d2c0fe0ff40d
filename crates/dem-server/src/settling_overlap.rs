//! The deepest overlaps the bed meets under gravity, against the overlap
//! limits that stop the DEM: a gravity so strong (or particles so soft)
//! that settling stops with "overlap exceeds", or that the settled bed's
//! bottom layer is pressed past the run's limit, is refused before
//! anything starts.
//!
//! * **Settling fall.** Bed preparation inserts the particles in the lowest
//!   slab of the container that holds them at
//!   [`INSERT_PACKING`] and lets them fall to the bed's packing φ: the top
//!   of the slab falls ΔH = H_insert − H_bed, H = N V̄ / (φ A) (A the
//!   container's floor), and meets the bed below at v = √(2 g ΔH). The
//!   depth of that head-on collision (the `impact_overlap` module's) is
//!   checked against the settling guard's limit
//!   ([`GuardConfig::max_overlap_ratio`]).
//! * **Static column.** A bottom particle carries the column above its
//!   footprint, (2/3) π r² / φ (its share of a layer one diameter thick):
//!   F = ρ g (N V̄ / A) × footprint, on the floor (R* = r, the walls are of
//!   the particles' material); Hertz gives δ = (3F / (4 E* √R*))^(2/3),
//!   the linear law δ = F / kₙ. That overlap stays for the whole run, so it
//!   is checked against the lower of the settling limit and
//!   `dem.overlap_limit_fraction`.
//!
//! φ is `bed.target_packing_fraction`, else random close packing (the
//! longest fall). On the small scene (600 particles of 5 mm, 0.1 m × 0.1 m)
//! the fall's estimate reaches 0.5 × r near |g| = 780 m/s² (settling stops
//! with an overlap at 900 and 1000 m/s², and at none at 800), the static
//! one near |g| = 4600 m/s².

use cosim_dem::bed::INSERT_PACKING;
use cosim_dem::stability::GuardConfig;
use cosim_scene::validate::bed_capacity::{mean_particle_volume, RANDOM_CLOSE_PACKING};
use cosim_scene::Scene;

use crate::impact_overlap::{collision_depth, Model, SmallestParticle};

/// Overlap \[m\] of a particle resting on a flat wall under the load `f` \[N\].
pub(crate) fn static_depth(model: &Model, r_eff: f64, e_star: f64, f: f64) -> f64 {
    match model {
        Model::Hertz => (3.0 * f / (4.0 * e_star * r_eff.sqrt())).powf(2.0 / 3.0),
        Model::Linear { kn } => f / kn,
    }
}

/// Refuses a scene whose bed, under its gravity, overlaps past the DEM's
/// limits while it settles or once it rests; the message names the keys
/// that set it and the limit.
pub fn check_settling_overlap(scene: &Scene) -> Result<(), String> {
    let (Some(dem), Some(p), Some(bed), Some(smallest)) = (
        &scene.dem,
        &scene.particles,
        &scene.bed,
        SmallestParticle::of(scene),
    ) else {
        return Ok(());
    };
    let Some(volume) = mean_particle_volume(&p.size) else {
        return Ok(());
    };
    let SmallestParticle {
        radius: r,
        mass,
        ref material,
        material_index: index,
        ref model,
        ..
    } = smallest;
    let g = scene.gravity.iter().map(|x| x * x).sum::<f64>().sqrt();
    let size = |k: usize| bed.container_max[k] - bed.container_min[k];
    let solid_height = bed.count as f64 * volume / (size(0) * size(1));
    let packing = bed.target_packing_fraction.unwrap_or(RANDOM_CLOSE_PACKING);
    let bed_height = solid_height / packing;
    let insert_height = (solid_height / INSERT_PACKING).min(size(2));
    let fall = (insert_height - bed_height).max(0.0);
    let v = (2.0 * g * fall).sqrt();
    let e_star = smallest.e_star();
    let settle_limit = GuardConfig::default().max_overlap_ratio;
    let stiffness = match model {
        Model::Hertz => format!(
            "materials[{index}].shear_modulus, materials[{index}].poisson ({:?}: G = {:e} Pa, \
             ν = {}, E* = {e_star:.3e} Pa)",
            p.material, material.shear_modulus, material.poisson
        ),
        Model::Linear { kn } => format!("dem.linear.kn = {kn:e} N/m"),
    };
    let gravity = format!(
        "gravity = {:?} (|g| = {g} m/s²), bed.count = {}",
        scene.gravity, bed.count
    );
    let fall_ratio = collision_depth(model, 0.5 * mass, 0.5 * r, e_star, v) / r;
    if fall_ratio.is_nan() || fall_ratio > settle_limit {
        return Err(format!(
            "{gravity}: bed settling drops particles from the insertion slab (top {insert_height:.4} m \
             above the floor) onto the bed (top {bed_height:.4} m at packing {packing}), meeting it \
             at {v:.3} m/s, where two particles of radius {r} m overlap by {fall_ratio:.3} × their \
             radius (head-on, free; {stiffness}), which exceeds the settling overlap limit \
             {settle_limit}: settling would stop with \"overlap exceeds\"; lower |g| or stiffen the \
             particles"
        ));
    }
    let footprint = 2.0 / 3.0 * std::f64::consts::PI * r * r / packing;
    let load = material.density * g * solid_height * footprint;
    let static_ratio = static_depth(model, r, e_star, load) / r;
    let (limit, limit_name) = if dem.overlap_limit_fraction < settle_limit {
        (dem.overlap_limit_fraction, "dem.overlap_limit_fraction")
    } else {
        (settle_limit, "the settling overlap limit")
    };
    if static_ratio.is_nan() || static_ratio > limit {
        return Err(format!(
            "{gravity}: the settled bed's bottom particles carry {load:.3e} N each (the column of \
             {:.4} m of solid above a footprint of {footprint:.3e} m²) and rest on the floor \
             {static_ratio:.3} × their radius deep ({stiffness}), which exceeds {limit_name} = \
             {limit}: the bed cannot bear its own weight; lower |g| or stiffen the particles",
            solid_height
        ));
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The small scene with each `(from, to)` replacement made.
    pub(crate) fn small_scene(edits: &[(&str, &str)]) -> Scene {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../configs/sphere_drop_small.toml");
        let mut text = std::fs::read_to_string(&path).unwrap();
        for (from, to) in edits {
            assert!(text.contains(from), "no {from:?}");
            text = text.replacen(from, to, 1);
        }
        cosim_scene::load::parse_toml(&path, &text).unwrap()
    }

    #[test]
    fn the_small_scene_settles_within_the_limits() {
        check_settling_overlap(&small_scene(&[])).unwrap();
    }

    #[test]
    fn a_gravity_that_stops_settling_with_an_overlap_is_refused() {
        // Measured: settling stops at step 620 with overlap 0.504.
        let g = |v: &str| small_scene(&[("gravity = [0.0, 0.0, -9.81]", v)]);
        let err = check_settling_overlap(&g("gravity = [0.0, 0.0, -1000.0]")).unwrap_err();
        for w in [
            "gravity = [0.0, 0.0, -1000.0]",
            "bed settling",
            "0.552 ×",
            "limit 0.5",
        ] {
            assert!(err.contains(w), "no {w:?} in {err}");
        }
        check_settling_overlap(&g("gravity = [0.0, 0.0, -700.0]")).unwrap();
    }

    #[test]
    fn a_bed_too_soft_for_its_own_weight_is_refused() {
        // A container just taller than the bed (a short fall) of particles
        // of G = 3 kPa: the bottom layer rests half a radius deep.
        let scene = small_scene(&[
            (
                "container_max = [0.05, 0.05, 0.3]",
                "container_max = [0.05, 0.05, 0.05]",
            ),
            ("shear_modulus = 1.538e6", "shear_modulus = 3e3"),
        ]);
        let err = check_settling_overlap(&scene).unwrap_err();
        for w in [
            "cannot bear its own weight",
            "materials[0]",
            "the settling overlap limit = 0.5",
        ] {
            assert!(err.contains(w), "no {w:?} in {err}");
        }
    }
}
