//! Scheme `implicit`: its `[coupling.implicit]` settings load with their
//! defaults, and what a run could not do is refused naming the key path.

use std::path::Path;

use cosim_scene::{load_with_overrides, Acceleration, LoadError, Scheme};

fn small() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sphere_drop_small.toml")
}

/// The key paths of the issues a load with `sets` reports (empty: loaded).
fn refused_keys(sets: &[(&str, &str)]) -> Vec<String> {
    match load_with_overrides(&small(), sets) {
        Ok(_) => Vec::new(),
        Err(LoadError::Invalid { issues, .. }) => issues.into_iter().map(|i| i.key).collect(),
        Err(e) => vec![format!("not a validation error: {e}")],
    }
}

#[test]
fn the_implicit_scheme_loads_with_its_defaults_or_the_scenes_settings() {
    let s = load_with_overrides(&small(), &[("coupling.scheme", "implicit")]).unwrap();
    assert_eq!(s.coupling.scheme, Scheme::Implicit);
    let d = s.coupling.implicit_settings();
    assert_eq!(d.acceleration, Acceleration::IqnIls);
    assert_eq!((d.relaxation, d.max_iterations), (0.5, 20));
    let s = load_with_overrides(
        &small(),
        &[
            ("coupling.scheme", "implicit"),
            (
                "coupling.implicit",
                "{ acceleration = \"aitken\", tolerance = 1e-4, max_iterations = 7 }",
            ),
        ],
    )
    .unwrap();
    let i = s.coupling.implicit_settings();
    assert_eq!(i.acceleration, Acceleration::Aitken);
    assert_eq!((i.tolerance, i.max_iterations), (1e-4, 7));
}

#[test]
fn what_an_implicit_run_could_not_do_is_refused_naming_the_key() {
    let implicit = ("coupling.scheme", "implicit");
    let cases: [(&[(&str, &str)], &str); 8] = [
        (
            &[("coupling.implicit", "{ tolerance = 1e-3 }")],
            "coupling.implicit",
        ),
        (
            &[implicit, ("coupling.implicit", "{ relaxation = 0.0 }")],
            "coupling.implicit.relaxation",
        ),
        (
            &[implicit, ("coupling.implicit", "{ relaxation = 1.5 }")],
            "coupling.implicit.relaxation",
        ),
        (
            &[implicit, ("coupling.implicit", "{ tolerance = -1.0 }")],
            "coupling.implicit.tolerance",
        ),
        (
            &[implicit, ("coupling.implicit", "{ max_iterations = 0 }")],
            "coupling.implicit.max_iterations",
        ),
        (
            &[
                implicit,
                ("coupling.implicit", "{ reuse_intervals = 1000 }"),
            ],
            "coupling.implicit.reuse_intervals",
        ),
        (
            &[implicit, ("coupling.interface_jacobian", "true")],
            "coupling.interface_jacobian",
        ),
        (
            &[implicit, ("multibody.command", "[\"my-solver\"]")],
            "coupling.scheme",
        ),
    ];
    for (sets, key) in cases {
        let keys = refused_keys(sets);
        assert!(
            keys.iter().any(|k| k == key),
            "{sets:?}: refused {keys:?}, not {key}"
        );
    }
    let with_checkpoint = load_with_overrides(
        &small(),
        &[implicit, ("checkpoint", "{ every_steps = 100 }")],
    );
    assert!(
        matches!(&with_checkpoint, Err(LoadError::Invalid { issues, .. }) if issues.iter().any(|i| i.key == "checkpoint")),
        "{with_checkpoint:?}"
    );
}
