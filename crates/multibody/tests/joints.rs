//! Joints and constraints: DOF counting, redundancy, typed build errors and the
//! correctness of each joint's Jacobian and acceleration right-hand side.

mod common;
use common::*;
use cosim_multibody::*;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

fn free_stab() -> Stabilization {
    Stabilization {
        baumgarte: None,
        projection: None,
    }
}

fn two_bodies(kind: JointKind, stab: Stabilization) -> (System, BodyId, BodyId) {
    let mut b = SystemBuilder::new(Vector3::new(0.0, -9.81, 0.0)).stabilization(stab);
    let mut d1 = body(
        "i",
        2.0,
        Matrix3::from_diagonal(&Vector3::new(0.1, 0.2, 0.3)),
        Vector3::new(0.0, 0.0, 0.0),
    );
    d1.orientation = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
    d1.velocity = Vector3::new(0.2, 0.5, -0.1);
    d1.angular_velocity = Vector3::new(0.7, -0.4, 1.1);
    let mut d2 = body(
        "j",
        1.0,
        Matrix3::from_diagonal(&Vector3::new(0.05, 0.04, 0.03)),
        Vector3::new(0.4, 0.3, 0.2),
    );
    d2.orientation = UnitQuaternion::from_euler_angles(-0.3, 0.4, 0.2);
    d2.com_offset = Vector3::new(0.05, 0.0, 0.02);
    d2.angular_velocity = Vector3::new(-1.0, 2.0, 0.5);
    let bi = b.add_body(d1);
    let bj = b.add_body(d2);
    b.add_joint(JointDef::world(
        "j",
        kind,
        Some(bi),
        Some(bj),
        Vector3::new(0.2, 0.1, 0.1),
        Vector3::new(1.0, 2.0, 0.5).normalize(),
    ));
    (b.build().unwrap(), bi, bj)
}

#[test]
fn every_joint_kind_removes_the_expected_degrees_of_freedom() {
    for (kind, dof) in [
        (JointKind::Fixed, 6),
        (JointKind::Revolute, 7),
        (JointKind::Prismatic, 7),
        (JointKind::Spherical, 9),
        (JointKind::Cylindrical, 8),
        (JointKind::Universal, 8),
    ] {
        let (s, _, _) = two_bodies(kind, Stabilization::default());
        assert_eq!(s.dof(), dof, "{kind:?}");
        assert_eq!(s.redundant_constraints(), 0, "{kind:?}");
    }
}

#[test]
fn index1_acceleration_terms_keep_unstabilised_drift_small_and_conserve_energy_for_every_joint_kind(
) {
    // Without projection or Baumgarte, Φ stays ~0 only if the Jacobian G and
    // the velocity term c = −Ġu are right; energy is conserved only if Gᵀλ
    // does no work.
    for kind in [
        JointKind::Fixed,
        JointKind::Revolute,
        JointKind::Prismatic,
        JointKind::Spherical,
        JointKind::Cylindrical,
        JointKind::Universal,
    ] {
        let (mut s, _, _) = two_bodies(kind, free_stab());
        let e0 = s.energy().mechanical();
        let rep = s.advance(1.0, 2000, Integrator::Rk4).unwrap();
        assert!(
            rep.constraint_violation < 1e-8,
            "{kind:?}: violation {}",
            rep.constraint_violation
        );
        assert!(
            rep.velocity_violation < 1e-8,
            "{kind:?}: velocity violation {}",
            rep.velocity_violation
        );
        let de = (rep.energy.mechanical() - e0).abs();
        assert!(de < 1e-8, "{kind:?}: energy change {de}");
    }
}

#[test]
fn planar_four_bar_in_3d_reports_one_dof_and_three_redundant_equations() {
    let s = four_bar::build(Stabilization::default());
    assert_eq!(s.constraint_count(), 20);
    assert_eq!(s.dof(), 1);
    assert_eq!(s.redundant_constraints(), 3);
}

/// A unit-mass bob with its reference point at `(1, 0, 0)` m, joined by the
/// spherical joint "pin" from a ground marker at the origin to a bob marker at
/// `on_bob` (body frame) — violated at assembly unless `on_bob = (−1, 0, 0)`.
fn pinned_bob(b: &mut SystemBuilder, on_bob: Vector3<f64>) -> BodyId {
    let p = b.add_body(body(
        "bob",
        1.0,
        Matrix3::identity(),
        Vector3::new(1.0, 0.0, 0.0),
    ));
    let marker = |position| Marker {
        position,
        orientation: UnitQuaternion::identity(),
    };
    b.add_joint(JointDef {
        name: "pin".into(),
        kind: JointKind::Spherical,
        body_i: None,
        body_j: Some(p),
        frame: JointFrame::Markers {
            i: marker(Vector3::zeros()),
            j: marker(on_bob),
        },
        limit: None,
    });
    p
}

