//! The particle-shape knob of `cosim study`: the scene's spheres (with the
//! scene's rolling resistance standing in for shape) against clumps of 2,
//! 4 and 8 spheres without rolling resistance, each clump of the volume of
//! the scene's sphere (`particles.size` sizes the volume-equivalent sphere).
//!
//! A shape row costs a bed of its own (settled once and cached like any
//! bed) and 2–8 times the contacts, so `--quick` leaves the knob out.

use cosim_scene::Scene;

use crate::study::Setting;

/// The shapes studied: a label and spheres `[x, y, z, r]`.
pub const SHAPES: [(&str, &str); 3] = [
    // A dimer of aspect ratio 1.5.
    ("2-sphere", "[[0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0]]"),
    // A regular tetrahedron of edge 1.2 radii.
    (
        "4-sphere",
        "[[0.0, 0.0, 0.0, 1.0], [1.2, 0.0, 0.0, 1.0], [0.6, 1.03923, 0.0, 1.0], [0.6, 0.34641, 0.97980, 1.0]]",
    ),
    // A rounded box: the corners of a 1.4 × 1.0 × 0.8 box.
    (
        "8-sphere",
        "[[0.0, 0.0, 0.0, 1.0], [1.4, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 1.0], [1.4, 1.0, 0.0, 1.0], \
         [0.0, 0.0, 0.8, 1.0], [1.4, 0.0, 0.8, 1.0], [0.0, 1.0, 0.8, 1.0], [1.4, 1.0, 0.8, 1.0]]",
    ),
];

/// One row per shape for a scene of spheres (none when the scene already
/// has templates).
pub fn shape_settings(scene: &Scene) -> Vec<Setting> {
    if scene
        .particles
        .as_ref()
        .is_none_or(|p| !p.templates.is_empty())
    {
        return Vec::new();
    }
    SHAPES
        .iter()
        .map(|(label, spheres)| Setting {
            knob: "particle_shape",
            label: format!("shape={label} clumps, rolling=off"),
            overrides: vec![
                (
                    "particles.templates".to_string(),
                    format!("[{{ spheres = {spheres} }}]"),
                ),
                ("dem.rolling".to_string(), "none".to_string()),
            ],
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn each_shape_row_gives_a_valid_scene_of_clumps() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sphere_drop_small.toml");
        let scene = cosim_scene::load(&path).unwrap();
        let rows = shape_settings(&scene);
        assert_eq!(rows.len(), 3);
        for (row, (_, spheres)) in rows.iter().zip(SHAPES) {
            let s = cosim_scene::load_with_overrides(&path, &row.overrides)
                .unwrap_or_else(|e| panic!("{}: {e}", row.label));
            let p = s.particles.as_ref().expect("particles");
            assert_eq!(p.templates.len(), 1, "{}", row.label);
            let n = spheres.matches("1.0]").count();
            assert_eq!(p.templates[0].spheres.len(), n, "{}", row.label);
            assert_eq!(
                s.dem.as_ref().unwrap().rolling,
                cosim_scene::RollingModel::None
            );
            assert!(shape_settings(&s).is_empty());
        }
    }
}
