//! `cosim validate` refuses what `cosim run` would fail on, and `cosim run`
//! refuses the same scenes before it spawns anything or writes output: each
//! malformed mesh, a bed the container or the machine cannot hold, a
//! fixed-size array of the wrong length, a step too small to finish, masses
//! and inertias below their floors, a gravity the bed cannot settle under
//! or a settling threshold it cannot reach there, and names that break CSV headers. Both exit 2 and name the key.
//! `validate` takes `run`'s `--set` and `--preset`. Every shipped scene
//! still validates.

mod common;

use std::path::{Path, PathBuf};

use common::*;

/// A folder of its own for one case's scene and mesh files.
fn case_dir(tag: &str) -> PathBuf {
    let d = out_dir(&format!("validate-{tag}"));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The small scene with each `(from, to)` replacement made (each `from`
/// must occur), written into `dir`.
fn scene_with(dir: &Path, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(repo().join("configs/sphere_drop_small.toml")).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "no {from:?} in the small scene");
        text = text.replacen(from, to, 1);
    }
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Asserts `cosim validate` and `cosim run` both refuse `scene` with exit
/// code 2 and an error holding every one of `words`, and that the run wrote
/// no output folder.
fn assert_both_refuse(tag: &str, scene: &Path, words: &[&str]) {
    let scene = scene.to_str().unwrap();
    let out = cosim(&["validate", scene]).output().unwrap();
    let what = describe(&format!("{tag}: cosim validate"), &out);
    assert_eq!(out.status.code(), Some(2), "{what}");
    let err = String::from_utf8_lossy(&out.stderr);
    for w in words {
        assert!(err.contains(w), "{what}\n(no {w:?})");
    }
    let dir = out_dir(&format!("refused-{tag}"));
    let out = cosim(&["run", scene, "-o", dir.to_str().unwrap()])
        .output()
        .unwrap();
    let what = describe(&format!("{tag}: cosim run"), &out);
    assert_eq!(out.status.code(), Some(2), "{what}");
    let err = String::from_utf8_lossy(&out.stderr);
    for w in words {
        assert!(err.contains(w), "{what}\n(no {w:?})");
    }
    assert!(
        !dir.exists(),
        "{tag}: a refused run wrote {}",
        dir.display()
    );
}

/// Binary STL bytes of `triangles` (vertices in file units).
fn binary_stl(triangles: &[[[f32; 3]; 3]]) -> Vec<u8> {
    let mut b = vec![0u8; 80];
    b.extend((triangles.len() as u32).to_le_bytes());
    for t in triangles {
        b.extend([0u8; 12]);
        for v in t {
            for x in v {
                b.extend(x.to_le_bytes());
            }
        }
        b.extend([0u8; 2]);
    }
    b
}

/// A tetrahedron with 1-unit legs, faces wound outwards.
fn tetrahedron() -> Vec<[[f32; 3]; 3]> {
    let p = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
        .iter()
        .map(|f| f.map(|i| p[i]))
        .collect()
}

const SPHERE_SHAPE: &str = "shape = { kind = \"sphere\", radius = 0.025 }";

/// The small scene with the sphere's shape replaced by the mesh at `path`.
fn mesh_scene(dir: &Path, path: &str) -> PathBuf {
    scene_with(
        dir,
        &[(
            SPHERE_SHAPE,
            &format!("shape = {{ kind = \"mesh\", path = \"{path}\", scale = 0.03 }}"),
        )],
    )
}

#[test]
fn a_sound_mesh_validates_with_the_memory_estimate_printed() {
    let dir = case_dir("mesh-ok");
    std::fs::write(dir.join("tetra.stl"), binary_stl(&tetrahedron())).unwrap();
    let out = run_ok(&["validate", mesh_scene(&dir, "tetra.stl").to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains(": valid ("), "{text}");
    assert!(
        text.contains("memory: an estimated") && text.contains("for 600 particles"),
        "{text}"
    );
}

#[test]
fn every_malformed_mesh_is_refused_by_validate_and_run_naming_key_and_file() {
    let dir = case_dir("mesh-bad");
    let sound = binary_stl(&tetrahedron());
    let mut nan = tetrahedron();
    nan[2][1][0] = f32::NAN;
    let cases: [(&str, Vec<u8>, &str); 7] = [
        ("truncated.stl", sound[..100].to_vec(), "truncated"),
        ("nan.stl", binary_stl(&nan), "non-finite vertex"),
        ("empty.stl", Vec::new(), "truncated"),
        ("no_triangles.stl", binary_stl(&[]), "no triangles"),
        ("text.stl", b"hello, not a mesh\n".to_vec(), "truncated"),
        (
            "ascii_garbage.stl",
            b"solid x\nfacet normal 0 0 1\n  outer loop\n    vertex 0 0 zero\n".to_vec(),
            "malformed ASCII STL",
        ),
        (
            "degenerate.stl",
            binary_stl(&[[[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]]),
            "no non-degenerate triangle",
        ),
    ];
    for (name, bytes, why) in cases {
        let case = dir.join(name.trim_end_matches(".stl"));
        std::fs::create_dir_all(&case).unwrap();
        std::fs::write(case.join(name), bytes).unwrap();
        let scene = mesh_scene(&case, name);
        assert_both_refuse(name, &scene, &["bodies[0].shape.path", name, why]);
    }
    let scene = mesh_scene(&dir, "/proc/self/status");
    assert_both_refuse(
        "proc",
        &scene,
        &["bodies[0].shape.path", "/proc/self/status"],
    );
}

#[test]
fn a_crease_angle_outside_its_range_is_refused_by_key() {
    let dir = case_dir("crease");
    std::fs::write(dir.join("tetra.stl"), binary_stl(&tetrahedron())).unwrap();
    let scene = scene_with(
        &dir,
        &[(
            SPHERE_SHAPE,
            "shape = { kind = \"mesh\", path = \"tetra.stl\", scale = 0.03, crease_angle = 1.6 }",
        )],
    );
    assert_both_refuse(
        "crease",
        &scene,
        &["bodies[0].shape.crease_angle", "[0, π/2) rad", "1.6"],
    );
}

#[test]
fn a_bed_beyond_the_container_is_refused_with_the_count_that_fits() {
    let dir = case_dir("count");
    let scene = scene_with(&dir, &[("count = 600", "count = 100000000")]);
    assert_both_refuse("count", &scene, &["bed.count", "at most 3666"]);
}

#[test]
fn a_bed_beyond_the_machines_memory_is_refused_with_the_estimate() {
    // 1e8 spheres fit in a 20 m × 20 m × 10 m box but not in any machine
    // this runs on (about 400 GB by the estimate); the sphere drops beside
    // the bed.
    let dir = case_dir("memory");
    let scene = scene_with(
        &dir,
        &[
            (
                "container_min = [-0.05, -0.05, 0.0]",
                "container_min = [-10.0, -10.0, 0.0]",
            ),
            (
                "container_max = [0.05, 0.05, 0.3]",
                "container_max = [10.0, 10.0, 10.0]",
            ),
            ("count = 600", "count = 100000000"),
            (
                "position = [0.0, 0.0, 0.13]",
                "position = [15.0, 0.0, 0.13]",
            ),
        ],
    );
    assert_both_refuse(
        "memory",
        &scene,
        &["bed.count", "need an estimated", "available (MemAvailable"],
    );
}

#[test]
fn a_gravity_of_four_elements_is_refused() {
    let dir = case_dir("gravity");
    let scene = scene_with(
        &dir,
        &[(
            "gravity = [0.0, 0.0, -9.81]",
            "gravity = [0.0, 0.0, -9.81, 0.0]",
        )],
    );
    assert_both_refuse("gravity", &scene, &["gravity", "too many elements"]);
}

#[test]
fn physical_values_the_solvers_cannot_integrate_are_refused_with_the_limit() {
    let dir = case_dir("dt");
    let scene = scene_with(&dir, &[("dt = 2e-5", "dt = 1e-300")]);
    assert_both_refuse("dt", &scene, &["dem.dt", "at least duration / 1e9"]);
    let dir = case_dir("mass");
    let scene = scene_with(&dir, &[("mass = 0.5105", "mass = 1e-300")]);
    assert_both_refuse("mass", &scene, &["bodies[0].mass", "at least 1e-9 kg"]);
    let dir = case_dir("inertia");
    let text = std::fs::read_to_string(repo().join("configs/pendulum.toml"))
        .unwrap()
        .replace(
            "inertia = [1e-4, 1e-4, 1e-4]",
            "inertia = [1e-11, 1e-11, 1e-11]",
        );
    let scene = dir.join("pendulum.toml");
    std::fs::write(&scene, text).unwrap();
    assert_both_refuse("inertia", &scene, &["bodies[0].inertia", "below 1e-8 m L²"]);
}

#[test]
fn a_gravity_the_bed_cannot_settle_under_is_refused_with_the_limit() {
    // Before: |g| = 1000 m/s² validated, then bed settling stopped at step
    // 620 with "overlap 0.504 × radius exceeds 0.5" (particles falling from
    // the insertion slab meet the bed at some 9 m/s).
    // The bed alone (a body without a contact shape): only its settling
    // limits the gravity.
    let shapeless = (SPHERE_SHAPE, "");
    let dir = case_dir("gravity-1000");
    let scene = scene_with(
        &dir,
        &[
            (
                "gravity = [0.0, 0.0, -9.81]",
                "gravity = [0.0, 0.0, -1000.0]",
            ),
            shapeless,
        ],
    );
    assert_both_refuse(
        "gravity-1000",
        &scene,
        &[
            "gravity = [0.0, 0.0, -1000.0]",
            "bed settling",
            "exceeds the settling overlap limit 0.5",
        ],
    );
    // At 700 m/s² the estimate is 0.47 × r, and settling meets no overlap
    // stop; with the settling threshold the refusal below suggests (measured:
    // it settles) the scene validates.
    let dir = case_dir("gravity-700");
    let scene = scene_with(
        &dir,
        &[
            (
                "gravity = [0.0, 0.0, -9.81]",
                "gravity = [0.0, 0.0, -700.0]",
            ),
            (
                "settle_ke_per_particle = 1e-9",
                "settle_ke_per_particle = 2e-7",
            ),
            shapeless,
        ],
    );
    run_ok(&["validate", scene.to_str().unwrap()]);
}

#[test]
fn a_settling_threshold_the_bed_cannot_reach_under_its_gravity_is_refused() {
    // Before: |g| = 700 m/s² with the small scene's 1e-9 J validated, then
    // bed preparation ended with "not settled after 400000 steps", the bed
    // keeping 4.4e-9 to 7e-8 J per particle.
    let dir = case_dir("settle-ke-700");
    let scene = scene_with(
        &dir,
        &[
            (
                "gravity = [0.0, 0.0, -9.81]",
                "gravity = [0.0, 0.0, -700.0]",
            ),
            (SPHERE_SHAPE, ""),
        ],
    );
    assert_both_refuse(
        "settle-ke-700",
        &scene,
        &[
            "bed.settle_ke_per_particle = 1e-9 J",
            "|g| = 700 m/s²",
            "about 4.0e-9 J",
            "not settled",
            "to 2.0e-7 J or more",
        ],
    );
}

#[test]
fn validate_takes_the_overrides_run_takes() {
    let scene = repo().join("configs/sphere_drop_small.toml");
    let scene = scene.to_str().unwrap();
    // 0.01 s of 1e-4 s steps: the override reaches what is checked.
    let out = run_ok(&["validate", scene, "--set", "duration=0.01"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("valid (1 bodies, 100 coupling steps"),
        "{text}"
    );
    let out = cosim(&["validate", scene, "--preset", "fast"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("no preset \"fast\""), "{err}");
    for (set, words) in [
        (
            "gravity=[0,0,-1000]",
            &["gravity = [0.0, 0.0, -1000.0]", "settling overlap limit"][..],
        ),
        (
            "materials[0].poisson=-0.99",
            &["materials[0].poisson", "in [0, 0.4999]"][..],
        ),
        ("dem.dt=1e-300", &["dem.dt", "at least duration / 1e9"][..]),
        ("no_such_key=1", &["no_such_key"][..]),
        ("gravity", &["--set"][..]),
    ] {
        let out = cosim(&["validate", scene, "--set", set]).output().unwrap();
        let what = describe(&format!("validate --set {set}"), &out);
        assert_eq!(out.status.code(), Some(2), "{what}");
        let err = String::from_utf8_lossy(&out.stderr);
        for w in words {
            assert!(err.contains(w), "{what}\n(no {w:?})");
        }
    }
}

#[test]
fn a_body_name_that_breaks_the_csv_header_is_refused() {
    for (tag, name) in [("comma", "a,b"), ("quote", "a\\\"b"), ("newline", "a\\nb")] {
        let dir = case_dir(tag);
        let scene = scene_with(
            &dir,
            &[("name = \"sphere\"", &format!("name = \"{name}\""))],
        );
        assert_both_refuse(tag, &scene, &["bodies[0].name", "letters, digits"]);
    }
}

#[test]
fn every_shipped_scene_validates() {
    let mut n = 0;
    for entry in std::fs::read_dir(repo().join("configs")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let out = run_ok(&["validate", path.to_str().unwrap()]);
            assert!(String::from_utf8_lossy(&out.stdout).contains(": valid ("));
            n += 1;
        }
    }
    assert!(n >= 6, "only {n} scenes");
}

/// The pendulum with `edit` applied to its text, written into a folder of
/// its own.
fn pendulum_with(tag: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("configs/pendulum.toml")).unwrap();
    let path = case_dir(tag).join("pendulum.toml");
    std::fs::write(&path, edit(text)).unwrap();
    path
}

/// A second hinge on the pendulum's axis, 0.5 m along it: a door on two
/// hinges, 5 of its 10 constraint equations redundant.
fn second_hinge(text: String) -> String {
    format!(
        "{text}\n[[multibody.joints]]\nkind = \"revolute\"\nbody_a = \"ground\"\nbody_b = \"bob\"\n\
         point = [0.0, 0.5, 0.0]\naxis = [0.0, 1.0, 0.0]\n"
    )
}

#[test]
fn joints_that_over_constrain_a_body_are_refused_unless_the_scene_allows_them() {
    let scene = pendulum_with("hinges", second_hinge);
    assert_both_refuse(
        "hinges",
        &scene,
        &[
            "multibody.joints",
            "5 of the 10 constraint equations are redundant",
        ],
    );
    let scene = pendulum_with("hinges-allowed", |t| {
        second_hinge(t.replace(
            "substeps = 4",
            "substeps = 4\nallow_redundant_constraints = true",
        ))
    });
    let out = run_ok(&["validate", scene.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("5 of the 10 constraint equations are redundant")
            && text.contains(": valid ("),
        "{text}"
    );
}

#[test]
fn an_initial_velocity_the_joints_do_not_admit_is_reported_in_validate_log_and_summary() {
    // The bob may not move along the hinge axis: the run starts it at rest.
    let scene = pendulum_with("projected", |t| {
        t.replace(
            "position = [1.0, 0.0, 0.0]",
            "position = [1.0, 0.0, 0.0]\nvelocity = [0.0, 1.0, 0.0]",
        )
    });
    let out = run_ok(&["validate", scene.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("bodies[0] (bob): the joints and drivers do not admit its initial velocity [0.0, 1.0, 0.0]"),
        "{text}"
    );
    let dir = out_dir("projected-run");
    run_ok(&[
        "run",
        scene.to_str().unwrap(),
        "-o",
        dir.to_str().unwrap(),
        "--set",
        "duration=0.01",
    ]);
    let s = summary(&dir);
    let p = &s["initial_velocity_projected"][0];
    assert_eq!(p["body"], "bob", "{s}");
    assert_eq!(p["velocity_given"][1], 1.0, "{s}");
    assert!(p["velocity_used"][1].as_f64().unwrap().abs() < 1e-9, "{s}");
    let log = std::fs::read_to_string(dir.join("run.log")).unwrap();
    assert!(log.contains("do not admit its initial velocity"), "{log}");
}

#[test]
fn degenerate_but_finite_materials_and_sizes_are_refused_naming_the_key_and_bound() {
    // Each loaded before and then: a particle density of 1e-300 gave "dem.dt
    // ... suggested dt = 0e0 s"; a steel density of 1e-300 ran (it only
    // lowered the body's mass floor); a sphere of radius 1e-300 m ran to
    // "completed", falling through the bed and its floor to z = -0.26 m; a
    // particle shear modulus of 1e-300 Pa stopped bed settling at step 1
    // ("non-finite force"), of 1e3 Pa at step 70 (overlap 0.567); a steel
    // shear modulus of 1e-300 Pa stopped the run at step 165 (overlap 0.526).
    // The tiny sphere's inertia now exceeds m R² of its radius (refused in
    // the scene's checks, before the preflight's impact overlap); the soft
    // soils are refused by the bed's settling check, which runs first.
    let cases: [(&str, &str, &str, &[&str]); 6] = [
        (
            "soil-density",
            "density = 2203.0",
            "density = 1e-300",
            &["materials[0].density", "at least 0.1 kg/m³"],
        ),
        (
            "steel-density",
            "density = 7800.0",
            "density = 1e-300",
            &["materials[1].density", "at least 0.1 kg/m³"],
        ),
        (
            "sphere-radius",
            SPHERE_SHAPE,
            "shape = { kind = \"sphere\", radius = 1e-300 }",
            &[
                "bodies[0].inertia",
                "R = 1.0000e-300 m",
                "the farthest point of bodies[0].shape",
            ],
        ),
        (
            "soil-modulus",
            "shear_modulus = 1.538e6",
            "shear_modulus = 1e-300",
            &[
                "materials[0].shear_modulus",
                "\"soil\"",
                "exceeds the settling overlap limit 0.5",
            ],
        ),
        (
            "soft-soil",
            "shear_modulus = 1.538e6",
            "shear_modulus = 1e3",
            &[
                "materials[0].shear_modulus",
                "\"soil\"",
                "exceeds the settling overlap limit 0.5",
            ],
        ),
        (
            "steel-modulus",
            "shear_modulus = 79e9",
            "shear_modulus = 1e-300",
            &[
                "bodies[0]",
                "\"steel\"",
                "exceeds dem.overlap_limit_fraction",
            ],
        ),
    ];
    for (tag, from, to, words) in cases {
        let scene = scene_with(&case_dir(tag), &[(from, to)]);
        assert_both_refuse(tag, &scene, words);
    }
}

/// One 1 kg body hanging from ground on a spring, multibody only.
fn hanging_mass(integrator: &str, substeps: u32, stiffness: f64) -> String {
    format!(
        "name = \"stiff_spring\"\nduration = 0.5\n\n[coupling]\ninterval = 1e-3\n\n\
         [multibody]\nintegrator = \"{integrator}\"\nsubsteps = {substeps}\n\n\
         [[bodies]]\nname = \"mass\"\nmass = 1.0\ninertia = [0.01, 0.01, 0.01]\n\
         position = [0.0, 0.0, -0.1]\n\n\
         [[multibody.springs]]\nname = \"stiff\"\nbody_a = \"ground\"\nbody_b = \"mass\"\n\
         point_a = [0.0, 0.0, 0.0]\npoint_b = [0.0, 0.0, -0.1]\nstiffness = {stiffness:e}\n"
    )
}

#[test]
fn a_spring_too_stiff_for_the_explicit_step_is_refused_with_the_substeps_needed() {
    // ω = √(1.6e7 / 1) = 4000 rad/s, ω h = 4 at h = 1e-3 s: without the
    // check `cosim run` stopped at step 182 with "non-finite state of body
    // 'mass' at t = 0.183 s", the mass at z = -7e156 m the step before.
    let dir = case_dir("stiff-spring");
    let scene = dir.join("rk4.toml");
    std::fs::write(&scene, hanging_mass("rk4", 1, 1.6e7)).unwrap();
    assert_both_refuse(
        "stiff-spring",
        &scene,
        &[
            "multibody.springs[0].stiffness",
            "λ h = 4.000",
            "rk4 integrator's stability limit λ h <= 2.785",
            "multibody.substeps to at least 2",
        ],
    );
    for (name, text) in [
        ("substeps.toml", hanging_mass("rk4", 2, 1.6e7)),
        ("alpha.toml", hanging_mass("generalized_alpha", 1, 1.6e7)),
    ] {
        let scene = dir.join(name);
        std::fs::write(&scene, text).unwrap();
        let out = run_ok(&["validate", scene.to_str().unwrap()]);
        assert!(String::from_utf8_lossy(&out.stdout).contains(": valid ("));
    }
}

#[test]
fn a_mesh_bodys_mass_is_checked_against_the_meshs_size() {
    // The 0.5105 kg steel sphere's mass on a tetrahedron of 3 cm legs is a
    // mean density of 4.5e3 kg/m³ over its bounding sphere: sound. The mesh
    // read in millimetres (scale 30) or scaled twice (3e-5) is not.
    let dir = case_dir("mesh-units");
    std::fs::write(dir.join("tetra.stl"), binary_stl(&tetrahedron())).unwrap();
    for (tag, scale, words) in [
        ("mm", "30.0", "below 1e-6 of its material's 7800 kg/m³"),
        ("twice", "3e-5", "above the 1e5 kg/m³ no body reaches"),
    ] {
        let case = dir.join(tag);
        std::fs::create_dir_all(&case).unwrap();
        std::fs::copy(dir.join("tetra.stl"), case.join("tetra.stl")).unwrap();
        let scene = scene_with(
            &case,
            &[(
                SPHERE_SHAPE,
                &format!("shape = {{ kind = \"mesh\", path = \"tetra.stl\", scale = {scale} }}"),
            )],
        );
        assert_both_refuse(tag, &scene, &["bodies[0].mass", words, "scale = 1e-3"]);
    }
}
