//! Force elements, joint limits, drivers and reaction wrenches.

mod common;
use common::*;
use cosim_multibody::*;
use nalgebra::{Matrix3, Vector3};

const G: f64 = 9.81;

#[test]
fn hanging_pendulum_joint_reaction_carries_the_weight() {
    let mut b = SystemBuilder::new(Vector3::new(0.0, -G, 0.0));
    let bob = b.add_body(body(
        "bob",
        2.0,
        Matrix3::identity() * 1e-3,
        Vector3::new(0.0, -1.0, 0.0),
    ));
    b.add_joint(ground_joint(
        "pivot",
        JointKind::Revolute,
        bob,
        Vector3::zeros(),
    ));
    let mut s = b.build().unwrap();
    s.advance(0.1, 10, Integrator::Rk4).unwrap();
    let r = s.joint_reactions()[0];
    assert_eq!(r.body, Some(bob));
    assert!(
        (r.force - Vector3::new(0.0, 2.0 * G, 0.0)).norm() < 1e-9,
        "{r:?}"
    );
    assert!(r.torque.norm() < 1e-9);
}

#[test]
fn driven_revolute_torque_matches_inverse_dynamics_and_driver_work_closes_energy() {
    let (m, l, ic) = (1.5, 0.8, 0.01);
    let ip = ic + m * l * l;
    let (amp, om) = (1.0, 3.0);
    let mut b = SystemBuilder::new(Vector3::new(0.0, -G, 0.0));
    // marker x axes: ground x = world −y (hanging direction), so θ = 0 hangs down
    let bob = b.add_body(body(
        "arm",
        m,
        Matrix3::identity() * ic,
        Vector3::new(0.0, -l, 0.0),
    ));
    let j = b.add_joint(JointDef {
        name: "pivot".into(),
        kind: JointKind::Revolute,
        body_i: None,
        body_j: Some(bob),
        frame: JointFrame::World {
            origin: Vector3::zeros(),
            orientation: rot_z(-std::f64::consts::FRAC_PI_2),
        },
        limit: None,
    });
    b.add_driver(Driver::JointCoordinate {
        name: "motor".into(),
        joint: j,
        coordinate: JointCoordinate::Angle,
        motion: TimeFunction::Harmonic {
            amplitude: amp,
            omega: om,
            phase: 0.0,
            offset: 0.0,
        },
    });
    let mut s = b.build().unwrap();
    assert_eq!(s.dof(), 0);
    for _ in 0..50 {
        let rep = s.advance(0.02, 20, Integrator::Rk4).unwrap();
        let t = s.time();
        let th = amp * (om * t).sin();
        let thdd = -amp * om * om * (om * t).sin();
        let tau = ip * thdd + m * G * l * th.sin();
        let r = s.driver_reactions()[0];
        assert!(
            (r.torque.z - tau).abs() < 1e-6,
            "t {t}: driver torque {} vs {tau}",
            r.torque.z
        );
        assert!(rep.energy.balance_error.abs() < 1e-4, "{:?}", rep.energy);
    }
    assert!(s.energy().work_drivers.abs() > 1e-3);
}

#[test]
fn prescribed_body_motion_reports_the_force_needed() {
    let m = 12.05;
    let mut b = SystemBuilder::new(Vector3::new(0.0, 0.0, -G));
    let shell = b.add_body(body(
        "shell",
        m,
        Matrix3::identity(),
        Vector3::new(0.0, 0.0, 1.0),
    ));
    b.add_driver(Driver::BodyMotion {
        name: "descent".into(),
        body: shell,
        position: [
            TimeFunction::Constant(0.0),
            TimeFunction::Constant(0.0),
            TimeFunction::linear(1.0, -2.0),
        ],
        lock_orientation: true,
    });
    let mut s = b.build().unwrap();
    assert_eq!(s.dof(), 0);
    let f_dem = Vector3::new(3.0, 0.0, 500.0);
    s.set_external_wrench(shell, f_dem, Vector3::new(0.0, 0.0, 0.0))
        .unwrap();
    let rep = s.advance(0.1, 100, Integrator::VelocityVerlet).unwrap();
    let st = s.body_state(shell);
    assert!((st.position.z - 0.8).abs() < 1e-10 && (st.velocity.z + 2.0).abs() < 1e-10);
    let r = s.driver_reactions()[0];
    let expect = -(Vector3::new(0.0, 0.0, -G * m) + f_dem);
    assert!((r.force - expect).norm() < 1e-8, "{r:?}");
    assert!(rep.energy.balance_error.abs() < 1e-8, "{:?}", rep.energy);
}

