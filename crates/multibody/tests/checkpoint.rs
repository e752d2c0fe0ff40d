//! Restarts from [`System::save_state`] continue bitwise as if never
//! stopped, for every integrator; the generalized-α acceleration is part of
//! the state (a restart without it takes another path).

mod common;
use common::*;
use cosim_multibody::*;
use nalgebra::{Matrix3, Vector3};

/// A damped pendulum on a revolute joint, a free body tied to it by a
/// spring, and gravity: joints, a force element and two bodies.
fn model() -> (System, [BodyId; 2]) {
    let mut b = SystemBuilder::new(Vector3::new(0.0, 0.0, -9.81));
    let arm = b.add_body(body(
        "arm",
        2.0,
        rod_inertia(2.0, 0.5),
        Vector3::new(0.25, 0.0, 0.0),
    ));
    let mass = b.add_body(body(
        "mass",
        0.5,
        Matrix3::from_diagonal_element(1e-3),
        Vector3::new(0.5, 0.0, -0.3),
    ));
    b.add_joint(JointDef::world(
        "hinge",
        JointKind::Revolute,
        None,
        Some(arm),
        Vector3::zeros(),
        Vector3::y(),
    ));
    b.add_force(ForceElement::TranslationalSpringDamper {
        name: "tie".into(),
        body_i: Some(arm),
        point_i: Vector3::new(0.5, 0.0, 0.0),
        body_j: Some(mass),
        point_j: Vector3::new(0.5, 0.0, -0.3),
        stiffness: 2e3,
        damping: 3.0,
        free_length: 0.25,
        actuator: TimeFunction::Constant(0.0),
    });
    (b.build().unwrap(), [arm, mass])
}

/// Interval `k`'s external wrench: a different load every interval, as the
/// DEM side would send.
fn load(sys: &mut System, ids: &[BodyId; 2], k: usize) {
    let f = Vector3::new((k as f64 * 0.7).sin(), 0.3, (k as f64 * 0.3).cos()) * 5.0;
    sys.set_external_wrench(ids[1], f, Vector3::new(0.0, 0.01 * k as f64, 0.0))
        .unwrap();
}

fn run(sys: &mut System, ids: &[BodyId; 2], steps: std::ops::Range<usize>, integrator: Integrator) {
    for k in steps {
        load(sys, ids, k);
        sys.advance(1e-3, 2, integrator).unwrap();
    }
}

/// Every bit of the observable state: poses, velocities, time, energies.
fn bits(sys: &System, ids: &[BodyId; 2]) -> Vec<u64> {
    let mut out = vec![sys.time().to_bits()];
    for id in ids {
        let s = sys.body_state(*id);
        out.extend(s.position.iter().map(|x| x.to_bits()));
        out.extend(s.orientation.coords.iter().map(|x| x.to_bits()));
        out.extend(s.velocity.iter().map(|x| x.to_bits()));
        out.extend(s.angular_velocity.iter().map(|x| x.to_bits()));
    }
    let e = sys.energy();
    out.extend([e.kinetic, e.dissipated, e.work_external, e.balance_error].map(f64::to_bits));
    out
}

#[test]
fn a_restored_system_continues_bitwise_for_every_integrator() {
    for integrator in [
        Integrator::VelocityVerlet,
        Integrator::Rk4,
        Integrator::generalized_alpha(0.8),
    ] {
        let (mut whole, ids) = model();
        run(&mut whole, &ids, 0..300, integrator);

        let (mut first, _) = model();
        run(&mut first, &ids, 0..150, integrator);
        let saved = first.save_state();
        let (mut second, _) = model();
        assert_ne!(bits(&second, &ids), bits(&first, &ids));
        second.restore_state(&saved).unwrap();
        assert_eq!(second.save_state(), saved, "{integrator:?}");
        run(&mut second, &ids, 150..300, integrator);
        assert_eq!(bits(&second, &ids), bits(&whole, &ids), "{integrator:?}");
    }
}

#[test]
fn the_generalized_alpha_acceleration_is_part_of_the_state() {
    let ga = Integrator::generalized_alpha(0.8);
    let (mut whole, ids) = model();
    run(&mut whole, &ids, 0..300, ga);
    let (mut first, _) = model();
    run(&mut first, &ids, 0..150, ga);
    let mut saved = first.save_state();
    assert!(saved.alpha_acceleration_valid);
    saved.alpha_acceleration_valid = false;
    let (mut second, _) = model();
    second.restore_state(&saved).unwrap();
    run(&mut second, &ids, 150..300, ga);
    assert_ne!(bits(&second, &ids), bits(&whole, &ids));
}

#[test]
fn a_state_of_another_model_is_refused() {
    let (sys, _) = model();
    let mut saved = sys.save_state();
    saved.x.pop();
    let (mut other, _) = model();
    let err = other.restore_state(&saved).unwrap_err();
    assert!(err.contains("2 bodies"), "{err}");
}