#[test]
fn violated_initial_joint_gives_typed_error_with_residual() {
    let mut b = SystemBuilder::new(Vector3::zeros());
    pinned_bob(&mut b, Vector3::zeros());
    match b.build() {
        Err(BuildError::InitialConstraintViolation {
            constraint,
            residual,
            tolerance,
        }) => {
            assert_eq!(constraint, "pin");
            assert!((residual - 1.0).abs() < 1e-12 && tolerance == 1e-6);
        }
        other => panic!("expected InitialConstraintViolation, got {other:?}"),
    }
}

#[test]
fn assembly_option_projects_a_violated_initial_configuration() {
    let mut b = SystemBuilder::new(Vector3::zeros()).assembly(1e-9, true);
    let p = pinned_bob(&mut b, Vector3::new(0.5, 0.0, 0.0));
    let s = b.build().unwrap();
    let st = s.body_state(p);
    let marker_world = st.position + st.orientation * Vector3::new(0.5, 0.0, 0.0);
    assert!(marker_world.norm() < 1e-9);
}

#[test]
fn singular_mass_matrix_gives_typed_errors_with_data() {
    let mut b = SystemBuilder::new(Vector3::zeros());
    b.add_body(body(
        "flat",
        1.0,
        Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.0)),
        Vector3::zeros(),
    ));
    match b.build() {
        Err(BuildError::SingularInertia {
            body, eigenvalues, ..
        }) => {
            assert_eq!(body, "flat");
            assert!(eigenvalues.iter().any(|e| e.abs() < 1e-15));
        }
        other => panic!("expected SingularInertia, got {other:?}"),
    }
    let mut b = SystemBuilder::new(Vector3::zeros());
    b.add_body(body("ghost", 0.0, Matrix3::identity(), Vector3::zeros()));
    assert_eq!(
        b.build().unwrap_err(),
        BuildError::InvalidMass {
            body: "ghost".into(),
            mass: 0.0
        }
    );
}

#[test]
fn non_finite_state_and_inputs_give_typed_errors() {
    let mut b = SystemBuilder::new(Vector3::zeros());
    let mut d = body("b", 1.0, Matrix3::identity(), Vector3::new(2.0, 0.0, 0.0));
    d.velocity = Vector3::new(1e300, 0.0, 0.0);
    let id = b.add_body(d);
    b.add_force(ForceElement::TranslationalSpringDamper {
        name: "stiff".into(),
        body_i: None,
        point_i: Vector3::zeros(),
        body_j: Some(id),
        point_j: Vector3::new(2.0, 0.0, 0.0),
        stiffness: 1e308,
        damping: 1e308,
        free_length: 1.0,
        actuator: TimeFunction::Constant(0.0),
    });
    let mut s = b.build().unwrap();
    assert!(matches!(
        s.advance(1.0, 10, Integrator::VelocityVerlet),
        Err(StepError::NonFiniteState { .. })
    ));
    assert!(matches!(
        s.set_external_wrench(id, Vector3::new(f64::NAN, 0.0, 0.0), Vector3::zeros()),
        Err(StepError::NonFiniteInput { .. })
    ));
    assert!(matches!(
        s.set_external_wrench(BodyId(7), Vector3::zeros(), Vector3::zeros()),
        Err(StepError::UnknownBody { index: 7 })
    ));
}

pub mod four_bar {
    use super::*;

