//! A world stepped by 1, 2 and 4 ranks (threads of this process over
//! `ThreadComm`) gives bitwise the particle states, pair histories, body
//! wrenches and energies of the same world on one process: a gas of about 1500
//! spheres of two sizes in a long box, fast enough to rebuild its
//! neighbour list (and migrate particles between ranks) several times,
//! hit by a coupled sphere that moves through it, over 200 steps.

mod common;

use common::{place_apart, props, soil, V3};
use cosim_dem::domain::ThreadComm;
use cosim_dem::geometry::{BoxContainer, SphereShape};
use cosim_dem::rng::Rng;
use cosim_dem::world::{DistributedWorld, PairRecord, Particles};
use cosim_dem::{
    Body, BodyId, BodyMotion, BodyState, Material, ParticleInit, Pose, RollingModel, World,
    WorldConfig,
};

/// Radius of the coupled sphere \[m\].
const SPHERE_RADIUS: f64 = 0.04;

/// Intervals of [`STEPS_PER_INTERVAL`] steps.
const INTERVALS: usize = 4;
const STEPS_PER_INTERVAL: usize = 50;

/// The world and its coupled sphere, built the same on every rank.
fn scene(rolling: RollingModel) -> (World, BodyId) {
    let cfg = WorldConfig {
        dt: 2e-5,
        gravity: [0.0, 0.0, -9.81],
        rolling,
        track_energy: true,
        ..Default::default()
    };
    let mut w = World::new(cfg, soil(), props(0.66, 0.6, 0.25));
    let size = V3::new(0.6, 0.15, 0.15);
    let steel = Material {
        shear_modulus: 45e9,
        ..soil()
    };
    w.add_body(Body::new(
        Box::new(BoxContainer::closed(V3::zeros(), size)),
        steel,
        props(0.5, 0.6, 0.01),
        BodyState::at_rest(Pose::at(V3::zeros())),
        BodyMotion::Static,
    ));
    let mut rng = Rng::new(11);
    let r = 0.008;
    let (lo, hi) = (V3::repeat(r), size - V3::repeat(r));
    place_apart(&mut rng, 1600, r, lo, hi, |rng, p| {
        let init = ParticleInit {
            velocity: V3::new(
                rng.range(-2.0, 2.0),
                rng.range(-2.0, 2.0),
                rng.range(-2.0, 2.0),
            ),
            angular_velocity: V3::new(rng.range(-50.0, 50.0), 0.0, rng.range(-50.0, 50.0)),
            ..ParticleInit::at_rest(p, r * if rng.range(0.0, 1.0) < 0.5 { 0.7 } else { 1.0 })
        };
        // None where the sphere starts.
        if (p - sphere_at(0)).norm() > SPHERE_RADIUS + 1.5 * r {
            w.add_particle(init);
        }
    });
    let sphere = w.add_body(Body::new(
        Box::new(SphereShape::new(SPHERE_RADIUS)),
        steel,
        props(0.5, 0.5, 0.05),
        BodyState::at_rest(Pose::at(sphere_at(0))),
        BodyMotion::Coupled,
    ));
    w.reset_energy_ledger();
    (w, sphere)
}

/// The sphere's centre at the end of interval `k` \[m\]: across the box at
/// 2.5 m/s.
fn sphere_at(k: usize) -> V3 {
    let t = (k * STEPS_PER_INTERVAL) as f64 * 2e-5;
    V3::new(0.1 + 2.5 * t, 0.075, 0.075)
}

/// Everything compared, as bits.
#[derive(Debug, PartialEq)]
struct Outcome {
    /// Per interval: the sphere's mean force, torque and peak force, and
    /// the energy report's terms.
    intervals: Vec<Vec<u64>>,
    /// Per particle, in the single-process order: id, then centre,
    /// velocity, angular velocity, force and torque.
    particles: Vec<Vec<u64>>,
    pairs: Vec<PairRecord>,
    rebuilds: u64,
    contacts: usize,
}

