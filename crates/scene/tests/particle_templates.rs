//! Clump templates (`[[particles.templates]]`) are refused, naming the
//! key, when the bed could not use them; the shipped clump scene loads.

mod common;

use common::load;
use std::path::Path;

/// The shipped clump scene with its template tables replaced by `templates`.
fn scene_with(templates: &str) -> (std::path::PathBuf, String) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sphere_drop_clumps.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let start = text.find("[[particles.templates]]").expect("templates");
    let end = text.find("[bed]").expect("bed");
    let text = format!("{}{templates}\n\n{}", &text[..start], &text[end..]);
    (path, text)
}

#[test]
fn the_shipped_clump_scene_loads() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sphere_drop_clumps.toml");
    load(&path, &std::fs::read_to_string(&path).unwrap()).unwrap();
}

#[test]
fn bad_templates_are_refused_naming_the_key() {
    let one = "[[particles.templates]]\n";
    let cases = [
        (
            "a non-positive radius",
            format!("{one}spheres = [[0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0]]"),
            "particles.templates[0].spheres[1]",
        ),
        (
            "an empty template",
            format!("{one}spheres = []"),
            "particles.templates[0].spheres",
        ),
        (
            "fractions not summing to 1",
            format!(
                "{one}spheres = [[0.0, 0.0, 0.0, 1.0]]\nfraction = 0.5\n\n{one}spheres = [[0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0]]\nfraction = 0.4"
            ),
            "particles.templates:",
        ),
        (
            "a missing fraction among several",
            format!(
                "{one}spheres = [[0.0, 0.0, 0.0, 1.0]]\nfraction = 0.5\n\n{one}spheres = [[0.0, 0.0, 0.0, 1.0]]"
            ),
            "particles.templates[1].fraction",
        ),
        (
            "spheres of too different radii for the neighbour grid",
            format!("{one}spheres = [[0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.1]]"),
            "particles.templates[0].spheres",
        ),
        (
            "a missing file",
            format!("{one}file = \"no_such_template.csv\""),
            "particles.templates[0].file",
        ),
        (
            "both spheres and a file",
            format!("{one}spheres = [[0.0, 0.0, 0.0, 1.0]]\nfile = \"clump_tetrahedron.csv\""),
            "particles.templates[0].file",
        ),
    ];
    for (what, templates, key) in cases {
        let (path, text) = scene_with(&templates);
        let err = load(&path, &text).expect_err(what);
        assert!(err.contains(key), "{what}: expected {key} in\n{err}");
    }
}
