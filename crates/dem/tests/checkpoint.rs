//! Restarts from [`World::save_state`] continue bitwise as if never stopped:
//! particle order, positions at the last rebuild, the pair list with its
//! history and the body contacts all come back, so the next steps sum the
//! same forces in the same order.
mod common;
use common::*;
use cosim_dem::geometry::{BoxContainer, SphereShape};
use cosim_dem::rng::Rng;
use cosim_dem::{
    Body, BodyId, BodyMotion, BodyState, Material, ParticleInit, Pose, RollingModel, World,
    WorldConfig,
};

/// A closed box [0, 0.3]³ m with `n` moving particles and a coupled sphere
/// above them; EPSD rolling (which keeps a rolling spring per pair) and
/// energy tracking on.
fn world(n: usize) -> (World, BodyId) {
    let cfg = WorldConfig {
        dt: 2e-5,
        gravity: [0.0, 0.0, -9.81],
        rolling: RollingModel::Epsd,
        track_energy: true,
        ..Default::default()
    };
    let mut w = World::new(cfg, soil(), props(0.66, 0.6, 0.25));
    let steel = Material {
        shear_modulus: 45e9,
        ..soil()
    };
    w.add_body(Body::new(
        Box::new(BoxContainer::closed(V3::zeros(), V3::repeat(0.3))),
        steel,
        props(0.5, 0.6, 0.01),
        BodyState::at_rest(Pose::at(V3::zeros())),
        BodyMotion::Static,
    ));
    let sphere = w.add_body(Body::new(
        Box::new(SphereShape::new(0.05)),
        steel,
        props(0.5, 0.6, 0.01),
        BodyState::at_rest(Pose::at(V3::new(0.15, 0.15, 0.17))),
        BodyMotion::Coupled,
    ));
    let mut rng = Rng::new(11);
    let r = 0.01;
    let (lo, hi) = (V3::new(r, r, r), V3::new(0.3 - r, 0.3 - r, 0.10));
    place_apart(&mut rng, n, r, lo, hi, |rng, p| {
        w.add_particle(ParticleInit {
            velocity: V3::new(rng.range(-0.5, 0.5), rng.range(-0.5, 0.5), 0.0),
            ..ParticleInit::at_rest(p, r * rng.range(0.4, 1.0))
        });
    });
    (w, sphere)
}

const STEPS_PER_INTERVAL: usize = 50;

/// Coupling intervals `range`: the sphere is driven down at 1 m/s into the
/// particles, one target per interval. Returns the body's wrench bits.
fn intervals(w: &mut World, sphere: BodyId, range: std::ops::Range<usize>) -> Vec<u64> {
    let mut wrench = Vec::new();
    for k in range {
        let t_end = (k + 1) as f64 * STEPS_PER_INTERVAL as f64 * 2e-5;
        let pose = Pose::at(V3::new(0.15, 0.15, 0.17 - t_end));
        w.set_body_target(sphere, pose, V3::new(0.0, 0.0, -1.0), V3::zeros());
        w.advance(STEPS_PER_INTERVAL).unwrap();
        let f = w.body_wrench(sphere);
        wrench.extend(f.force.iter().chain(&f.torque).map(|x| x.to_bits()));
        wrench.push(f.peak_force.to_bits());
    }
    wrench
}

/// The whole state as text with every float in its shortest exact form,
/// minus the wall time spent rebuilding.
fn fingerprint(w: &World) -> String {
    let mut s = w.save_state();
    s.rebuild_seconds = 0.0;
    format!("{s:?}")
}

