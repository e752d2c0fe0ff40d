//! Clump (multi-sphere) particles: a clump of one sphere is a sphere,
//! bitwise; a free two-sphere clump conserves angular momentum exactly and
//! energy to the integrator's order; a dumbbell on a plane carries its
//! weight as its geometry says.
mod common;
use common::*;
use cosim_dem::clump::{ClumpTemplate, TemplateSphere};
use cosim_dem::geometry::BoxContainer;
use cosim_dem::rng::Rng;
use cosim_dem::world::ClumpInit;
use cosim_dem::{Body, BodyMotion, BodyState, ParticleInit, Pose, RollingModel, World};
use nalgebra::UnitQuaternion;

fn sphere(x: f64, y: f64, z: f64, r: f64) -> TemplateSphere {
    TemplateSphere {
        center: V3::new(x, y, z),
        radius: r,
    }
}

fn container(w: &mut World) {
    w.add_body(Body::new(
        Box::new(BoxContainer::closed(
            V3::new(-0.05, -0.05, 0.0),
            V3::new(0.05, 0.05, 0.2),
        )),
        soil(),
        props(0.5, 0.4, 0.1),
        BodyState::at_rest(Pose::at(V3::zeros())),
        BodyMotion::Static,
    ));
}

#[test]
fn a_clump_of_one_sphere_moves_bitwise_as_a_sphere() {
    let mut cfg = config(2e-6, 9.81);
    cfg.rolling = RollingModel::Cdt;
    let pair = props(0.5, 0.4, 0.1);
    let mut spheres = World::new(cfg, soil(), pair);
    let mut clumps = World::new(cfg, soil(), pair);
    container(&mut spheres);
    container(&mut clumps);
    let t = clumps
        .add_clump_template(ClumpTemplate::new(&[sphere(0.3, 0.1, -0.2, 0.7)]).expect("valid"));
    let mut rng = Rng::new(7);
    let lo = V3::new(-0.04, -0.04, 0.005);
    let hi = V3::new(0.04, 0.04, 0.05);
    place_apart(&mut rng, 400, 0.0042, lo, hi, |rng, p| {
        let r = rng.range(0.003, 0.004);
        let v = V3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 0.0),
        );
        let w = V3::new(rng.range(-50.0, 50.0), rng.range(-50.0, 50.0), 0.0);
        spheres.add_particle(ParticleInit {
            position: p,
            velocity: v,
            angular_velocity: w,
            radius: r,
        });
        clumps.add_clump(ClumpInit {
            template: t,
            radius: r,
            position: p,
            orientation: UnitQuaternion::identity(),
            velocity: v,
            angular_velocity: w,
        });
    });
    let mut contacts = 0;
    for _ in 0..4 {
        spheres.advance(1500).expect("stable");
        clumps.advance(1500).expect("stable");
        contacts = contacts.max(spheres.diagnostics().active_contacts);
    }
    assert!(contacts > 50, "{contacts} contacts");
    let by_id = |w: &World| {
        let ps = &w.particles;
        let mut rows: Vec<_> = (0..ps.len())
            .map(|i| (ps.id[i], ps.pos[i], ps.vel[i], ps.omega[i]))
            .collect();
        rows.sort_by_key(|r| r.0);
        rows.iter()
            .map(|r| {
                [r.1, r.2, r.3]
                    .iter()
                    .flat_map(|v| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
                    .collect::<Vec<u64>>()
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(by_id(&spheres), by_id(&clumps));
    let b = cosim_dem::BodyId(0);
    assert_eq!(spheres.body_wrench(b), clumps.body_wrench(b));
    let c = clumps.clumps().expect("clumps");
    for (k, &id) in c.first_id.iter().enumerate() {
        let i = clumps
            .particles
            .id
            .iter()
            .position(|&x| x == id)
            .expect("component");
        assert_eq!(c.pos[k], clumps.particles.pos[i]);
    }
}

/// Largest relative deviation of the kinetic energy over `steps` steps of
/// `dt` of a free, tumbling two-sphere clump; asserts that its angular
/// momentum stays exactly constant.
fn free_rotation_energy_error(dt: f64, steps: usize) -> f64 {
    let mut w = World::new(config(dt, 0.0), soil(), props(0.5, 0.4, 0.0));
    let t = w.add_clump_template(
        ClumpTemplate::new(&[sphere(0.0, 0.0, 0.0, 1.0), sphere(1.1, 0.4, 0.2, 0.6)])
            .expect("valid"),
    );
    w.add_clump(ClumpInit {
        template: t,
        radius: 0.01,
        position: V3::new(0.0, 0.0, 1.0),
        orientation: UnitQuaternion::from_euler_angles(0.3, -0.7, 1.1),
        velocity: V3::new(0.1, 0.0, 0.0),
        angular_velocity: V3::new(20.0, -35.0, 50.0),
    });
    let l0 = w.clumps().expect("clumps").ang_mom[0];
    let e0 = w.kinetic_energy();
    let mut worst = 0.0f64;
    for _ in 0..steps / 10 {
        w.advance(10).expect("stable");
        worst = worst.max(((w.kinetic_energy() - e0) / e0).abs());
        assert_eq!(w.clumps().expect("clumps").ang_mom[0], l0);
    }
    let c = w.clumps().expect("clumps");
    let turned = c.orientation[0].angle_to(&UnitQuaternion::from_euler_angles(0.3, -0.7, 1.1));
    assert!(turned > 0.5, "the clump tumbled ({turned} rad)");
    worst
}

#[test]
fn a_free_two_sphere_clump_conserves_angular_momentum_and_energy_to_second_order() {
    // About 60 rad/s for 0.1 s: a few turns, tumbling about no principal axis.
    let coarse = free_rotation_energy_error(1e-4, 1000);
    let fine = free_rotation_energy_error(5e-5, 2000);
    assert!(coarse < 1e-5, "energy error {coarse}");
    let order = (coarse / fine).log2();
    eprintln!("energy error {coarse:e} at dt, {fine:e} at dt/2: order {order}");
    assert!(
        (1.7..2.3).contains(&order),
        "order {order} ({coarse} → {fine})"
    );
}

/// The vertical reactions [N] of the plane under the two spheres of a
/// dumbbell of radii `r1`, `r2` and centre distance `d` (template units)
/// lying on it at rest, with the horizontal distances [m] of the sphere
/// centres from the centre of mass and the weight [N].
fn dumbbell_reactions(r1: f64, r2: f64, d: f64) -> ([f64; 2], [f64; 2], f64) {
    let mut w = World::new(config(1e-5, 9.81), soil(), props(0.2, 0.5, 0.0));
    floor(&mut w, soil(), props(0.2, 0.5, 0.0));
    let tpl =
        ClumpTemplate::new(&[sphere(0.0, 0.0, 0.0, r1), sphere(d, 0.0, 0.0, r2)]).expect("valid");
    let s = tpl.spheres().to_vec();
    let scale = 0.01;
    // Turn the axis so that both spheres touch the plane.
    let sin_a = (s[0].radius - s[1].radius) / (s[1].center - s[0].center).norm();
    let target = V3::new((1.0 - sin_a * sin_a).sqrt(), 0.0, -sin_a);
    let axis = (s[1].center - s[0].center).normalize();
    let q = UnitQuaternion::rotation_between(&axis, &target).expect("not opposite");
    let c1 = q.transform_vector(&s[0].center) * scale;
    let position = V3::new(0.0, 0.0, s[0].radius * scale - c1.z + 1e-6);
    let t = w.add_clump_template(tpl);
    w.add_clump(ClumpInit {
        template: t,
        radius: scale,
        position,
        orientation: q,
        velocity: V3::zeros(),
        angular_velocity: V3::zeros(),
    });
    w.advance(30_000).expect("stable");
    let c = w.clumps().expect("clumps");
    let weight = 9.81 / c.inv_mass[0];
    let ps = &w.particles;
    let mut reaction = [0.0; 2];
    let mut arm = [0.0; 2];
    for i in 0..2 {
        let k = (ps.id[i] - c.first_id[0]) as usize;
        // Each component weighs the clump's weight in its force.
        reaction[k] = ps.force[i].z + weight;
        arm[k] = (ps.pos[i] - c.pos[0]).xy().norm();
    }
    assert!(w.kinetic_energy() < 1e-12 * weight, "at rest");
    (reaction, arm, weight)
}

#[test]
fn a_dumbbell_on_a_plane_carries_its_weight_as_its_geometry_says() {
    let (r, _, weight) = dumbbell_reactions(1.0, 1.0, 1.5);
    eprintln!("equal dumbbell: {r:?}, weight {weight}");
    for x in r {
        assert!(rel(x, 0.5 * weight) < 1e-3, "{x} vs {}", 0.5 * weight);
    }
    // Unequal spheres, tilted: R₁ x₁ = R₂ x₂, R₁ + R₂ = W.
    let (r, x, weight) = dumbbell_reactions(1.0, 0.6, 1.3);
    let expect = [weight * x[1] / (x[0] + x[1]), weight * x[0] / (x[0] + x[1])];
    eprintln!("unequal dumbbell: {r:?} vs {expect:?}");
    for k in 0..2 {
        assert!(rel(r[k], expect[k]) < 1e-3, "{r:?} vs {expect:?}");
    }
    assert!(
        rel(expect[0], expect[1]) > 0.2,
        "the reactions differ: {expect:?}"
    );
}