#[test]
fn rotational_spring_and_bushing_oscillate_at_their_natural_frequencies() {
    let (m, izz, kt) = (2.0f64, 0.5f64, 8.0f64);
    // torsion spring on a revolute joint: θ(t) = θ0 cos(√(K/I) t)
    let disc = |name| {
        body(
            name,
            m,
            Matrix3::from_diagonal(&Vector3::new(0.3, 0.3, izz)),
            Vector3::zeros(),
        )
    };
    let mut b = SystemBuilder::new(Vector3::zeros());
    let mut d = disc("rotor");
    d.angular_velocity = Vector3::new(0.0, 0.0, 0.0);
    let rotor = b.add_body(d);
    b.add_joint(ground_joint(
        "axle",
        JointKind::Revolute,
        rotor,
        Vector3::zeros(),
    ));
    b.add_force(ForceElement::RotationalSpringDamper {
        name: "torsion".into(),
        body_i: None,
        body_j: Some(rotor),
        axis: Vector3::z(),
        stiffness: kt,
        damping: 0.0,
        free_angle: -0.2,
    });
    let mut s = b.build().unwrap();
    let w = (kt / izz).sqrt();
    for _ in 0..100 {
        s.advance(0.02, 10, Integrator::Rk4).unwrap();
        let st = s.body_state(rotor);
        let th = st.orientation.scaled_axis().z;
        let exact = -0.2 + 0.2 * (w * s.time()).cos();
        assert!((th - exact).abs() < 1e-8, "t {}: {th} vs {exact}", s.time());
    }
    // bushing to ground: x(t) = x0 cos(√(k/m) t), rotation about z at √(k_r/I_zz)
    let (kx, kr) = (50.0f64, 4.0f64);
    let mut b = SystemBuilder::new(Vector3::zeros());
    let mut d = disc("mount");
    d.velocity = Vector3::new(0.1, 0.0, 0.0);
    d.angular_velocity = Vector3::new(0.0, 0.0, 0.05);
    let mount = b.add_body(d);
    b.add_force(ForceElement::Bushing {
        name: "bush".into(),
        body_i: None,
        body_j: Some(mount),
        point: Vector3::zeros(),
        orientation: nalgebra::UnitQuaternion::identity(),
        stiffness: Vector3::new(kx, kx, kx),
        damping: Vector3::zeros(),
        rot_stiffness: Vector3::new(kr, kr, kr),
        rot_damping: Vector3::zeros(),
    });
    let mut s = b.build().unwrap();
    let (wx, wr) = ((kx / m).sqrt(), (kr / izz).sqrt());
    for _ in 0..100 {
        let rep = s.advance(0.02, 10, Integrator::Rk4).unwrap();
        let st = s.body_state(mount);
        let t = s.time();
        assert!((st.position.x - 0.1 / wx * (wx * t).sin()).abs() < 1e-8);
        assert!((st.orientation.scaled_axis().z - 0.05 / wr * (wr * t).sin()).abs() < 1e-8);
        assert!(rep.energy.balance_error.abs() < 1e-9);
    }
}

#[test]
fn prismatic_limit_stops_a_falling_slider_at_the_static_penetration() {
    let (m, k, c) = (1.0, 1e5, 200.0);
    let mut b = SystemBuilder::new(Vector3::new(0.0, 0.0, -G));
    let slider = b.add_body(body(
        "slider",
        m,
        Matrix3::identity() * 0.01,
        Vector3::new(0.0, 0.0, 0.5),
    ));
    b.add_joint(
        ground_joint(
            "rail",
            JointKind::Prismatic,
            slider,
            Vector3::new(0.0, 0.0, 0.5),
        )
        .with_limit(JointLimit {
            lower: -0.3,
            upper: 1.0,
            stiffness: k,
            damping: c,
            damping_depth: 1e-3,
        }),
    );
    let mut s = b.build().unwrap();
    assert_eq!(s.dof(), 1);
    let rep = s
        .advance(3.0, 3000, Integrator::generalized_alpha(0.8))
        .unwrap();
    let z = s.body_state(slider).position.z;
    assert!((z - (0.2 - m * G / k)).abs() < 1e-6, "rest height {z}");
    assert!(
        rep.energy.balance_error.abs() < 1e-2 * m * G * 0.3,
        "{:?}",
        rep.energy
    );
}

#[test]
fn generalized_alpha_stays_stable_on_a_stiff_spring_where_explicit_schemes_fail() {
    let build = || {
        let mut b = SystemBuilder::new(Vector3::zeros());
        let id = b.add_body(body(
            "m",
            1.0,
            Matrix3::identity() * 0.01,
            Vector3::new(1.01, 0.0, 0.0),
        ));
        b.add_force(ForceElement::TranslationalSpringDamper {
            name: "stiff".into(),
            body_i: None,
            point_i: Vector3::zeros(),
            body_j: Some(id),
            point_j: Vector3::new(1.01, 0.0, 0.0),
            stiffness: 1e6,
            damping: 0.0,
            free_length: 1.0,
            actuator: TimeFunction::Constant(0.0),
        });
        (b.build().unwrap(), id)
    };
    // ω h = 1000 · 0.01 = 10
    let (mut s, id) = build();
    let rep = s
        .advance(1.0, 100, Integrator::generalized_alpha(0.5))
        .unwrap();
    assert!((s.body_state(id).position.x - 1.0).abs() <= 0.01);
    assert!(rep.energy.mechanical() <= rep.energy.initial_mechanical * (1.0 + 1e-9));
    let (mut s, id) = build();
    let blown = match s.advance(1.0, 100, Integrator::VelocityVerlet) {
        Err(StepError::NonFiniteState { .. }) => true,
        Ok(_) => (s.body_state(id).position.x - 1.0).abs() > 1.0,
        Err(e) => panic!("{e}"),
    };
    assert!(blown);
}
