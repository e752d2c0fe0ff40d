//! What `validate` refuses beyond types and signs: values the solvers cannot
//! run (a bed the container cannot hold, a step too small to finish, masses
//! and inertias below their floors, an impossible inertia tensor), a
//! fixed-size array of the wrong length, and names that break CSV headers.
//! Each case is refused naming its key; each shipped scene still loads.

use std::path::{Path, PathBuf};

use cosim_scene::load::parse_toml;
use cosim_scene::{load_with_overrides, validate, Issue, LoadError};

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

fn text_of(scene: &str) -> String {
    std::fs::read_to_string(configs().join(scene)).unwrap()
}

/// The issues of a shipped scene with `from` replaced by `to` (which must
/// occur in it).
fn issues_with(scene: &str, from: &str, to: &str) -> Vec<Issue> {
    let text = text_of(scene);
    assert!(text.contains(from), "{scene} has no {from:?}");
    let edited = text.replace(from, to);
    let parsed = parse_toml(Path::new(scene), &edited).unwrap();
    validate(&parsed, &configs())
}

/// Asserts that exactly the issues naming `key` mention `words`, and that
/// there is at least one.
fn assert_refused(issues: &[Issue], key: &str, words: &str) {
    let named: Vec<&Issue> = issues.iter().filter(|i| i.key == key).collect();
    assert!(!named.is_empty(), "no issue names {key}: {issues:?}");
    assert!(
        named.iter().any(|i| i.rule.contains(words)),
        "{key}: {named:?} does not say {words:?}"
    );
}

fn assert_no_issue_for(issues: &[Issue], key: &str) {
    assert!(
        issues.iter().all(|i| i.key != key),
        "{key} refused: {issues:?}"
    );
}

#[test]
fn every_shipped_scene_loads() {
    let mut n = 0;
    for entry in std::fs::read_dir(configs()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            cosim_scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 6, "only {n} scenes");
}

#[test]
fn a_gravity_of_four_elements_is_refused_naming_it() {
    let text = text_of("sphere_drop_small.toml").replace(
        "gravity = [0.0, 0.0, -9.81]",
        "gravity = [0.0, 0.0, -9.81, 1.0]",
    );
    match parse_toml(Path::new("x.toml"), &text) {
        Err(LoadError::Schema { key, message, .. }) => {
            assert_eq!(key, "gravity");
            assert!(message.contains("too many elements"), "{message}");
        }
        other => panic!("accepted or wrong error: {other:?}"),
    }
    let overridden = load_with_overrides(
        &configs().join("sphere_drop_small.toml"),
        &[("gravity", "[0.0, 0.0, -9.81, 1.0]")],
    );
    assert!(
        matches!(&overridden, Err(LoadError::Schema { key, .. }) if key == "gravity"),
        "{overridden:?}"
    );
    let short = text_of("sphere_drop_small.toml")
        .replace("gravity = [0.0, 0.0, -9.81]", "gravity = [0.0, -9.81]");
    assert!(parse_toml(Path::new("x.toml"), &short).is_err());
}

#[test]
fn names_that_would_break_a_csv_header_are_refused() {
    for bad in ["a,b", "a\\\"b", "a\\nb", "a b", "a;b"] {
        let issues = issues_with(
            "sphere_drop_small.toml",
            "name = \"sphere\"",
            &format!("name = \"{bad}\""),
        );
        assert_refused(&issues, "bodies[0].name", "letters, digits");
        let issues = issues_with(
            "lander_legs.toml",
            "name = \"strut_ne\"",
            &format!("name = \"{bad}\""),
        );
        assert_refused(&issues, "multibody.springs[0].name", "letters, digits");
    }
    let issues = issues_with(
        "sphere_drop_small.toml",
        "name = \"sphere\"",
        "name = \"Sphere-1.a_b\"",
    );
    assert!(issues.is_empty(), "{issues:?}");
}

