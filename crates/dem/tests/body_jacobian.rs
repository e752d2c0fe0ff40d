//! The interface Jacobian of a body (`World::body_jacobian`): against the
//! analytic Hertz stiffness of one contact with its lever arm, and against
//! finite differences of the DEM wrench of a sphere pressed into a bed.

use cosim_dem::geometry::{Plane, SphereShape};
use cosim_dem::{
    Body, BodyId, BodyMotion, BodyState, Material, PairProperties, ParticleInit, Pose, World,
    WorldConfig,
};
use nalgebra::{UnitQuaternion, Vector3, Vector6};

type V3 = Vector3<f64>;

const R_P: f64 = 0.01;
const R_BODY: f64 = 0.05;

/// Soil stiffness with a density that keeps the particles still over the
/// few steps of a finite difference (~1e3 kg each).
fn heavy_soil() -> Material {
    Material {
        density: 2.4e8,
        shear_modulus: 1.538e6,
        poisson: 0.3,
    }
}

fn steel() -> Material {
    Material {
        density: 7800.0,
        shear_modulus: 79e9,
        poisson: 0.3,
    }
}

/// High friction, so no contact slides under the small motions here.
fn pair(restitution: f64) -> PairProperties {
    PairProperties {
        restitution,
        friction: 5.0,
        rolling_friction: 0.0,
        surface_energy: 0.0,
    }
}

fn e_star() -> f64 {
    let (s, t) = (heavy_soil(), steel());
    let e = |m: &Material| 2.0 * m.shear_modulus * (1.0 + m.poisson);
    1.0 / ((1.0 - s.poisson.powi(2)) / e(&s) + (1.0 - t.poisson.powi(2)) / e(&t))
}

fn world(dt: f64, restitution: f64) -> World {
    let cfg = WorldConfig {
        dt,
        gravity: [0.0; 3],
        ..Default::default()
    };
    World::new(cfg, heavy_soil(), pair(restitution))
}

fn wrench(w: &World, b: BodyId) -> Vector6<f64> {
    let (f, t) = w.body_instant_wrench(b);
    Vector6::new(f.x, f.y, f.z, t.x, t.y, t.z)
}

fn mat(m: &[[f64; 6]; 6]) -> nalgebra::Matrix6<f64> {
    nalgebra::Matrix6::from_fn(|r, c| m[r][c])
}

#[test]
fn one_hertz_contact_gives_the_analytic_tangent_stiffness_with_its_lever_arm() {
    let delta = 1e-4;
    let lever = 0.05;
    let mut w = world(1e-7, 0.5);
    w.add_particle(ParticleInit::at_rest(V3::zeros(), R_P));
    // A plate under the particle whose reference point lies `lever` along +x.
    let b = w.add_body(Body::new(
        Box::new(Plane::new(V3::zeros(), V3::z())),
        steel(),
        pair(0.5),
        BodyState::at_rest(Pose::at(V3::new(lever, 0.0, -(R_P - delta)))),
        BodyMotion::Coupled,
    ));
    w.advance(1).unwrap();
    let j = w.body_jacobian(b);
    assert_eq!(j.contacts, 1);
    let k = mat(&j.stiffness);
    let kn = 2.0 * e_star() * (R_P * delta).sqrt();
    let close = |got: f64, want: f64, what: &str| {
        assert!(
            (got - want).abs() <= 1e-3 * want.abs(),
            "{what}: {got} vs {want}"
        );
    };
    close(k[(2, 2)], -kn, "K_zz = -2E*sqrt(R*delta)");
    // Turning the plate about +y at a reference point +x of the contact
    // lifts the contact point: the force on the plate grows downwards.
    close(k[(2, 4)], -kn * lever, "K_z,thy");
    close(k[(4, 2)], -kn * lever, "K_thy,z");
    close(k[(4, 4)], -kn * lever * lever, "K_thy,thy");
    assert!(
        k[(0, 0)] < 0.0 && k[(1, 1)] < 0.0,
        "tangential springs restore"
    );
    assert!((k - k.transpose()).abs().max() <= 1e-9 * kn * lever * lever);
}

