//! Worlds of no, one and a few particles (counts about the SIMD lane
//! widths and the chunk size): every pass-1 kernel (general, one size, AVX
//! lanes), on one and two threads, with and without wavefront groups,
//! steps them without fault and bitwise alike, with and without bodies.
mod common;
use common::*;
use cosim_dem::bed::Snapshot;
use cosim_dem::geometry::{BoxContainer, SphereShape};
use cosim_dem::rng::Rng;
use cosim_dem::world::{StepDiagnostics, CHUNK};
use cosim_dem::{
    Body, BodyId, BodyMotion, BodyState, ParticleInit, Pose, RollingModel, World, WorldConfig,
};

/// Particle counts: none, one, about the lane kernel's groups of four and
/// eight, about one chunk.
const COUNTS: [usize; 12] = [0, 1, 2, 3, 4, 5, 7, 8, 9, CHUNK - 1, CHUNK, CHUNK + 1];

/// How a world is stepped: rayon threads, the one-size kernel, the AVX
/// kernels, steps per wavefront group (1: none; forced to be tried).
#[derive(Clone, Copy, Debug)]
struct Variant {
    threads: usize,
    uniform: bool,
    simd: bool,
    group: usize,
}

/// The general portable kernel on one thread, single steps: the reference.
const REFERENCE: Variant = Variant {
    threads: 1,
    uniform: false,
    simd: false,
    group: 1,
};

/// Every other choice the world makes at run time.
const VARIANTS: [Variant; 8] = [
    Variant {
        uniform: true,
        ..REFERENCE
    },
    Variant {
        simd: true,
        ..REFERENCE
    },
    Variant {
        uniform: true,
        simd: true,
        ..REFERENCE
    },
    Variant {
        threads: 2,
        ..REFERENCE
    },
    Variant {
        threads: 2,
        uniform: true,
        simd: true,
        group: 1,
    },
    Variant {
        group: 8,
        ..REFERENCE
    },
    Variant {
        threads: 1,
        uniform: true,
        simd: true,
        group: 8,
    },
    Variant {
        threads: 2,
        uniform: true,
        simd: true,
        group: 8,
    },
];

/// Particle radius \[m\].
const R: f64 = 0.01;
/// Centre spacing of the lattice the particles start on \[m\] (1 mm gaps).
const SPACING: f64 = 2.1 * R;
/// Gap between the outer particles and the walls of the box \[m\].
const WALL_GAP: f64 = 0.5e-3;

fn world(rolling: RollingModel, energy: bool) -> World {
    let cfg = WorldConfig {
        dt: 2e-5,
        gravity: [0.0, 0.0, -9.81],
        rolling,
        track_energy: energy,
        ..Default::default()
    };
    World::new(cfg, soil(), props(0.66, 0.6, 0.25))
}

/// `n` particles on a cubic lattice with 1 mm gaps, moving towards its
/// centre (20 /s, so neighbours meet within 3 ms) with some random spin
/// and velocity, radii drawn from [`min_ratio` R, R]; with `walls`, in a
/// closed static box 0.5 mm from the outer particles.
fn cluster(n: usize, rolling: RollingModel, energy: bool, min_ratio: f64, walls: bool) -> World {
    let mut w = world(rolling, energy);
    let side = (1..).find(|s| s * s * s >= n).unwrap();
    let edge = SPACING * (side.max(1) - 1) as f64 + 2.0 * (R + WALL_GAP);
    if walls {
        w.add_body(Body::new(
            Box::new(BoxContainer::closed(V3::zeros(), V3::repeat(edge))),
            soil(),
            props(0.5, 0.6, 0.01),
            BodyState::at_rest(Pose::at(V3::zeros())),
            BodyMotion::Static,
        ));
    }
    let centre = V3::repeat(0.5 * edge);
    let mut rng = Rng::new(3 + n as u64);
    for k in 0..n {
        let (ix, iy, iz) = (k % side, (k / side) % side, k / (side * side));
        let p = V3::new(ix as f64, iy as f64, iz as f64) * SPACING + V3::repeat(R + WALL_GAP);
        let jitter = V3::new(
            rng.range(-0.05, 0.05),
            rng.range(-0.05, 0.05),
            rng.range(-0.05, 0.05),
        );
        w.add_particle(ParticleInit {
            velocity: (centre - p) * 20.0 + jitter,
            angular_velocity: V3::new(
                rng.range(-5.0, 5.0),
                rng.range(-5.0, 5.0),
                rng.range(-5.0, 5.0),
            ),
            ..ParticleInit::at_rest(p, R * rng.range(min_ratio, 1.0))
        });
    }
    w
}