#[test]
fn a_bed_count_beyond_what_the_container_holds_is_refused_with_the_number_that_fits() {
    // 0.1 × 0.1 × 0.3 m at 0.64 holds 0.64 · 3e-3 / (4/3 π 0.005³) = 3666.9 spheres.
    let issues = issues_with("sphere_drop_small.toml", "count = 600", "count = 100000000");
    assert_refused(&issues, "bed.count", "at most 3666");
    let issues = issues_with("sphere_drop_small.toml", "count = 600", "count = 3667");
    assert_refused(&issues, "bed.count", "do not fit");
    let issues = issues_with("sphere_drop_small.toml", "count = 600", "count = 3666");
    assert_no_issue_for(&issues, "bed.count");
}

#[test]
fn the_mean_particle_volume_follows_the_size_distribution() {
    use cosim_scene::validate::bed_capacity::mean_particle_volume;
    use cosim_scene::SizeDistribution;
    let sphere = |r: f64| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    let mono = mean_particle_volume(&SizeDistribution::Mono { radius: 0.01 }).unwrap();
    assert!((mono - sphere(0.01)).abs() < 1e-18);
    // E[r³] of r uniform in [1, 3] = (81 − 1) / 8 = 10.
    let uniform = mean_particle_volume(&SizeDistribution::Uniform { min: 1.0, max: 3.0 }).unwrap();
    assert!((uniform - 4.0 / 3.0 * std::f64::consts::PI * 10.0).abs() < 1e-12);
    let discrete = mean_particle_volume(&SizeDistribution::Discrete {
        radii: vec![1.0, 2.0],
        fractions: vec![0.5, 0.5],
    })
    .unwrap();
    assert!((discrete - 4.0 / 3.0 * std::f64::consts::PI * 4.5).abs() < 1e-12);
}

#[test]
fn a_dem_step_too_small_to_finish_is_refused_naming_the_limit() {
    let issues = issues_with("sphere_drop_small.toml", "dt = 2e-5", "dt = 1e-300");
    assert_refused(&issues, "dem.dt", "at least duration / 1e9 = 1.500e-10 s");
    // 5e5 steps per interval of 600 particles: 0.3 s at 1 ns per
    // particle-step, beyond a 0.1 s step deadline.
    let text = text_of("sphere_drop_small.toml")
        .replace("dt = 2e-5", "dt = 2e-10")
        .replace(
            "wait = \"block\"",
            "wait = \"block\"\nstep_deadline_s = 0.1",
        );
    let scene = parse_toml(Path::new("x.toml"), &text).unwrap();
    let issues = validate(&scene, &configs());
    assert_refused(
        &issues,
        "dem.dt",
        "more than coupling.step_deadline_s = 0.1 s",
    );
    let text = text.replace("step_deadline_s = 0.1", "step_deadline_s = 1.0");
    let scene = parse_toml(Path::new("x.toml"), &text).unwrap();
    assert_no_issue_for(&validate(&scene, &configs()), "dem.dt");
}

#[test]
fn a_mass_below_its_floor_is_refused() {
    let issues = issues_with("sphere_drop_small.toml", "mass = 0.5105", "mass = 1e-300");
    assert_refused(&issues, "bodies[0].mass", "at least 1e-9 kg");
    // A millionth of a solid steel sphere of 25 mm is 5.1e-7 kg.
    let issues = issues_with("sphere_drop_small.toml", "mass = 0.5105", "mass = 1e-7");
    assert_refused(&issues, "bodies[0].mass", "of a solid of its material");
    let issues = issues_with("sphere_drop_small.toml", "mass = 0.5105", "mass = 1e-6");
    assert_no_issue_for(&issues, "bodies[0].mass");
}

