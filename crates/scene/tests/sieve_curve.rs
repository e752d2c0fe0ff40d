//! A sieve-curve size distribution (`particles.size.kind = "sieve"`) is
//! refused, naming the key, when the sampler could not use it.

mod common;

use common::load;
use std::path::Path;

/// The shipped sieve scene with its `particles.size` line replaced.
fn scene_with(size: &str) -> (std::path::PathBuf, String) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sphere_drop_sieve.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let line = text
        .lines()
        .find(|l| l.starts_with("size = "))
        .expect("the scene has a size line")
        .to_string();
    (path, text.replace(&line, &format!("size = {size}")))
}

#[test]
fn the_shipped_sieve_scene_loads() {
    let (path, text) = scene_with(
        r#"{ kind = "sieve", sizes = [0.006, 0.008, 0.010, 0.012, 0.014], passing = [0.0, 10.0, 40.0, 75.0, 100.0], cutoff = 0.008, scale_fines = 0.009 }"#,
    );
    load(&path, &text).unwrap();
}

#[test]
fn a_bad_sieve_curve_is_refused_naming_the_key() {
    let cases = [
        (
            "non-monotone passing",
            r#"{ kind = "sieve", sizes = [0.006, 0.008, 0.010], passing = [0.0, 50.0, 40.0], cutoff = 0.006 }"#,
            "particles.size.passing[2]",
        ),
        (
            "mismatched lengths",
            r#"{ kind = "sieve", sizes = [0.006, 0.008, 0.010], passing = [0.0, 100.0], cutoff = 0.006 }"#,
            "particles.size.passing",
        ),
        (
            "passing not ending at 100",
            r#"{ kind = "sieve", sizes = [0.006, 0.008, 0.010], passing = [0.0, 50.0, 90.0], cutoff = 0.006 }"#,
            "particles.size.passing[2]",
        ),
        (
            "a size of zero",
            r#"{ kind = "sieve", sizes = [0.0, 0.008, 0.010], passing = [0.0, 50.0, 100.0], cutoff = 0.008 }"#,
            "particles.size.sizes[0]",
        ),
        (
            "decreasing sizes",
            r#"{ kind = "sieve", sizes = [0.006, 0.010, 0.008], passing = [0.0, 50.0, 100.0], cutoff = 0.006 }"#,
            "particles.size.sizes[2]",
        ),
        (
            "cutoff above the largest size",
            r#"{ kind = "sieve", sizes = [0.006, 0.008, 0.010], passing = [0.0, 50.0, 100.0], cutoff = 0.02 }"#,
            "particles.size.cutoff",
        ),
        (
            "size ratio past the neighbour grid",
            r#"{ kind = "sieve", sizes = [0.001, 0.004, 0.010], passing = [0.0, 50.0, 100.0], cutoff = 0.001 }"#,
            "particles.size.cutoff",
        ),
        (
            "scaled fines still past the ratio",
            r#"{ kind = "sieve", sizes = [0.001, 0.004, 0.010], passing = [0.0, 50.0, 100.0], cutoff = 0.001, scale_fines = 0.0015 }"#,
            "particles.size.scale_fines",
        ),
        (
            "scale_fines below the cutoff",
            r#"{ kind = "sieve", sizes = [0.006, 0.008, 0.010], passing = [0.0, 50.0, 100.0], cutoff = 0.007, scale_fines = 0.0065 }"#,
            "particles.size.scale_fines",
        ),
    ];
    for (what, size, key) in cases {
        let (path, text) = scene_with(size);
        let err = match load(&path, &text) {
            Ok(_) => panic!("{what}: accepted, must be refused"),
            Err(e) => e,
        };
        assert!(
            err.contains(key),
            "{what}: error does not name {key}: {err}"
        );
    }
}

/// A wide curve is accepted once `scale_fines` narrows what is modelled.
#[test]
fn scale_fines_admits_a_curve_wider_than_the_grid_allows() {
    let (path, text) = scene_with(
        r#"{ kind = "sieve", sizes = [0.001, 0.004, 0.010], passing = [0.0, 50.0, 100.0], cutoff = 0.001, scale_fines = 0.004 }"#,
    );
    load(&path, &text).unwrap();
}

/// A refused curve is reported alone: the checks derived from the sizes
/// (bed top, capacity, container width) would quote sizes the run never
/// uses, so they are left out until the curve is accepted.
#[test]
fn a_refused_curve_hides_the_checks_derived_from_it() {
    let (path, text) = scene_with(
        r#"{ kind = "sieve", sizes = [0.006, 0.008, 0.010], passing = [0.0, 50.0, 100.0], cutoff = 0.02 }"#,
    );
    let err = load(&path, &text).expect_err("a cutoff above the largest size is refused");
    assert!(err.contains("particles.size.cutoff"), "{err}");
    assert!(!err.contains("expected bed top"), "{err}");
}