    /// Crank-rocker: ground pivots A = (0,0), D = (1,0); crank 0.5 m, coupler
    /// 1.2 m, rocker 1.0 m; crank at 60°, gravity −y. Rods of 1 kg/m.
    pub fn build(stab: Stabilization) -> System {
        let a = Vector3::zeros();
        let d = Vector3::new(1.0, 0.0, 0.0);
        let (la, lb, lc) = (0.5, 1.2, 1.0);
        let bp = Vector3::new(
            la * 60f64.to_radians().cos(),
            la * 60f64.to_radians().sin(),
            0.0,
        );
        // C: intersection of |C−B| = lb and |C−D| = lc (upper branch)
        let bd = d - bp;
        let dist = bd.norm();
        let x = (lb * lb - lc * lc + dist * dist) / (2.0 * dist);
        let y = (lb * lb - x * x).sqrt();
        let ex = bd / dist;
        let ey = Vector3::new(-ex.y, ex.x, 0.0);
        let cp = bp + ex * x + ey * y;
        let mut builder = SystemBuilder::new(Vector3::new(0.0, -9.81, 0.0)).stabilization(stab);
        let mut rod = |name: &str, p: Vector3<f64>, q: Vector3<f64>, w: f64| {
            let l = (q - p).norm();
            let mut def = body(name, l, rod_inertia(l, l), (p + q) * 0.5);
            def.orientation = rot_z((q.y - p.y).atan2(q.x - p.x));
            def.angular_velocity = Vector3::new(0.0, 0.0, w);
            def.velocity = Vector3::new(0.0, 0.0, w).cross(&((q - p) * 0.5));
            builder.add_body(def)
        };
        let crank = rod("crank", a, bp, 3.0);
        let coupler = rod("coupler", bp, cp, 0.0);
        let rocker = rod("rocker", d, cp, 0.0);
        let z = Vector3::z();
        builder.add_joint(JointDef::world(
            "A",
            JointKind::Revolute,
            None,
            Some(crank),
            a,
            z,
        ));
        builder.add_joint(JointDef::world(
            "B",
            JointKind::Revolute,
            Some(crank),
            Some(coupler),
            bp,
            z,
        ));
        builder.add_joint(JointDef::world(
            "C",
            JointKind::Revolute,
            Some(coupler),
            Some(rocker),
            cp,
            z,
        ));
        builder.add_joint(JointDef::world(
            "D",
            JointKind::Revolute,
            None,
            Some(rocker),
            d,
            z,
        ));
        builder.build().unwrap()
    }

    /// Crank tip position (world).
    pub fn tip(s: &System) -> Vector3<f64> {
        let st = s.body_state(BodyId(0));
        st.position + st.orientation * Vector3::new(0.25, 0.0, 0.0)
    }
}

#[test]
fn four_bar_constraint_violation_stays_bounded_over_long_runs() {
    // projection: violation at round-off level over 60 s
    let mut s = four_bar::build(Stabilization::default());
    let e0 = s.energy().mechanical();
    let mut worst: f64 = 0.0;
    for _ in 0..60 {
        let r = s.advance(1.0, 1000, Integrator::VelocityVerlet).unwrap();
        worst = worst.max(r.worst_violation);
    }
    assert!(worst < 1e-10, "projection: worst violation {worst}");
    assert!((s.energy().mechanical() - e0).abs() < 2e-3 * e0.abs().max(1.0));
    // Baumgarte only: bounded, no secular growth
    let mut s = four_bar::build(Stabilization {
        baumgarte: Some(Baumgarte {
            alpha: 20.0,
            beta: 20.0,
        }),
        projection: None,
    });
    let mut late: f64 = 0.0;
    for k in 0..60 {
        let r = s.advance(1.0, 1000, Integrator::Rk4).unwrap();
        if k > 30 {
            late = late.max(r.constraint_violation);
        }
    }
    assert!(late < 1e-7, "Baumgarte: violation {late}");
}

#[test]
fn four_bar_convergence_orders_match_each_integrator() {
    let t_end = 1.0;
    let run = |integ: Integrator, n: usize| {
        let mut s = four_bar::build(Stabilization::default());
        s.advance(t_end, n, integ).unwrap();
        four_bar::tip(&s)
    };
    let reference = run(Integrator::Rk4, 8000);
    for (integ, p, n0) in [
        (Integrator::VelocityVerlet, 2.0, 400),
        (Integrator::Rk4, 4.0, 100),
        (Integrator::generalized_alpha(0.8), 2.0, 400),
    ] {
        let e1 = (run(integ, n0) - reference).norm();
        let e2 = (run(integ, 2 * n0) - reference).norm();
        let e3 = (run(integ, 4 * n0) - reference).norm();
        let (o1, o2) = ((e1 / e2).log2(), (e2 / e3).log2());
        eprintln!("{integ:?}: errors {e1:e} {e2:e} {e3:e}, orders {o1} {o2}");
        assert!(
            (o2 - p).abs() < 0.55,
            "{integ:?}: errors {e1:e} {e2:e} {e3:e}, observed order {o2}"
        );
    }
}