#[test]
fn an_inertia_too_small_for_the_bodys_lever_arm_is_refused() {
    // The bob hangs 1 m from its joint: m L² = 1 kg·m², the floor 1e-8 of it.
    let issues = issues_with(
        "pendulum.toml",
        "inertia = [1e-4, 1e-4, 1e-4]",
        "inertia = [1e-11, 1e-11, 1e-11]",
    );
    assert_refused(&issues, "bodies[0].inertia", "below 1e-8 m L²");
    let issues = issues_with(
        "pendulum.toml",
        "inertia = [1e-4, 1e-4, 1e-4]",
        "inertia = [2e-8, 2e-8, 2e-8]",
    );
    assert_no_issue_for(&issues, "bodies[0].inertia");
}

#[test]
fn an_inertia_beyond_what_the_bodys_shape_can_hold_is_refused_unless_lumped() {
    // The steel sphere: m R² = 0.5105 kg × (25 mm)² = 3.19e-4 kg·m².
    let moments = "inertia = [1.276e-4, 1.276e-4, 1.276e-4]";
    let issues = issues_with(
        "sphere_drop_small.toml",
        moments,
        "inertia = [1.276e-1, 1.276e-1, 1.276e-1]",
    );
    assert_refused(&issues, "bodies[0].inertia", "exceeds m R² = 3.19");
    assert_refused(
        &issues,
        "bodies[0].inertia",
        "bodies[0].lumped_inertia = true",
    );
    let issues = issues_with(
        "sphere_drop_small.toml",
        moments,
        "inertia = [2.5e-4, 2.5e-4, 3.1e-4]",
    );
    assert_no_issue_for(&issues, "bodies[0].inertia");
    let issues = issues_with(
        "sphere_drop_small.toml",
        moments,
        "lumped_inertia = true\ninertia = [1.276e-1, 1.276e-1, 1.276e-1]",
    );
    assert_no_issue_for(&issues, "bodies[0].inertia");
    // A leg of the lander is a 6 cm footpad carrying its strut (2e-3 kg·m²
    // > m r² = 1.8e-3): its joint 15 cm above the footpad bounds it instead.
    let issues = issues_with(
        "lander_legs.toml",
        "inertia = [2e-3, 2e-3, 1e-3]",
        "inertia = [1.2e-2, 1.2e-2, 1e-3]",
    );
    assert_refused(&issues, "bodies[1].inertia", "R = 1.5000e-1 m");
    let issues = issues_with(
        "lander_legs.toml",
        "inertia = [2e-3, 2e-3, 1e-3]",
        "inertia = [1.1e-2, 1.1e-2, 1e-3]",
    );
    assert_no_issue_for(&issues, "bodies[1].inertia");
}

#[test]
fn products_of_inertia_must_leave_a_rigid_bodys_tensor() {
    let moments = "inertia = [1.276e-4, 1.276e-4, 1.276e-4]   # kg·m²: 2/5 m r²";
    let with = |products: &str| {
        issues_with(
            "sphere_drop_small.toml",
            moments,
            &format!("{moments}\ninertia_products = {products}"),
        )
    };
    assert_refused(
        &with("[2e-4, 0.0, 0.0]"),
        "bodies[0].inertia_products",
        "not positive definite",
    );
    // Eigenvalues 0.22e-4, 1.276e-4 and 2.332e-4: 0.22 + 1.276 < 2.332.
    assert_refused(
        &with("[1.056e-4, 0.0, 0.0]"),
        "bodies[0].inertia_products",
        "triangle inequality",
    );
    assert!(with("[1e-5, 2e-5, -1e-5]").is_empty());
}

#[test]
fn symmetric_eigenvalues_match_a_known_tensor() {
    use cosim_scene::validate::mass_properties::symmetric_eigenvalues;
    // [[2, 1, 0], [1, 2, 0], [0, 0, 5]]: 1, 3, 5.
    let e = symmetric_eigenvalues([[2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 5.0]]);
    for (got, want) in e.iter().zip([1.0, 3.0, 5.0]) {
        assert!((got - want).abs() < 1e-12, "{e:?}");
    }
}

