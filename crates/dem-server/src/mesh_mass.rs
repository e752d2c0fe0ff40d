//! A mesh body's mass against the size of its mesh: an STL file carries no
//! units, so a mesh drawn in millimetres and loaded without `scale = 1e-3`
//! is a thousand times too large, one scaled twice a thousand times too
//! small, and a mass in grams a thousand times too heavy. Each puts the
//! body's mean density over its mesh's bounding sphere (about its centre of
//! mass) outside what a body can have.

use cosim_dem::geometry::TriMesh;
use cosim_scene::validate::mass_properties::MIN_MASS_FRACTION_OF_SOLID;
use cosim_scene::{Body, Scene};

/// Largest mean density of a body over its mesh's bounding sphere
/// [kg/m³]: some four times osmium's 22 590 kg/m³, the densest element,
/// so no body, however full, reaches it.
pub const MAX_MEAN_DENSITY_KG_M3: f64 = 1e5;

/// Refuses body `i`'s mass when its mean density over the bounding sphere
/// of `mesh` is above [`MAX_MEAN_DENSITY_KG_M3`], or below
/// [`MIN_MASS_FRACTION_OF_SOLID`] of its material's density (the floor an
/// analytic shape has).
pub fn check_mesh_mass(scene: &Scene, i: usize, b: &Body, mesh: &TriMesh) -> Result<(), String> {
    let c = b.com_offset;
    let radius = mesh
        .vertices()
        .iter()
        .map(|v| ((v.x - c[0]).powi(2) + (v.y - c[1]).powi(2) + (v.z - c[2]).powi(2)).sqrt())
        .fold(0.0, f64::max);
    let volume = 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
    if !(volume.is_finite() && volume > 0.0 && b.mass.is_finite() && b.mass > 0.0) {
        return Ok(());
    }
    let mean = b.mass / volume;
    let units = "(a mesh in millimetres needs scale = 1e-3, a mass is in kg)";
    if mean > MAX_MEAN_DENSITY_KG_M3 {
        return Err(format!(
            "bodies[{i}].mass: {} kg in a mesh of bounding radius {radius:.4e} m about the \
             centre of mass is a mean density of {mean:.3e} kg/m³, above the {MAX_MEAN_DENSITY_KG_M3:e} \
             kg/m³ no body reaches (osmium, the densest element, is 22 590 kg/m³) {units}",
            b.mass
        ));
    }
    let Some(density) = b
        .material
        .as_deref()
        .and_then(|n| scene.material(n))
        .map(|m| m.density)
    else {
        return Ok(());
    };
    let least = MIN_MASS_FRACTION_OF_SOLID * density * volume;
    if b.mass < least {
        return Err(format!(
            "bodies[{i}].mass: {} kg in a mesh of bounding radius {radius:.4e} m about the \
             centre of mass is a mean density of {mean:.3e} kg/m³, below \
             {MIN_MASS_FRACTION_OF_SOLID:e} of its material's {density} kg/m³ (a thin shell is \
             some 1e-3) {units}",
            b.mass
        ));
    }
    Ok(())
}
