//! `coupling.interface_jacobian` on the multibody side: a body on a linear
//! spring–damper (in z) and a linear torsion spring (about x) that lives on
//! the other side of the interface. A stand-in for the DEM server returns,
//! as the DEM does, the wrench averaged over the linear path between the
//! interval's end poses, with the exact stiffness and damping as the
//! interface Jacobian; the multibody server integrates under it lagged
//! (plain serial) or linearised, with RK4 and with generalized-α. With the
//! midpoint linearisation the spring is reproduced exactly, so what is left
//! is the integrator's own error.

use std::path::Path;

use cosim_multibody_server::MultibodySolver;
use cosim_protocol::server::Solver;
use cosim_protocol::{BodyPose, BodyWrench};
use cosim_scene::load::parse_toml;
use nalgebra::{Quaternion, UnitQuaternion};

const MASS: f64 = 1.0;
const INERTIA: f64 = 0.01;
/// Spring [N/m], damper [N·s/m] (damping ratio 0.05 at 100 rad/s) and
/// torsion spring [N·m/rad] (100 rad/s).
const K: f64 = 1e4;
const C: f64 = 10.0;
const K_ROT: f64 = 100.0;
const Z0: f64 = 1e-3;
const THETA0: f64 = 1e-2;
/// Two periods of the 100 rad/s oscillations \[s\].
const DURATION: f64 = 0.125_663_706_143_591_73;

fn scene(integrator: &str, jacobian: bool) -> cosim_scene::Scene {
    let text = format!(
        "name = \"spring\"\nduration = {DURATION}\ngravity = [0.0, 0.0, 0.0]\n\n\
         [coupling]\ninterval = 1e-3\ninterface_jacobian = {jacobian}\n\n\
         [multibody]\nintegrator = \"{integrator}\"\nsubsteps = 4\n\n\
         [[bodies]]\nname = \"block\"\nmass = {MASS}\ninertia = [{INERTIA}, {INERTIA}, {INERTIA}]\n\
         position = [0.0, 0.0, {Z0}]\norientation = [{}, {}, 0.0, 0.0]\n",
        (THETA0 / 2.0).cos(),
        (THETA0 / 2.0).sin(),
    );
    parse_toml(Path::new("spring.toml"), &text).expect("the spring scene parses")
}

fn angle(p: &BodyPose) -> f64 {
    let [w, x, y, z] = p.orientation;
    UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
        .scaled_axis()
        .x
}

/// The stand-in DEM side: the mean spring wrench over the linear path from
/// `a` to `b`, and its Jacobian.
fn wrench(a: &BodyPose, b: &BodyPose) -> BodyWrench {
    let mean = |f: fn(&BodyPose) -> f64| 0.5 * (f(a) + f(b));
    let mut w = BodyWrench {
        force: [
            0.0,
            0.0,
            -K * mean(|p| p.position[2]) - C * mean(|p| p.velocity[2]),
        ],
        torque: [-K_ROT * mean(angle), 0.0, 0.0],
        ..Default::default()
    };
    w.stiffness[2][2] = -K;
    w.damping[2][2] = -C;
    w.stiffness[3][3] = -K_ROT;
    w
}

/// Largest error of z (÷ Z0) and of the angle (÷ THETA0) at the interval
/// ends against the closed forms, over two periods at interval `dt` \[s\].
fn error(integrator: &str, jacobian: bool, dt: f64) -> (f64, f64) {
    let mut solver = MultibodySolver::new(&scene(integrator, jacobian)).expect("model builds");
    let steps = (DURATION / dt).round() as u64;
    let (wn, zeta) = ((K / MASS).sqrt(), C / (2.0 * (K * MASS).sqrt()));
    let wd = wn * (1.0 - zeta * zeta).sqrt();
    let wr = (K_ROT / INERTIA).sqrt();
    let mut start = vec![BodyPose {
        position: [0.0, 0.0, Z0],
        orientation: [(THETA0 / 2.0).cos(), (THETA0 / 2.0).sin(), 0.0, 0.0],
        ..Default::default()
    }];
    // Step 0 gets the wrench at the initial state (in a run it gets none:
    // a body starts out of contact), so only the coupling's error is seen.
    let mut input = vec![wrench(&start[0], &start[0])];
    let (mut ez, mut eth) = (0.0f64, 0.0f64);
    for step in 0..steps {
        let mut out = Vec::new();
        solver
            .advance(step, step as f64 * dt, dt, &input, &mut out)
            .expect("interval integrates");
        let t = (step + 1) as f64 * dt;
        let z = Z0 * (-zeta * wn * t).exp() * ((wd * t).cos() + zeta * wn / wd * (wd * t).sin());
        ez = ez.max((out[0].position[2] - z).abs() / Z0);
        eth = eth.max((angle(&out[0]) - THETA0 * (wr * t).cos()).abs() / THETA0);
        input = vec![wrench(&start[0], &out[0])];
        start = out;
    }
    (ez, eth)
}

#[test]
fn the_linearised_wrench_follows_the_spring_where_the_lagged_one_cannot() {
    for integrator in ["rk4", "generalized_alpha"] {
        let dt = 2e-3;
        let lagged = error(integrator, false, dt);
        let linear = error(integrator, true, dt);
        let finer = error(integrator, true, dt / 2.0);
        eprintln!(
            "{integrator}: errors (z, angle): lagged ({:.3e}, {:.3e}), Jacobian ({:.3e}, {:.3e}), \
             Jacobian at dt/2 ({:.3e}, {:.3e})",
            lagged.0, lagged.1, linear.0, linear.1, finer.0, finer.1
        );
        for (what, l, j, f) in [
            ("z", lagged.0, linear.0, finer.0),
            ("angle", lagged.1, linear.1, finer.1),
        ] {
            assert!(l > 0.2, "{integrator}, {what}: lagged error {l}");
            assert!(
                j < l / 50.0,
                "{integrator}, {what}: Jacobian {j} vs lagged {l}"
            );
            assert!(
                j / f > 3.5,
                "{integrator}, {what}: error {j} at dt, {f} at dt/2: not second order"
            );
        }
    }
}
