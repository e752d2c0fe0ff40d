//! The driven-wheel section (`[wheel]`): the motion it sets for the one-way
//! and two-way scenes, the values it refuses by key, and the prescribed
//! angular velocity it relies on.

use std::path::{Path, PathBuf};

use cosim_scene::prescribed::PrescribedMotion;
use cosim_scene::{load_with_overrides, Motion, Scene};

fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs")
        .join(name)
}

fn two_way(overrides: &[(&str, &str)]) -> Result<Scene, String> {
    load_with_overrides(&config("wheel_slip.toml"), overrides).map_err(|e| e.to_string())
}

fn one_way(overrides: &[(&str, &str)]) -> Result<Scene, String> {
    load_with_overrides(&config("wheel_slip_one_way.toml"), overrides).map_err(|e| e.to_string())
}

fn body<'a>(s: &'a Scene, name: &str) -> &'a cosim_scene::Body {
    s.bodies.iter().find(|b| b.name == name).unwrap()
}

#[test]
fn the_two_way_wheel_is_driven_at_the_speed_its_slip_gives() {
    for slip in ["0", "0.2", "0.5", "1"] {
        let s = two_way(&[("wheel.slip", slip)]).unwrap();
        let w = s.wheel.as_ref().unwrap();
        let v = 4.0 * 0.05 * (1.0 - slip.parse::<f64>().unwrap());
        assert_eq!(w.travel_speed(), v);
        let mb = s.multibody.as_ref().unwrap();
        assert_eq!(
            mb.drivers[0].coefficients,
            vec![0.0, v],
            "travel at s = {slip}"
        );
        assert_eq!(
            mb.drivers[1].coefficients,
            vec![0.0, 4.0],
            "spin at s = {slip}"
        );
        for name in ["carriage", "hub", "wheel"] {
            assert_eq!(
                body(&s, name).velocity,
                [v, 0.0, 0.0],
                "{name} at s = {slip}"
            );
        }
        assert_eq!(body(&s, "wheel").angular_velocity, [0.0, 4.0, 0.0]);
        assert_eq!(body(&s, "hub").angular_velocity, [0.0; 3]);
    }
}

#[test]
fn the_resolved_copy_loads_as_the_same_scene() {
    let s = two_way(&[("wheel.slip", "0.3")]).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scene.resolved.json");
    std::fs::write(&path, s.to_resolved_json()).unwrap();
    let (again, _) = cosim_scene::load_resolved_json(&path).unwrap();
    assert_eq!(again.to_resolved_json(), s.to_resolved_json());
}

#[test]
fn the_one_way_wheel_moves_and_spins_as_prescribed() {
    let s = one_way(&[("wheel.slip", "0.25")]).unwrap();
    let b = body(&s, "wheel");
    let Motion::Prescribed { history, .. } = &b.motion else {
        panic!("the one-way wheel is prescribed")
    };
    assert_eq!(history.len(), 4, "the plunge's samples");
    let v = 4.0 * 0.05 * 0.75;
    assert_eq!(b.velocity, [v, 0.0, 0.0]);
    assert_eq!(b.angular_velocity, [0.0, 4.0, 0.0]);
    let m = PrescribedMotion::from_body(b, Path::new(".")).unwrap();
    let t: f64 = 0.7;
    let st = m.at(t);
    assert_eq!(st.angular_velocity, [0.0, 4.0, 0.0]);
    assert!((st.position[0] - (b.position[0] + v * t)).abs() < 1e-12);
    let [depth, duration] = s.wheel.as_ref().unwrap().plunge.unwrap();
    assert!(t > duration);
    assert!(
        (st.position[2] - (b.position[2] - depth)).abs() < 1e-12,
        "{:?}",
        st.position
    );
    assert_eq!(m.at(0.0).velocity, [v, 0.0, 0.0]);
    assert!(m.at(0.5 * duration).velocity[2] < 0.0);
    // The wheel's turn is a rotation by ωt about world +y after its
    // initial orientation: q(t) = (cos ωt/2, 0, sin ωt/2, 0) ⊗ q0.
    let (sn, c) = (0.5 * 4.0 * t).sin_cos();
    let [w0, x0, y0, z0] = b.orientation;
    let expected = [
        c * w0 - sn * y0,
        c * x0 + sn * z0,
        c * y0 + sn * w0,
        c * z0 - sn * x0,
    ];
    for k in 0..4 {
        assert!(
            (st.orientation[k] - expected[k]).abs() < 1e-14,
            "{:?} vs {expected:?}",
            st.orientation
        );
    }
}