/// What one run ends with, compared bit for bit between variants.
#[derive(Debug, PartialEq)]
struct Outcome {
    /// Positions, velocities, spins, forces and torques (bits), by id.
    particles: Vec<[u64; 15]>,
    pairs: Vec<cosim_dem::world::PairRecord>,
    body_slots: Vec<(u32, cosim_dem::world::BodySlot)>,
    /// Stored energy and the ledger (bits).
    energy: [u64; 7],
    /// Each body's interval wrench of the last advance (bits).
    wrenches: Vec<[u64; 7]>,
    /// Diagnostics after each advance.
    diagnostics: Vec<StepDiagnostics>,
    /// Most active contacts after any advance.
    most_contacts: usize,
}

fn bits(v: &V3) -> [u64; 3] {
    [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()]
}

/// Steps `w` in `advances` calls of `steps` steps as `v` says (`case`
/// names the world in messages).
fn run(mut w: World, v: Variant, advances: usize, steps: usize, case: &str) -> (Outcome, World) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(v.threads)
        .build()
        .unwrap();
    w.set_uniform_kernel(v.uniform);
    w.set_simd_kernel(v.simd);
    w.set_wavefront_steps(Some(v.group));
    w.set_wavefront_prediction(false);
    let mut diagnostics = Vec::new();
    for _ in 0..advances {
        pool.install(|| w.advance(steps))
            .unwrap_or_else(|e| panic!("{case}, {v:?}: {e}"));
        diagnostics.push(w.diagnostics());
    }
    let e = w.energy();
    if w.config().track_energy {
        assert_eq!(
            w.step_energy().stored_elastic.to_bits(),
            e.stored_elastic.to_bits(),
            "{case}, {v:?}: the force pass's stored energy differs from the state's"
        );
    }
    let s = Snapshot::from_world(&w);
    let particles = s
        .particles
        .iter()
        .map(|p| {
            let mut b = [0u64; 15];
            for (k, x) in [
                &p.position,
                &p.velocity,
                &p.angular_velocity,
                &p.force,
                &p.torque,
            ]
            .into_iter()
            .enumerate()
            {
                b[3 * k..3 * k + 3].copy_from_slice(&bits(x));
            }
            b
        })
        .collect();
    let wrenches = (0..w.body_count())
        .map(|b| {
            let x = w.body_wrench(BodyId(b));
            let mut o = [0u64; 7];
            for k in 0..3 {
                o[k] = x.impulse[k].to_bits();
                o[3 + k] = x.angular_impulse[k].to_bits();
            }
            o[6] = x.peak_force.to_bits();
            o
        })
        .collect();
    let outcome = Outcome {
        particles,
        pairs: s.pairs,
        body_slots: s.body_slots,
        energy: [
            e.stored_elastic,
            e.dissipated_damping,
            e.dissipated_friction,
            e.dissipated_rolling,
            e.dissipated_adhesion,
            e.work_gravity,
            e.work_bodies,
        ]
        .map(f64::to_bits),
        most_contacts: diagnostics.iter().map(|d| d.active_contacts).max().unwrap(),
        wrenches,
        diagnostics,
    };
    (outcome, w)
}

#[test]
fn tiny_worlds_give_every_kernel_and_thread_count_bitwise() {
    for n in COUNTS {
        for (rolling, energy, min_ratio) in [
            (RollingModel::Cdt, false, 1.0),
            (RollingModel::Cdt, true, 1.0),
            (RollingModel::Cdt, true, 0.9),
            (RollingModel::None, false, 0.9),
            (RollingModel::Epsd, true, 1.0),
        ] {
            for walls in [false, true] {
                let case = format!("{n} particles, {rolling:?}, energy {energy}, radii from {min_ratio} R, walls {walls}");
                let make = || cluster(n, rolling, energy, min_ratio, walls);
                let (a, _) = run(make(), REFERENCE, 8, 50, &case);
                if n >= 2 {
                    assert!(a.most_contacts > 0, "{case}: no contact");
                }
                for v in VARIANTS {
                    let (b, w) = run(make(), v, 8, 50, &case);
                    if v.threads == 1 && v.group > 1 {
                        let (done, rolled_back) = w.wavefront_groups();
                        assert!(done + rolled_back > 0, "{case}, {v:?}: no group ran");
                    }
                    assert!(a == b, "{case}: {v:?} differs from {REFERENCE:?}");
                }
            }
        }
    }
}

