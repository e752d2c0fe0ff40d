//! Issue 23, item 10: a heavy top's spin was reported changed from −4.615 to
//! −0.071 rad/s by the initial-velocity projection. A spherical joint at
//! the top's tip constrains only the tip's linear velocity: any angular
//! velocity is admitted, so a consistent spin (with tilt and precession)
//! must reach the first step unchanged and not be reported as projected;
//! an inconsistent tip velocity is projected away without touching the
//! spin about the top's axis.

use std::path::Path;

use cosim_multibody_server::{audit_model, build_system};
use cosim_scene::load::parse_toml;
use nalgebra::{UnitQuaternion, Vector3};

/// Tilt of the top's axis from the vertical \[rad\].
const TILT: f64 = 0.5;
/// Spin about the top's own axis \[rad/s\] (the issue's figure).
const SPIN: f64 = -4.615;
/// Precession about the vertical \[rad/s\].
const PRECESSION: f64 = 1.0;
/// Tip to centre of mass along the axis \[m\].
const ARM: f64 = 0.05;

/// The top's axis at t = 0, world frame.
fn axis() -> Vector3<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), TILT) * Vector3::z()
}

/// A symmetric top (body z its axis) tilted about x, on a spherical joint to
/// ground at its tip, its reference point at the tip (`tip_velocity` is
/// the reference point's velocity) or at its centre of mass.
fn top_scene(reference_at_tip: bool, velocity: Vector3<f64>) -> String {
    let q = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), TILT);
    let w = axis() * SPIN + Vector3::z() * PRECESSION;
    let com = axis() * ARM;
    let (position, com_offset) = if reference_at_tip {
        (Vector3::zeros(), Vector3::new(0.0, 0.0, ARM))
    } else {
        (com, Vector3::zeros())
    };
    let v3 = |v: Vector3<f64>| format!("[{:e}, {:e}, {:e}]", v.x, v.y, v.z);
    format!(
        "name = \"heavy_top\"\nduration = 0.01\n\n[coupling]\ninterval = 1e-3\n\n\
         [multibody]\nintegrator = \"rk4\"\nsubsteps = 4\n\n\
         [[bodies]]\nname = \"top\"\nmass = 1.0\ninertia = [0.002, 0.002, 0.004]\n\
         position = {}\ncom_offset = {}\norientation = [{:e}, {:e}, {:e}, {:e}]\n\
         velocity = {}\nangular_velocity = {}\n\n\
         [[multibody.joints]]\nkind = \"spherical\"\nbody_a = \"ground\"\nbody_b = \"top\"\n\
         point = [0.0, 0.0, 0.0]\n",
        v3(position),
        v3(com_offset),
        q.w,
        q.i,
        q.j,
        q.k,
        v3(velocity),
        v3(w),
    )
}

fn scene(text: &str) -> cosim_scene::Scene {
    let scene = parse_toml(Path::new("heavy_top.toml"), text).expect("the top's scene parses");
    let issues = cosim_scene::validate(&scene, Path::new("."));
    assert!(issues.is_empty(), "{issues:?}");
    scene
}

/// The angular velocity the model starts with \[rad/s\].
fn start_angular_velocity(scene: &cosim_scene::Scene) -> Vector3<f64> {
    let (system, ids) = build_system(scene).expect("the top builds");
    system.body_state(ids[0]).angular_velocity
}

#[test]
fn a_heavy_tops_consistent_spin_on_a_spherical_joint_is_not_projected() {
    let w = axis() * SPIN + Vector3::z() * PRECESSION;
    // Reference point at the tip: the tip is at rest.
    let at_tip = scene(&top_scene(true, Vector3::zeros()));
    // Reference point at the centre of mass: it moves as ω × (com − tip).
    let at_com = scene(&top_scene(false, w.cross(&(axis() * ARM))));
    for (what, s) in [
        ("reference at the tip", at_tip),
        ("reference at the COM", at_com),
    ] {
        let audit = audit_model(&s).expect("audit");
        assert!(audit.projected.is_empty(), "{what}: {:?}", audit.projected);
        let started = start_angular_velocity(&s);
        assert!(
            (started - w).norm() < 1e-12 * w.norm(),
            "{what}: the model starts with ω = {started:?}, given {w:?}"
        );
        assert!((started.dot(&axis()) - (SPIN + PRECESSION * TILT.cos())).abs() < 1e-12);
    }
}

#[test]
fn a_heavy_tops_inconsistent_velocity_is_projected_keeping_its_spin() {
    // The tip given a velocity, or the centre of mass given none (it must
    // move with the precession): both are projected, the spin about the
    // axis stays.
    let w = axis() * SPIN + Vector3::z() * PRECESSION;
    for (what, text) in [
        ("tip moving", top_scene(true, Vector3::new(0.1, 0.0, 0.0))),
        ("COM at rest", top_scene(false, Vector3::zeros())),
    ] {
        let s = scene(&text);
        let audit = audit_model(&s).expect("audit");
        assert_eq!(audit.projected.len(), 1, "{what}: {audit:?}");
        let (system, ids) = build_system(&s).expect("the top builds");
        let state = system.body_state(ids[0]);
        let com = axis() * ARM;
        let reference = if what == "tip moving" {
            Vector3::zeros()
        } else {
            com
        };
        let tip = state.velocity + state.angular_velocity.cross(&(-reference));
        assert!(tip.norm() < 1e-9, "{what}: the tip moves at {tip:?}");
        assert!(
            (state.angular_velocity.dot(&axis()) - w.dot(&axis())).abs() < 1e-9 * w.norm(),
            "{what}: the spin about the axis changed from {} to {} rad/s",
            w.dot(&axis()),
            state.angular_velocity.dot(&axis())
        );
    }
}