fn interval_bits(w: &World, sphere: BodyId, e: &cosim_dem::energy::EnergyReport) -> Vec<u64> {
    let b = w.body_wrench(sphere);
    let mut v: Vec<f64> = b.force.into_iter().chain(b.torque).collect();
    v.push(b.peak_force);
    v.extend([
        e.kinetic_translational,
        e.kinetic_rotational,
        e.stored_elastic,
        e.dissipated_damping,
        e.dissipated_friction,
        e.dissipated_rolling,
        e.work_gravity,
        e.work_bodies,
    ]);
    v.into_iter().map(f64::to_bits).collect()
}

fn particle_bits(ps: &Particles) -> Vec<Vec<u64>> {
    (0..ps.len())
        .map(|i| {
            let mut v = vec![ps.id[i] as u64];
            for x in [ps.pos[i], ps.vel[i], ps.omega[i], ps.force[i], ps.torque[i]] {
                v.extend(x.iter().map(|c| c.to_bits()));
            }
            v
        })
        .collect()
}

fn target(w: &World, k: usize) -> (Pose, V3) {
    let _ = w;
    (Pose::at(sphere_at(k + 1)), V3::new(2.5, 0.0, 0.0))
}

fn one_process(rolling: RollingModel) -> Outcome {
    let (mut w, sphere) = scene(rolling);
    let mut intervals = Vec::new();
    for k in 0..INTERVALS {
        let (pose, v) = target(&w, k);
        w.set_body_target(sphere, pose, v, V3::zeros());
        w.advance(STEPS_PER_INTERVAL).unwrap();
        intervals.push(interval_bits(&w, sphere, &w.step_energy()));
    }
    Outcome {
        intervals,
        particles: particle_bits(&w.particles),
        pairs: w.pair_records(),
        rebuilds: w.diagnostics().rebuilds,
        contacts: w.diagnostics().active_contacts,
    }
}

fn ranks(n: usize, rolling: RollingModel) -> Outcome {
    let comms = ThreadComm::group(n);
    let handles: Vec<_> = comms
        .into_iter()
        .map(|comm| {
            std::thread::spawn(move || {
                let (w, sphere) = scene(rolling);
                let mut d = DistributedWorld::new(w, Box::new(comm));
                let mut intervals = Vec::new();
                for k in 0..INTERVALS {
                    let (pose, v) = target(d.world(), k);
                    d.set_body_target(sphere, pose, v, V3::zeros());
                    d.advance(STEPS_PER_INTERVAL).unwrap();
                    let e = d.step_energy();
                    intervals.push(interval_bits(d.world(), sphere, &e));
                }
                let (ps, pairs) = d.gather();
                Outcome {
                    intervals,
                    particles: particle_bits(&ps),
                    pairs,
                    rebuilds: d.world().diagnostics().rebuilds,
                    contacts: d.world().diagnostics().active_contacts,
                }
            })
        })
        .collect();
    let mut outcomes: Vec<Outcome> = handles.into_iter().map(|h| h.join().unwrap()).collect();
    let first = outcomes.remove(0);
    for (r, o) in outcomes.iter().enumerate() {
        assert_eq!(o, &first, "rank {} differs from rank 0", r + 1);
    }
    first
}

#[test]
fn one_two_and_four_ranks_give_the_single_process_results_bitwise() {
    for rolling in [RollingModel::Cdt, RollingModel::Epsd] {
        let single = one_process(rolling);
        assert!(single.rebuilds >= 3, "{} rebuilds", single.rebuilds);
        assert!(single.contacts > 50, "{} contacts", single.contacts);
        assert!(
            single.pairs.len() > 50,
            "{} pair histories",
            single.pairs.len()
        );
        assert!(
            single.intervals.iter().any(|v| f64::from_bits(v[0]) != 0.0),
            "the sphere must hit particles"
        );
        for n in [1, 2, 4] {
            let d = ranks(n, rolling);
            assert_eq!(
                d.intervals, single.intervals,
                "{n} ranks, {rolling:?}: wrenches/energies"
            );
            assert_eq!(
                d.rebuilds, single.rebuilds,
                "{n} ranks, {rolling:?}: rebuilds"
            );
            assert_eq!(
                d.contacts, single.contacts,
                "{n} ranks, {rolling:?}: contacts"
            );
            assert_eq!(
                d.pairs, single.pairs,
                "{n} ranks, {rolling:?}: pair histories"
            );
            assert!(
                d.particles == single.particles,
                "{n} ranks, {rolling:?}: particle states differ"
            );
        }
    }
}
