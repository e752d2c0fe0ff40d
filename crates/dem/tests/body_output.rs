//! ParaView output of bodies: the shell's display surface sits where the
//! contact surface is, at the body's pose.

mod common;
use common::{props, soil};
use cosim_dem::geometry::HemisphericalShell;
use cosim_dem::{Body, BodyMotion, BodyState, Pose, World, WorldConfig};
use nalgebra::{UnitQuaternion, Vector3};

#[test]
fn a_rotated_shell_is_written_on_its_sphere_and_its_convex_side() {
    let (soil, pair) = (soil(), props(0.5, 0.6, 0.0));
    let mut w = World::new(WorldConfig::default(), soil, pair);
    let rot = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.2, 0.1));
    let centre = Vector3::new(0.1, -0.2, 1.0);
    let r = 0.408;
    w.add_body(Body::new(
        Box::new(HemisphericalShell::new(r)),
        soil,
        pair,
        BodyState::at_rest(Pose {
            position: centre,
            orientation: rot,
        }),
        BodyMotion::Static,
    ));
    let dir = std::env::temp_dir().join(format!("cosim-dem-bodies-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bodies.vtp");
    cosim_dem::output::write_bodies_vtp(&w, &path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    // 12 rings × 48 segments, the pole ring as single triangles.
    let polys = 12 * 48 * 2 - 48;
    assert!(
        text.contains(&format!("NumberOfPolys=\"{polys}\"")),
        "{}",
        &text[..300]
    );
    let points = text
        .split("<Points>")
        .nth(1)
        .unwrap()
        .split("</DataArray>")
        .next()
        .unwrap();
    let axis = rot * Vector3::z();
    let mut n = 0;
    for line in points.lines().skip(2) {
        let v: Vec<f64> = line.split(' ').map(|x| x.parse().unwrap()).collect();
        let p = Vector3::new(v[0], v[1], v[2]) - centre;
        assert!((p.norm() - r).abs() < 1e-9, "point off the sphere: {p:?}");
        assert!(p.dot(&axis) <= 1e-9, "point on the open side: {p:?}");
        n += 1;
    }
    assert_eq!(n, 3 * polys);
    let _ = std::fs::remove_dir_all(dir);
}