/// Regression: with no particle the lane kernel stored its row sums to
/// particle 0 of the empty arrays (SIGSEGV in `pair_rows_lanes`), which
/// killed the DEM server of a run whose footprint kept no particle.
#[test]
fn zero_particles_with_a_body_do_not_crash() {
    for (rolling, energy) in [
        (RollingModel::Cdt, true),
        (RollingModel::None, false),
        (RollingModel::Epsd, true),
    ] {
        for v in std::iter::once(REFERENCE).chain(VARIANTS) {
            let mut w = world(rolling, energy);
            let walls = w.add_body(Body::new(
                Box::new(BoxContainer::closed(V3::zeros(), V3::repeat(0.1))),
                soil(),
                props(0.5, 0.6, 0.01),
                BodyState::at_rest(Pose::at(V3::zeros())),
                BodyMotion::Static,
            ));
            let sphere = w.add_body(Body::new(
                Box::new(SphereShape::new(0.02)),
                rigid(),
                props(0.5, 0.6, 0.01),
                BodyState::at_rest(Pose::at(V3::new(0.05, 0.05, 0.05))),
                BodyMotion::Coupled,
            ));
            let target = V3::new(0.05, 0.05, 0.04);
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(v.threads)
                .build()
                .unwrap();
            w.set_uniform_kernel(v.uniform);
            w.set_simd_kernel(v.simd);
            w.set_wavefront_steps(Some(v.group));
            w.set_body_target(
                sphere,
                Pose::at(target),
                V3::new(0.0, 0.0, -1.0),
                V3::zeros(),
            );
            pool.install(|| w.advance(20))
                .unwrap_or_else(|e| panic!("{v:?}: {e}"));
            assert_eq!(w.body(sphere).state.pose.position, target, "{v:?}");
            // Without the coupled sphere, groups of steps may run.
            w.body_mut(sphere).motion = BodyMotion::Static;
            pool.install(|| w.advance(40))
                .unwrap_or_else(|e| panic!("{v:?}: {e}"));
            assert_eq!(w.steps(), 60, "{v:?}");
            assert_eq!(w.diagnostics().active_contacts, 0, "{v:?}");
            for b in [walls, sphere] {
                let x = w.body_wrench(b);
                assert_eq!(x.impulse, [0.0; 3], "{v:?}");
                assert_eq!(x.angular_impulse, [0.0; 3], "{v:?}");
                assert_eq!((x.force, x.peak_force), ([0.0; 3], 0.0), "{v:?}");
            }
            let e = w.energy();
            assert_eq!(e.kinetic_total() + e.stored_elastic, 0.0, "{v:?}");
            assert_eq!(e.work_gravity + e.work_bodies, 0.0, "{v:?}");
        }
    }
}

/// One particle, far from a floor, under gravity g: velocity Verlet with a
/// constant force is exact, so after t it moves at v₀ + g t and lies at
/// x₀ + v₀ t + g t²/2 up to the rounding of its steps (10⁴ half kicks and
/// 5000 drifts, each rounding by at most half an ulp of 1: under 2e-12),
/// whatever the kernel, the threads, the groups, or whether the advance is
/// one call or many.
#[test]
fn one_particle_falls_as_v_equals_g_t() {
    let g = -9.81;
    let v0 = V3::new(0.3, -0.2, 0.5);
    let x0 = V3::new(0.0, 0.0, 1.0);
    let (dt, steps) = (2e-5, 5000);
    let t = dt * steps as f64;
    for (rolling, energy) in [(RollingModel::Cdt, true), (RollingModel::None, false)] {
        for walls in [false, true] {
            for v in std::iter::once(REFERENCE).chain(VARIANTS) {
                for calls in [1, 10] {
                    let mut w = world(rolling, energy);
                    if walls {
                        floor(&mut w, soil(), props(0.5, 0.6, 0.01));
                    }
                    w.add_particle(ParticleInit {
                        velocity: v0,
                        ..ParticleInit::at_rest(x0, R)
                    });
                    let case = format!("{rolling:?}, floor {walls}, {calls} calls");
                    let (out, w) = run(w, v, calls, steps / calls, &case);
                    let case = format!("{case}, {v:?}");
                    let p = &w.particles;
                    let (vel, pos) = (p.vel[0], p.pos[0]);
                    assert_eq!((vel.x, vel.y), (v0.x, v0.y), "{case}");
                    let exact_v = v0.z + g * t;
                    assert!(
                        (vel.z - exact_v).abs() < 2e-12,
                        "{case}: v {} against {exact_v}",
                        vel.z
                    );
                    let exact_x = x0 + v0 * t + V3::new(0.0, 0.0, 0.5 * g * t * t);
                    assert!(
                        (pos - exact_x).amax() < 2e-12,
                        "{case}: x {pos:?} against {exact_x:?}"
                    );
                    assert_eq!(out.most_contacts, 0, "{case}");
                    assert_eq!(p.omega[0], V3::zeros(), "{case}");
                    if walls {
                        assert_eq!(w.body_wrench(BodyId(0)).impulse, [0.0; 3], "{case}");
                    }
                    if energy {
                        let e = w.energy();
                        let m = 1.0 / p.inv_mass[0];
                        assert!(
                            rel(e.work_gravity, m * -g * (x0.z - pos.z)) < 1e-9,
                            "{case}"
                        );
                    }
                }
            }
        }
    }
}