#[test]
fn a_density_below_any_solids_is_refused() {
    for (from, key) in [
        ("density = 2203.0", "materials[0].density"),
        ("density = 7800.0", "materials[1].density"),
    ] {
        let issues = issues_with("sphere_drop_small.toml", from, "density = 1e-300");
        assert_refused(&issues, key, "at least 0.1 kg/m³");
        let issues = issues_with("sphere_drop_small.toml", from, "density = 0.16");
        assert_no_issue_for(&issues, key);
    }
}

/// A 1 kg body on a spring to ground with `extra` lines in [multibody].
fn spring_scene(integrator: &str, substeps: u32, spring: &str) -> Vec<Issue> {
    let text = format!(
        "name = \"spring\"\nduration = 0.5\n\n[coupling]\ninterval = 1e-3\n\n\
         [multibody]\nintegrator = \"{integrator}\"\nsubsteps = {substeps}\n\n\
         [[bodies]]\nname = \"mass\"\nmass = 1.0\ninertia = [0.01, 0.01, 0.01]\n\
         position = [0.0, 0.0, -0.1]\n\n{spring}"
    );
    let parsed = parse_toml(Path::new("spring.toml"), &text).unwrap();
    validate(&parsed, Path::new("."))
}

fn spring(stiffness: f64, damping: f64) -> String {
    format!(
        "[[multibody.springs]]\nname = \"s\"\nbody_a = \"ground\"\nbody_b = \"mass\"\n\
         point_a = [0.0, 0.0, 0.0]\npoint_b = [0.0, 0.0, -0.1]\nstiffness = {stiffness:e}\n\
         damping = {damping:e}\n"
    )
}

#[test]
fn a_force_element_past_the_explicit_step_limit_is_refused() {
    // ω h = √(1.6e7) · 1e-3 = 4: past RK4's 2.785 and the Verlet scheme's 2.
    let stiff = spring(1.6e7, 0.0);
    for integrator in ["rk4", "explicit"] {
        let issues = spring_scene(integrator, 1, &stiff);
        assert_refused(&issues, "multibody.springs[0].stiffness", "λ h = 4.000");
        assert_refused(
            &issues,
            "multibody.springs[0].stiffness",
            &format!("{integrator} integrator's stability limit"),
        );
    }
    assert_refused(
        &spring_scene("rk4", 1, &stiff),
        "multibody.springs[0].stiffness",
        "multibody.substeps to at least 2",
    );
    assert!(spring_scene("rk4", 2, &stiff).is_empty());
    assert!(spring_scene("generalized_alpha", 1, &stiff).is_empty());
    // ω h = 2.7 is inside RK4's region, outside the Verlet scheme's.
    let k = 2.7e3f64.powi(2);
    assert!(spring_scene("rk4", 1, &spring(k, 0.0)).is_empty());
    assert_refused(
        &spring_scene("explicit", 1, &spring(k, 0.0)),
        "multibody.springs[0].stiffness",
        "λ h <= 2",
    );
    // A damper: c / m h = 3.
    assert_refused(
        &spring_scene("rk4", 1, &spring(0.0, 3e3)),
        "multibody.springs[0].damping",
        "c / m_eff",
    );
    // A bushing's rotational stiffness on J = 0.01 kg·m²: ω h = 4.
    let bushing = "[[multibody.bushings]]\nname = \"b\"\nbody_a = \"ground\"\nbody_b = \"mass\"\n\
                   point = [0.0, 0.0, -0.1]\nstiffness = [1.0, 1.0, 1.0]\n\
                   rotational_stiffness = [1.6e5, 1.0, 1.0]\n";
    let issues = spring_scene("rk4", 1, bushing);
    assert_refused(
        &issues,
        "multibody.bushings[0].rotational_stiffness[0]",
        "λ h = 4.000",
    );
    assert_eq!(issues.len(), 1, "{issues:?}");
}