#[test]
fn a_velocity_csv_may_carry_the_angular_velocity() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("spin.csv"),
        "t,vx,vy,vz,wx,wy,wz\n0,0,0,0,0,0,0\n1,0,0,0,0,2,0\n",
    )
    .unwrap();
    let mut s = one_way(&[]).unwrap();
    let b = s.bodies.iter_mut().find(|b| b.name == "wheel").unwrap();
    b.velocity = [0.0; 3];
    b.orientation = [1.0, 0.0, 0.0, 0.0];
    b.motion = Motion::Prescribed {
        velocity_csv: Some("spin.csv".into()),
        history: Vec::new(),
    };
    let m = PrescribedMotion::from_body(b, dir.path()).unwrap();
    // ω = 2t about y: turned by t² at t, held at 2 rad/s after t = 1.
    let half = m.at(0.5);
    assert!((half.angular_velocity[1] - 1.0).abs() < 1e-15);
    assert!((half.orientation[2] - (0.125f64).sin()).abs() < 1e-15);
    let late = m.at(2.0);
    assert_eq!(late.angular_velocity, [0.0, 2.0, 0.0]);
    assert!((late.orientation[2] - (1.5f64).sin()).abs() < 1e-14);
    std::fs::write(dir.path().join("spin.csv"), "0,0,0,0,0,0\n").unwrap();
    let err = PrescribedMotion::from_body(b, dir.path()).unwrap_err();
    assert!(err.contains("7 with wx, wy, wz"), "{err}");
}

#[test]
fn bad_wheel_values_are_refused_naming_the_key() {
    let cases: [(&[(&str, &str)], &str); 13] = [
        (&[("wheel.slip", "1.2")], "wheel.slip: must be in [0, 1]"),
        (&[("wheel.slip", "-0.1")], "wheel.slip: must be in [0, 1]"),
        (&[("wheel.slip", "nan")], "wheel.slip: must be finite"),
        (
            &[("wheel.angular_velocity", "0.0")],
            "wheel.angular_velocity: must be > 0",
        ),
        (
            &[("wheel.angular_velocity", "-4.0")],
            "wheel.angular_velocity: must be > 0",
        ),
        (&[("wheel.radius", "-0.05")], "wheel.radius: must be > 0"),
        (
            &[("wheel.radius", "0.06")],
            "wheel.radius: must be the cylinder's radius",
        ),
        (
            &[("wheel.steady_window", "[0.5, 2.0]")],
            "wheel.steady_window: must satisfy",
        ),
        (
            &[("wheel.body", "\"hub\"")],
            "wheel.body: body \"hub\" has no contact shape",
        ),
        (
            &[("wheel.body", "\"rover\"")],
            "wheel.body: no body named \"rover\"",
        ),
        (
            &[("bodies[2].angular_velocity", "[0.0, 3.0, 0.0]")],
            "bodies[2].angular_velocity[1]: is set by [wheel] to 4",
        ),
        (
            &[("multibody.drivers[0].coefficients", "[0.0, 1.0]")],
            "multibody.drivers[0].coefficients: are set by [wheel]",
        ),
        (
            &[("multibody.drivers[0].coordinate", "angle")],
            "multibody.drivers[0].coordinate: must be Slide",
        ),
    ];
    for (overrides, wanted) in cases {
        let err = two_way(overrides).unwrap_err();
        assert!(
            err.contains(wanted),
            "{overrides:?}: wanted {wanted:?} in\n{err}"
        );
    }
    let err = two_way(&[("wheel.spin_driver", "\"travel\"")]).unwrap_err();
    assert!(
        err.contains("multibody.joints[0]: wheel.spin_driver needs a Revolute joint"),
        "{err}"
    );
    let err = one_way(&[("wheel.travel_driver", "\"travel\"")]).unwrap_err();
    assert!(
        err.contains("wheel.travel_driver: drives a dynamic wheel"),
        "{err}"
    );
    for (set, wanted) in [
        (
            "[0.06, 0.2]",
            "wheel.plunge[0]: the depth must be > 0 and at most the radius",
        ),
        (
            "[0.02, 0.5]",
            "wheel.plunge[1]: the duration must be > 0 and end by the steady window's start",
        ),
    ] {
        let err = one_way(&[("wheel.plunge", set)]).unwrap_err();
        assert!(err.contains(wanted), "{set}: {err}");
    }
    let err = two_way(&[("wheel.plunge", "[0.02, 0.2]")]).unwrap_err();
    assert!(
        err.contains("wheel.plunge: moves a prescribed wheel"),
        "{err}"
    );
    let err = one_way(&[("bodies[0].orientation", "[1.0, 0.0, 0.0, 0.0]")]).unwrap_err();
    assert!(
        err.contains("bodies[0].orientation: must turn the cylinder's axis"),
        "{err}"
    );
}
