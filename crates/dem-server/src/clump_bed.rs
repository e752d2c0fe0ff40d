//! A scene's clump templates as the bed sees them, and the sizes the
//! time-step checks take from them.

use cosim_dem::bed::ClumpShapes;
use cosim_scene::Scene;
use std::path::Path;

/// The scene's clump shapes (None: spheres), files read; the error names
/// the key.
pub(crate) fn clump_shapes(scene: &Scene) -> Result<Option<ClumpShapes>, String> {
    let Some(p) = scene.particles.as_ref().filter(|p| !p.templates.is_empty()) else {
        return Ok(None);
    };
    let mut templates = Vec::with_capacity(p.templates.len());
    for (k, t) in p.templates.iter().enumerate() {
        let spheres = t
            .resolved_spheres(Path::new(""))
            .map_err(|e| format!("particles.templates[{k}].file: {e}"))?;
        templates.push(spheres);
    }
    let fractions = p
        .templates
        .iter()
        .map(|t| t.fraction.unwrap_or(1.0))
        .collect();
    let shapes = ClumpShapes {
        templates,
        fractions,
    };
    shapes
        .reduced()
        .map_err(|(k, e)| format!("particles.templates[{k}]: {e}"))?;
    Ok(Some(shapes))
}

/// Radius of a particle's smallest sphere ÷ its size (its volume-equivalent
/// radius): 1 for spheres, the smallest over the templates for clumps.
pub(crate) fn smallest_sphere_scale(scene: &Scene) -> f64 {
    match clump_shapes(scene) {
        Ok(Some(shapes)) => shapes
            .reduced()
            .map(|ts| {
                ts.iter()
                    .map(|t| t.smallest_radius())
                    .fold(f64::INFINITY, f64::min)
            })
            .unwrap_or(1.0),
        _ => 1.0,
    }
}

/// Refuses clumps whose bounding sphere at the largest size is wider than
/// the container's narrowest side.
pub(crate) fn check_fits(scene: &Scene, largest_size: f64) -> Result<(), String> {
    let (Some(shapes), Some(bed)) = (clump_shapes(scene)?, scene.bed.as_ref()) else {
        return Ok(());
    };
    let width = (0..2)
        .map(|k| bed.container_max[k] - bed.container_min[k])
        .fold(f64::INFINITY, f64::min);
    let reduced = shapes
        .reduced()
        .map_err(|(k, e)| format!("particles.templates[{k}]: {e}"))?;
    for (k, t) in reduced.iter().enumerate() {
        let d = 2.0 * t.bounding_radius() * largest_size;
        if d >= width {
            return Err(format!(
                "particles.templates[{k}]: a clump of the largest size spans {d:.4} m, \
                 not less than the container's narrowest side {width:.4} m"
            ));
        }
    }
    Ok(())
}