#[test]
fn a_restored_world_continues_bitwise() {
    let (mut whole, sphere) = world(400);
    let wrench_whole = intervals(&mut whole, sphere, 0..60);

    let (mut first, _) = world(400);
    let mut wrench_split = intervals(&mut first, sphere, 0..30);
    let saved = first.save_state();
    let rebuilds_at_save = first.diagnostics().rebuilds;
    let (mut second, _) = world(0);
    second.restore_state(&saved).unwrap();
    assert_eq!(fingerprint(&second), fingerprint(&first));
    wrench_split.extend(intervals(&mut second, sphere, 30..60));

    // The continuation rebuilt its neighbour list and the sphere pushed
    // into the particles, so both restored paths were exercised.
    assert!(second.diagnostics().rebuilds > rebuilds_at_save + 2);
    let pushed = wrench_split[30 * 7..]
        .chunks(7)
        .filter(|w| f64::from_bits(w[2]) > 0.0)
        .count();
    assert!(
        pushed >= 10,
        "the sphere touched particles in {pushed} intervals"
    );
    assert_eq!(fingerprint(&second), fingerprint(&whole));
    assert_eq!(wrench_split, wrench_whole);
    let e = (second.energy(), whole.energy());
    assert_eq!(format!("{:?}", e.0), format!("{:?}", e.1));

    // Without the tangential history of the particle pairs and the bodies
    // the continuation takes another path: the comparison above sees it.
    let mut no_history = saved.clone();
    no_history.pair_xi.iter_mut().for_each(|x| *x = [0.0; 3]);
    for slots in &mut no_history.body_slots {
        slots.iter_mut().for_each(|s| s.xi = [0.0; 3]);
    }
    assert_ne!(no_history, saved);
    let (mut forgetful, _) = world(0);
    forgetful.restore_state(&no_history).unwrap();
    intervals(&mut forgetful, sphere, 30..60);
    assert_ne!(fingerprint(&forgetful), fingerprint(&whole));
}

#[test]
fn a_world_rolled_back_in_place_repeats_its_intervals_bitwise() {
    // Scheme implicit's repeat: the world that ran on restores its own
    // earlier state (its neighbour list, caches and histories have moved on).
    let (mut whole, sphere) = world(400);
    let wrench_whole = intervals(&mut whole, sphere, 0..60);

    let (mut w, _) = world(400);
    let mut wrench = intervals(&mut w, sphere, 0..30);
    let saved = w.save_state();
    let rebuilds_at_save = w.diagnostics().rebuilds;
    // A run of the next intervals on another path: the sphere pushed on
    // from where it is at 1.5 m/s instead of 1 m/s.
    let t_save = 30.0 * STEPS_PER_INTERVAL as f64 * 2e-5;
    for k in 30..50 {
        let t_end = (k + 1) as f64 * STEPS_PER_INTERVAL as f64 * 2e-5;
        let z = 0.17 - t_save - 1.5 * (t_end - t_save);
        let pose = Pose::at(V3::new(0.15, 0.15, z));
        w.set_body_target(sphere, pose, V3::new(0.0, 0.0, -1.5), V3::zeros());
        w.advance(STEPS_PER_INTERVAL).unwrap();
    }
    assert!(w.diagnostics().rebuilds > rebuilds_at_save);
    w.restore_state(&saved).unwrap();
    wrench.extend(intervals(&mut w, sphere, 30..60));
    assert_eq!(wrench, wrench_whole);
    assert_eq!(fingerprint(&w), fingerprint(&whole));
}

#[test]
fn a_state_of_another_world_is_refused() {
    let (mut w, sphere) = world(50);
    intervals(&mut w, sphere, 0..2);
    let saved = w.save_state();

    let mut other_config = saved.clone();
    other_config.config.dt = 1e-5;
    let err = world(0).0.restore_state(&other_config).unwrap_err();
    assert!(err.contains("settings"), "{err}");

    let mut fewer_bodies = saved.clone();
    fewer_bodies.bodies.pop();
    let err = world(0).0.restore_state(&fewer_bodies).unwrap_err();
    assert!(err.contains("1 bodies, this world 2"), "{err}");

    let mut torn = saved;
    torn.pos.pop();
    let err = world(0).0.restore_state(&torn).unwrap_err();
    assert!(err.contains("inconsistent"), "{err}");
}