/// A sphere body touching a cap of particles below it (overlaps of
/// 1–3e-4 m, none touching another), reference point at its centre.
fn pressed_sphere(dt: f64, restitution: f64) -> (World, BodyId) {
    let mut w = world(dt, restitution);
    let centre = V3::new(0.0, 0.0, 0.0);
    let mut k = 0u32;
    let mut add = |w: &mut World, polar: f64, azimuth: f64| {
        let overlap = 1e-4 + 2e-4 * ((k * 7 % 11) as f64 / 10.0);
        k += 1;
        let d = V3::new(
            polar.sin() * azimuth.cos(),
            polar.sin() * azimuth.sin(),
            -polar.cos(),
        );
        w.add_particle(ParticleInit::at_rest(
            centre + d * (R_BODY + R_P - overlap),
            R_P,
        ));
    };
    add(&mut w, 0.0, 0.0);
    for i in 0..6 {
        let a = i as f64 * std::f64::consts::FRAC_PI_3;
        add(&mut w, 35f64.to_radians(), a + 0.2);
        add(&mut w, 70f64.to_radians(), a + 0.7);
    }
    let b = w.add_body(Body::new(
        Box::new(SphereShape::new(R_BODY)),
        steel(),
        pair(restitution),
        BodyState::at_rest(Pose::at(centre)),
        BodyMotion::Coupled,
    ));
    (w, b)
}

/// The body moved from rest by `d` = (dx, dθ) at constant velocity `d`/T
/// over `steps` steps: returns the wrench at the end, and the velocity.
fn moved(
    dt: f64,
    restitution: f64,
    d: Vector6<f64>,
    steps: usize,
    keep_pose: bool,
) -> Vector6<f64> {
    let (mut w, b) = pressed_sphere(dt, restitution);
    let duration = dt * steps as f64;
    let (dx, dth) = (
        d.fixed_rows::<3>(0).into_owned(),
        d.fixed_rows::<3>(3).into_owned(),
    );
    let (v, om) = (dx / duration, dth / duration);
    let start = w.body(b).state.pose;
    w.body_mut(b).state.linear_velocity = v;
    w.body_mut(b).state.angular_velocity = om;
    let end = if keep_pose {
        start
    } else {
        Pose {
            position: start.position + dx,
            orientation: UnitQuaternion::from_scaled_axis(dth) * start.orientation,
        }
    };
    w.set_body_target(b, end, v, om);
    w.advance(steps).unwrap();
    wrench(&w, b)
}

/// Block-wise relative error of `got` against `want` (force, torque).
fn assert_blocks(got: Vector6<f64>, want: Vector6<f64>, tol: f64, what: &str) {
    for (block, name) in [(0, "force"), (3, "torque")] {
        let g = got.fixed_rows::<3>(block).into_owned();
        let e = want.fixed_rows::<3>(block).into_owned();
        assert!(
            (g - e).norm() <= tol * e.norm(),
            "{what}, {name}: DEM change {:?} vs Jacobian {:?}",
            g.as_slice(),
            e.as_slice()
        );
    }
}

#[test]
fn stiffness_matches_finite_differences_of_the_dem_wrench() {
    // Restitution 1: no damping, so the difference is the stiffness alone.
    let dt = 1e-7;
    let (mut w0, b) = pressed_sphere(dt, 1.0);
    w0.advance(1).unwrap();
    let j = w0.body_jacobian(b);
    assert_eq!(j.contacts, 13);
    let k = mat(&j.stiffness);
    let f0 = wrench(&w0, b);
    let (h, angle) = (3e-7, 3e-7 / R_BODY);
    for axis in 0..6 {
        let mut d = Vector6::zeros();
        d[axis] = if axis < 3 { h } else { angle };
        // Each direction mixed with a little of the next, so the
        // off-diagonal blocks count too.
        d[(axis + 1) % 6] += 0.5 * if (axis + 1) % 6 < 3 { h } else { angle };
        let df = moved(dt, 1.0, d, 300, false) - f0;
        assert_blocks(df, k * d, 0.02, &format!("direction {axis}"));
    }
}

#[test]
fn damping_matches_finite_differences_of_the_dem_wrench() {
    // One step at a velocity, pose held: the change is the damping force.
    let dt = 1e-7;
    let (mut w0, b) = pressed_sphere(dt, 0.5);
    w0.advance(1).unwrap();
    let c = mat(&w0.body_jacobian(b).damping);
    let f0 = wrench(&w0, b);
    let (speed, rate) = (1e-4, 1e-4 / R_BODY);
    for axis in 0..6 {
        let mut u = Vector6::zeros();
        u[axis] = if axis < 3 { speed } else { rate };
        u[(axis + 1) % 6] += 0.5 * if (axis + 1) % 6 < 3 { speed } else { rate };
        let df = moved(dt, 0.5, u * dt, 1, true) - f0;
        assert_blocks(df, c * u, 0.02, &format!("direction {axis}"));
    }
}
