//! Many-particle checks: energy, determinism, static column, restart,
//! body wrench, output purity.
mod common;
use common::*;
use cosim_dem::bed::calibrate::CALIBRATION_SEED;
use cosim_dem::bed::{
    generate_or_load, generate_or_load_with, BedProgress, BedSpec, BedStats, Preparing,
    SizeDistribution, Snapshot,
};
use cosim_dem::geometry::{BoxContainer, Plane, SphereShape};
use cosim_dem::rng::Rng;
use cosim_dem::{
    Body, BodyMotion, BodyState, Material, NormalModel, ParticleInit, Pose, RollingModel, World,
    WorldConfig,
};

/// `n` particles with random velocities in a closed box [0, 0.3]³ m.
fn gas_in_box(n: usize, gravity: f64, rolling: RollingModel, energy: bool) -> World {
    gas_in_box_sized(n, gravity, rolling, energy, 0.8)
}

/// [`gas_in_box`] with radii drawn from [`min_ratio` r, r] (1: one size).
fn gas_in_box_sized(
    n: usize,
    gravity: f64,
    rolling: RollingModel,
    energy: bool,
    min_ratio: f64,
) -> World {
    let cfg = WorldConfig {
        dt: 2e-5,
        gravity: [0.0, 0.0, -gravity],
        rolling,
        track_energy: energy,
        ..Default::default()
    };
    let pair = props(0.66, 0.6, 0.25);
    let mut w = World::new(cfg, soil(), pair);
    w.add_body(Body::new(
        Box::new(BoxContainer::closed(V3::zeros(), V3::repeat(0.3))),
        Material {
            shear_modulus: 45e9,
            ..soil()
        },
        props(0.5, 0.6, 0.01),
        BodyState::at_rest(Pose::at(V3::zeros())),
        BodyMotion::Static,
    ));
    let mut rng = Rng::new(7);
    let r = 0.01;
    let (lo, hi) = (V3::new(r, r, r), V3::new(0.3 - r, 0.3 - r, 0.3 - r));
    place_apart(&mut rng, n, r, lo, hi, |rng, p| {
        w.add_particle(ParticleInit {
            velocity: V3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            ),
            angular_velocity: V3::new(rng.range(-50.0, 50.0), 0.0, rng.range(-50.0, 50.0)),
            ..ParticleInit::at_rest(p, r * rng.range(min_ratio, 1.0))
        });
    });
    w
}

#[test]
fn closed_dissipative_box_never_gains_energy() {
    let mut w = gas_in_box(200, 0.0, RollingModel::Cdt, true);
    w.reset_energy_ledger();
    let mut last = w.energy();
    let e0 = last.kinetic_total() + last.stored_elastic;
    for _ in 0..300 {
        w.advance(10).unwrap();
        let e = w.energy();
        let now = e.kinetic_total() + e.stored_elastic;
        let before = last.kinetic_total() + last.stored_elastic;
        // Velocity Verlet lets K + U fluctuate by O(Δt²) inside a collision
        // (~5e-5 E₀ here); a systematic gain would exceed these bounds.
        assert!(
            now <= before + 2e-4 * e0,
            "mechanical energy rose from {before} to {now}"
        );
        assert!(
            now <= e0 * (1.0 + 2e-4),
            "mechanical energy {now} above initial {e0}"
        );
        last = e;
    }
    assert!(last.kinetic_total() < 0.9 * e0, "collisions must dissipate");
}

#[test]
fn energy_balance_closes_within_one_percent_while_settling() {
    let mut w = gas_in_box(200, 9.81, RollingModel::Cdt, true);
    w.set_dt(5e-6);
    w.reset_energy_ledger();
    w.advance(40_000).unwrap();
    let e = w.energy();
    let resid = e.residual();
    assert!(e.work_gravity > 0.0 && e.dissipated_damping > 0.0 && e.dissipated_friction > 0.0);
    assert!(
        resid.abs() < 0.01 * e.turnover(),
        "residual {resid} J of turnover {} J: {e:?}",
        e.turnover()
    );
}

/// 1500 particles are 6 chunks: 2 and 3 threads cut them into as many
/// segments, 5 into fewer where a chunk would wait on two segments.
#[test]
fn same_input_gives_bitwise_identical_state_on_one_to_five_threads() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut w = gas_in_box(1500, 9.81, RollingModel::Epsd, true);
        pool.install(|| w.advance(400)).unwrap();
        let s = Snapshot::from_world(&w);
        (s, energy_of_step(&w))
    };
    let (a, ea) = run(1);
    assert_eq!(a.particles.len(), 1500);
    for threads in [2, 3, 5] {
        let (b, eb) = run(threads);
        assert_bitwise_equal((&a, &ea), (&b, &eb));
    }
}

/// Within one `advance` pass 2 also applies the next step's kicks and
/// drift; one step per call never does. Both must give the same state.
#[test]
fn steps_fused_within_one_advance_give_single_steps_bitwise() {
    for rolling in [RollingModel::Cdt, RollingModel::Epsd] {
        let mut fused = gas_in_box(1500, 9.81, rolling, true);
        let mut single = gas_in_box(1500, 9.81, rolling, true);
        fused.advance(400).unwrap();
        for _ in 0..400 {
            single.advance(1).unwrap();
        }
        assert!(fused.diagnostics().rebuilds > 1);
        assert_bitwise_equal(
            (&Snapshot::from_world(&fused), &fused.energy()),
            (&Snapshot::from_world(&single), &single.energy()),
        );
    }
}

#[test]
fn one_size_and_simd_kernels_give_the_general_kernel_bitwise() {
    for (rolling, energy, min_ratio) in [
        (RollingModel::Cdt, false, 1.0),
        (RollingModel::Cdt, false, 0.7),
        (RollingModel::Cdt, true, 1.0),
        (RollingModel::Cdt, true, 0.7),
        (RollingModel::Epsd, true, 1.0),
        (RollingModel::None, false, 1.0),
        (RollingModel::None, false, 0.7),
        (RollingModel::None, true, 1.0),
    ] {
        let run = |threads: usize, uniform: bool, simd: bool| {
            let w = gas_in_box_sized(1500, 9.81, rolling, energy, min_ratio);
            run_with_kernel(w, threads, uniform, simd, 400)
        };
        let (a, ea, da) = run(1, false, false);
        assert!(da.active_contacts > 0);
        for (uniform, simd) in [(true, false), (false, true), (true, true)] {
            let (b, eb, db) = run(2, uniform, simd);
            assert_eq!(da, db);
            assert_bitwise_equal((&a, &ea), (&b, &eb));
        }
    }
}

/// A simple cubic lattice of `side`³ spheres (spacing 1.98 r, so each
/// overlaps its six neighbours) with small random velocities in a closed
/// box that presses on the outer layers: a chunk of 256 particles has about 750 touching pairs, more
/// than one stage-2 batch of the lane kernel.
fn dense_lattice(side: usize, rolling: RollingModel, energy: bool, min_ratio: f64) -> World {
    let r = 0.01;
    let a = 1.98 * r;
    let cfg = WorldConfig {
        dt: 2e-5,
        gravity: [0.0, 0.0, -9.81],
        rolling,
        track_energy: energy,
        ..Default::default()
    };
    let mut w = World::new(cfg, soil(), props(0.66, 0.6, 0.25));
    let edge = a * (side - 1) as f64 + 1.98 * r;
    w.add_body(Body::new(
        Box::new(BoxContainer::closed(V3::zeros(), V3::repeat(edge))),
        soil(),
        props(0.5, 0.6, 0.01),
        BodyState::at_rest(Pose::at(V3::zeros())),
        BodyMotion::Static,
    ));
    let mut rng = Rng::new(11);
    for ix in 0..side {
        for iy in 0..side {
            for iz in 0..side {
                let p = V3::new(ix as f64, iy as f64, iz as f64) * a + V3::repeat(r);
                w.add_particle(ParticleInit {
                    velocity: V3::new(
                        rng.range(-0.05, 0.05),
                        rng.range(-0.05, 0.05),
                        rng.range(-0.05, 0.05),
                    ),
                    angular_velocity: V3::new(
                        rng.range(-5.0, 5.0),
                        rng.range(-5.0, 5.0),
                        rng.range(-5.0, 5.0),
                    ),
                    ..ParticleInit::at_rest(p, r * rng.range(min_ratio, 1.0))
                });
            }
        }
    }
    w
}

/// Regression: the lane kernel evaluates whole groups of a full batch and
/// carries the rest into the next one; in a gas no batch fills, so the
/// carry is only exercised in a dense pack.
#[test]
fn simd_kernel_gives_the_general_kernel_bitwise_in_a_dense_pack() {
    for (rolling, energy, min_ratio) in [
        (RollingModel::Cdt, false, 1.0),
        (RollingModel::Cdt, true, 1.0),
        (RollingModel::Cdt, true, 0.99),
        (RollingModel::None, false, 0.99),
    ] {
        let run = |threads: usize, uniform: bool, simd: bool| {
            let w = dense_lattice(12, rolling, energy, min_ratio);
            run_with_kernel(w, threads, uniform, simd, 60)
        };
        let (a, ea, da) = run(1, false, false);
        assert!(
            da.active_contacts > 2 * 12 * 12 * 12,
            "{} contacts: the pack must be dense",
            da.active_contacts
        );
        for (threads, uniform, simd) in [(1, true, true), (2, false, true), (2, true, true)] {
            let (b, eb, db) = run(threads, uniform, simd);
            assert_eq!(da, db);
            assert_bitwise_equal((&a, &ea), (&b, &eb));
        }
    }
}

/// Regression for the wavefront groups (several steps per sweep of the
/// chunks, rolled back where a step of the group needed a rebuild first):
/// on one thread they give bitwise the results of single steps on one and
/// on two threads, with rebuilds inside groups (a gas falling under
/// gravity outruns the linear extrapolation of its displacement), the wall
/// slots of a box, rolling state (EPSD) and energy tracking.
#[test]
fn wavefront_groups_give_single_steps_bitwise() {
    for (rolling, energy) in [
        (RollingModel::Cdt, false),
        (RollingModel::Cdt, true),
        (RollingModel::Epsd, true),
        (RollingModel::None, false),
    ] {
        let run = |threads: usize, group: usize, predict: bool| {
            let mut w = gas_in_box(1500, 9.81, rolling, energy);
            w.set_wavefront_steps(Some(group));
            w.set_wavefront_prediction(predict);
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            for _ in 0..4 {
                pool.install(|| w.advance(150)).unwrap();
            }
            let e = if energy {
                energy_of_step(&w)
            } else {
                w.energy()
            };
            (
                Snapshot::from_world(&w),
                e,
                w.diagnostics(),
                w.wavefront_groups(),
            )
        };
        let (a, ea, da, ga) = run(1, 1, true);
        assert_eq!(ga, (0, 0));
        // By default a state this small (well under 32 MiB) runs no groups.
        let mut w = gas_in_box(1500, 9.81, rolling, energy);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        pool.install(|| w.advance(100)).unwrap();
        assert_eq!(w.wavefront_groups(), (0, 0));
        for (threads, group, predict) in [(1, 8, true), (1, 8, false), (1, 3, false), (2, 8, false)]
        {
            let (b, eb, db, (done, rolled_back)) = run(threads, group, predict);
            if threads == 1 {
                assert!(done > 20, "{done} groups done");
                assert!(predict || rolled_back > 0, "no group rolled back");
            } else {
                assert_eq!((done, rolled_back), (0, 0));
            }
            assert_eq!(da, db);
            assert_bitwise_equal((&a, &ea), (&b, &eb));
        }
    }
}

/// Steps `w` on `threads` threads with the kernel choice given; returns its
/// state, energy report (checked against the force pass's stored energy
/// when it tracks energy) and diagnostics.
fn run_with_kernel(
    mut w: World,
    threads: usize,
    uniform: bool,
    simd: bool,
    steps: usize,
) -> (
    Snapshot,
    cosim_dem::energy::EnergyReport,
    cosim_dem::world::StepDiagnostics,
) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    w.set_uniform_kernel(uniform);
    w.set_simd_kernel(simd);
    pool.install(|| w.advance(steps)).unwrap();
    let e = if w.config().track_energy {
        energy_of_step(&w)
    } else {
        w.energy()
    };
    (Snapshot::from_world(&w), e, w.diagnostics())
}

/// The energy report of a world just stepped, after checking that the
/// stored energy its last force pass summed (pair and wall contacts) is
/// bitwise the one recomputed from the state.
fn energy_of_step(w: &World) -> cosim_dem::energy::EnergyReport {
    let (fresh, step) = (w.energy(), w.step_energy());
    assert!(fresh.stored_elastic > 0.0);
    assert_eq!(
        step.stored_elastic.to_bits(),
        fresh.stored_elastic.to_bits(),
        "stored energy from the force pass {} J, recomputed {} J",
        step.stored_elastic,
        fresh.stored_elastic
    );
    fresh
}

/// Two runs' particles, contact history and dissipated energy agree bit for
/// bit.
fn assert_bitwise_equal(
    (a, ea): (&Snapshot, &cosim_dem::energy::EnergyReport),
    (b, eb): (&Snapshot, &cosim_dem::energy::EnergyReport),
) {
    for (p, q) in a.particles.iter().zip(&b.particles) {
        assert_eq!(p.position.map(f64::to_bits), q.position.map(f64::to_bits));
        assert_eq!(p.velocity.map(f64::to_bits), q.velocity.map(f64::to_bits));
        assert_eq!(
            p.angular_velocity.map(f64::to_bits),
            q.angular_velocity.map(f64::to_bits)
        );
    }
    assert_eq!(a.pairs, b.pairs);
    let ledger = |e: &cosim_dem::energy::EnergyReport| {
        [
            e.stored_elastic,
            e.dissipated_damping,
            e.dissipated_friction,
            e.dissipated_rolling,
            e.dissipated_adhesion,
            e.work_gravity,
            e.work_bodies,
        ]
        .map(f64::to_bits)
    };
    assert_eq!(ledger(ea), ledger(eb));
}

#[test]
fn settled_column_floor_force_equals_bed_weight() {
    let dir = std::env::temp_dir().join(format!("cosim-dem-test-column-{}", std::process::id()));
    let bed = generate_or_load(&column_spec(), &dir).unwrap();
    assert!(!bed.stats.from_cache);
    assert!(
        bed.stats.packing_fraction > 0.45 && bed.stats.packing_fraction < 0.66,
        "{:?}",
        bed.stats
    );
    // Interior solid fraction of frictional spheres poured under gravity:
    // between random loose (≈0.55 for μ ≈ 0.6) and random close (≈0.64)
    // packing; well above the height-based figure, which counts the top.
    let interior = bed.stats.interior_packing_fraction;
    eprintln!("column interior packing fraction {interior:.4}");
    assert!(
        interior > 0.50 && interior < 0.645 && interior > bed.stats.packing_fraction,
        "{:?}",
        bed.stats
    );
    let again = generate_or_load(&column_spec(), &dir).unwrap();
    assert!(again.stats.from_cache);
    assert_eq!(again.snapshot, bed.snapshot);
    let mut w = bed.world();
    w.advance(2000).unwrap();
    let weight: f64 = (0..w.particles.len())
        .map(|i| 9.81 / w.particles.inv_mass[i])
        .sum();
    let f = w.body_wrench(cosim_dem::BodyId(0));
    assert!(
        rel(-f.force[2], weight) < 0.01,
        "floor {} N vs weight {weight} N",
        -f.force[2]
    );
    let inner = bed.packing_fraction_in([0.03, 0.03, 0.04], [0.09, 0.09, 0.1]);
    assert!(inner > 0.5 && inner < 0.7, "inner packing {inner}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn restart_from_snapshot_file_continues_bitwise_identically() {
    let mut w = gas_in_box(300, 9.81, RollingModel::Epsd, false);
    w.advance(500).unwrap();
    let path = std::env::temp_dir().join(format!("cosim-dem-restart-{}.bin", std::process::id()));
    Snapshot::from_world(&w).write(&path).unwrap();
    let snap = Snapshot::read(&path).unwrap();
    let mut w2 = gas_in_box(0, 9.81, RollingModel::Epsd, false);
    snap.restore_into(&mut w2);
    w.advance(300).unwrap();
    w2.advance(300).unwrap();
    // Same state up to summation order (the restored world rebuilds its
    // neighbour list at a different step, so forces are summed in another
    // order): agreement to round-off, far tighter than a restart without
    // contact history would give.
    let (a, b) = (Snapshot::from_world(&w), Snapshot::from_world(&w2));
    assert_eq!(a.particles.len(), b.particles.len());
    let mut worst: f64 = 0.0;
    for (p, q) in a.particles.iter().zip(&b.particles) {
        assert_eq!(p.id, q.id);
        worst = worst
            .max((p.position - q.position).norm())
            .max((p.velocity - q.velocity).norm() * 1e-3);
    }
    assert!(worst < 1e-10, "restart deviates by {worst}");
    let _ = std::fs::remove_file(path);
}

/// Packing fraction is a preparation knob: the same spheres settled without
/// friction pack denser than with the scene's μ = 0.6 (frictionless random
/// packings approach random close packing, ≈0.64; frictional ones stay
/// near random loose packing, ≈0.55).
#[test]
fn a_frictionless_preparation_packs_the_bed_denser() {
    let dir = std::env::temp_dir().join(format!("cosim-dem-test-prep-{}", std::process::id()));
    let rough = generate_or_load(&column_spec(), &dir).unwrap();
    let smooth = generate_or_load(
        &BedSpec {
            settle_friction: Some(0.0),
            ..column_spec()
        },
        &dir,
    )
    .unwrap();
    let (a, b) = (
        rough.stats.interior_packing_fraction,
        smooth.stats.interior_packing_fraction,
    );
    eprintln!("interior packing: μ 0.6 while settling {a:.4}, μ 0 {b:.4}");
    assert!(b > a + 0.02 && b < 0.66, "{a} then {b}");
    assert_ne!(column_spec().key(), smooth.spec.key());
    let _ = std::fs::remove_dir_all(dir);
}

/// A target packing fraction is met: the settle friction found on the
/// calibration column gives the bed the requested interior packing, between
/// what μ 0.6 (≈0.54) and μ 0 (≈0.65) give, and a second call reuses every
/// cached column and bed. The calibration is made once for the spec, on
/// seed [`CALIBRATION_SEED`]'s columns and bed: another seed reuses all of
/// it and settles its own bed only.
#[test]
fn a_target_packing_fraction_is_reached_through_the_calibrated_settle_friction() {
    let dir = std::env::temp_dir().join(format!("cosim-dem-test-target-{}", std::process::id()));
    let target = 0.60;
    let spec = BedSpec {
        container_max: [0.3, 0.3, 0.5],
        fill_max: [0.3, 0.3, 0.5],
        count: 2400,
        target_packing_fraction: Some(target),
        ..column_spec()
    };
    assert_ne!(spec.seed, CALIBRATION_SEED);
    let bed = generate_or_load(&spec, &dir).unwrap();
    let cal = bed.calibration.clone().unwrap();
    eprintln!(
        "{cal:?}\nbed interior packing {:.4}",
        bed.stats.interior_packing_fraction
    );
    assert_eq!(cal.seed, CALIBRATION_SEED);
    // The scene's friction leaves the column far too loose, so calibration
    // is needed; the column meets its aim (the target, shifted by the
    // measured column–bed offset when the first bed missed it).
    assert_eq!(cal.trials[0].0, 0.6);
    assert!(target - cal.trials[0].1 > 0.04, "{cal:?}");
    let aim = target - cal.column_offset;
    assert!((cal.column_packing_fraction - aim).abs() < 0.005, "{cal:?}");
    assert!(
        cal.settle_friction > 0.0 && cal.settle_friction < 0.6,
        "{cal:?}"
    );
    // The offset is taken at μ 0.6 and this small bed's walls (rough in the
    // bed, frictionless in the column) shift it with μ: 0.015 allowed, a
    // quarter of the gap calibration closes.
    assert!(
        (bed.stats.interior_packing_fraction - target).abs() < 0.015,
        "{:?}",
        bed.stats
    );
    assert_eq!(bed.spec.settle_friction, Some(cal.settle_friction));
    assert_eq!(bed.spec.seed, spec.seed);
    assert!((1..=2).contains(&cal.beds.len()), "{cal:?}");
    assert_eq!(cal.beds.last().map(|b| b.0), Some(cal.settle_friction));
    let again = generate_or_load(&spec, &dir).unwrap();
    assert!(again.stats.from_cache);
    assert_eq!(again.calibration, Some(cal.clone()));
    assert_eq!(again.snapshot, bed.snapshot);

    // Another seed: every column and calibration bed comes from the cache,
    // and its own bed is settled once with the same friction.
    let other = BedSpec {
        seed: spec.seed + 1,
        ..spec.clone()
    };
    let mut seen = Begun::default();
    let bed = generate_or_load_with(&other, &dir, &mut seen).unwrap();
    assert_eq!(bed.calibration, Some(cal.clone()));
    let (last, earlier) = seen.0.split_last().unwrap();
    assert!(earlier.iter().all(|b| b.1), "{:?}", seen.0);
    assert_eq!(
        *last,
        (
            Preparing::Bed {
                settle_friction: cal.settle_friction
            },
            false
        )
    );
    assert_eq!(bed.spec.settle_friction, Some(cal.settle_friction));
    assert!(
        (bed.stats.interior_packing_fraction - target).abs() < 0.015,
        "{:?}",
        bed.stats
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// What a preparation began, and whether from the cache.
#[derive(Default)]
struct Begun(Vec<(Preparing, bool)>);

impl BedProgress for Begun {
    fn begin(&mut self, what: Preparing, _particles: usize, cached: bool) {
        self.0.push((what, cached));
    }
}

#[test]
fn a_target_out_of_reach_is_refused_naming_the_reachable_range() {
    let dir = std::env::temp_dir().join(format!("cosim-dem-test-reach-{}", std::process::id()));
    let spec = BedSpec {
        target_packing_fraction: Some(0.72),
        ..column_spec()
    };
    let err = generate_or_load(&spec, &dir).unwrap_err().to_string();
    assert!(
        err.contains("target packing fraction 0.72 is out of reach"),
        "{err}"
    );
    assert!(err.contains("friction 0.6 to 0"), "{err}");
    let _ = std::fs::remove_dir_all(dir);
}

/// The cache key follows what settling uses: the run's restitution (settling
/// uses its own) and, once a settle friction is given, the run's friction do
/// not change it; the settle friction, the seed and rolling friction do.
#[test]
fn bed_keys_ignore_properties_settling_does_not_use() {
    let base = column_spec();
    let with = |f: &dyn Fn(&mut BedSpec)| {
        let mut s = column_spec();
        f(&mut s);
        s.key()
    };
    assert_eq!(base.key(), with(&|s| s.pair.restitution = 0.3));
    assert_eq!(base.key(), with(&|s| s.wall_pair.restitution = 0.9));
    assert_eq!(base.key(), with(&|s| s.pair.surface_energy = 0.8));
    assert_ne!(base.key(), with(&|s| s.pair.friction = 0.3));
    assert_ne!(base.key(), with(&|s| s.pair.rolling_friction = 0.1));
    assert_ne!(base.key(), with(&|s| s.seed = 4));
    assert_ne!(base.key(), with(&|s| s.settle_restitution = 0.25));
    let settled_at = |mu: f64| {
        with(&|s| {
            s.settle_friction = Some(0.2);
            s.pair.friction = mu;
        })
    };
    assert_eq!(settled_at(0.6), settled_at(0.9));
    assert_ne!(settled_at(0.6), base.key());
    assert_ne!(
        base.key(),
        with(&|s| {
            s.normal = NormalModel::HertzMindlinJkr;
            s.pair.surface_energy = 0.8;
        })
    );
}

/// While settling, the container's walls take the lower of the settle
/// friction and their own: a lower preparation friction smooths rough walls,
/// but never roughens frictionless ones (symmetry planes of a wider bed).
#[test]
fn settling_walls_take_the_lower_of_the_settle_and_wall_frictions() {
    let with = |settle: Option<f64>, wall: f64| {
        let mut s = column_spec();
        s.settle_friction = settle;
        s.wall_pair.friction = wall;
        s
    };
    assert_eq!(with(None, 0.5).settling_wall_friction(), 0.5);
    assert_eq!(with(Some(0.2), 0.5).settling_wall_friction(), 0.2);
    assert_eq!(with(Some(0.2), 0.0).settling_wall_friction(), 0.0);
    assert_eq!(with(Some(0.9), 0.5).settling_wall_friction(), 0.5);
    assert_eq!(with(Some(0.9), 0.5).settling_particle_friction(), 0.9);
    let column = cosim_dem::bed::calibration_column(&with(None, 0.5), 0.3);
    assert_eq!(column.settling_wall_friction(), 0.0);
    assert_ne!(with(None, 0.0).key(), with(None, 0.5).key());
    assert_eq!(with(Some(0.2), 0.3).key(), with(Some(0.2), 0.6).key());
}

/// Regression: the interior used to end one diameter below the *highest*
/// particle, which stands higher the more surface particles a bed has, so
/// a wider bed of the same packing measured looser (flagship, μ 0.6: 0.562
/// on a 2.4 m square, 0.555 on 3.2 m) and the target packing then made it
/// denser. On a simple cubic lattice (π/6) with a stray particle far above
/// it, the free surface and the interior packing ignore the stray.
#[test]
fn interior_packing_ignores_a_particle_standing_above_the_surface() {
    let r = 0.01;
    let spec = BedSpec {
        container_max: [0.4, 0.4, 0.7],
        fill_max: [0.4, 0.4, 0.7],
        sizes: SizeDistribution::Monodisperse { radius: r },
        ..column_spec()
    };
    let particle = |id: u32, x: f64, y: f64, z: f64| cosim_dem::bed::ParticleRecord {
        id,
        radius: r,
        position: V3::new(x, y, z),
        velocity: V3::zeros(),
        angular_velocity: V3::zeros(),
        force: V3::zeros(),
        torque: V3::zeros(),
    };
    let (side, layers) = (20, 15);
    let mut lattice = Snapshot::default();
    for k in 0..layers {
        for j in 0..side {
            for i in 0..side {
                let id = lattice.particles.len() as u32;
                let at = |n: usize| (2 * n + 1) as f64 * r;
                lattice.particles.push(particle(id, at(i), at(j), at(k)));
            }
        }
    }
    let mut stray = lattice.clone();
    stray
        .particles
        .push(particle((side * side * layers) as u32, 0.21, 0.21, 0.5));
    let (a, b) = (
        BedStats::measure(&spec, &lattice),
        BedStats::measure(&spec, &stray),
    );
    let top = 2.0 * r * layers as f64;
    assert!((a.surface_height - top).abs() < 1e-12, "{a:?}");
    assert_eq!(b.surface_height, a.surface_height);
    assert!((b.bed_height - 0.51).abs() < 1e-12, "{b:?}");
    let cubic = std::f64::consts::PI / 6.0;
    assert!(
        (a.interior_packing_fraction - cubic).abs() < 0.01,
        "{} against π/6",
        a.interior_packing_fraction
    );
    assert_eq!(b.interior_packing_fraction, a.interior_packing_fraction);
}

/// The calibration column keeps the bed's depth and particles per floor
/// area on a footprint of 12 largest diameters, and its walls carry no
/// friction while settling.
#[test]
fn the_calibration_column_keeps_the_beds_depth_on_a_narrower_footprint() {
    let spec = BedSpec {
        container_min: [-1.2, -1.2, 0.0],
        container_max: [1.2, 1.2, 1.8],
        fill_min: [-1.2, -1.2, 0.0],
        fill_max: [1.2, 1.2, 1.8],
        count: 85_500,
        ..column_spec()
    };
    let col = cosim_dem::bed::calibration_column(&spec, 0.25);
    let side = 12.0 * 2.0 * 0.011;
    for k in 0..2 {
        assert!((col.container_max[k] - col.container_min[k] - side).abs() < 1e-12);
        assert!((col.container_min[k] + 0.5 * side).abs() < 1e-12);
        assert_eq!(col.fill_min[k], col.container_min[k]);
    }
    assert_eq!(col.container_min[2], 0.0);
    assert_eq!(col.container_max[2], 1.8);
    let expected = 85_500.0 * side * side / (2.4 * 2.4);
    assert!((col.count as f64 - expected).abs() <= 0.5, "{}", col.count);
    assert_eq!(col.settle_friction, Some(0.25));
    assert_eq!(col.settle_wall_friction, Some(0.0));
    assert_eq!(col.target_packing_fraction, None);
    assert_ne!(col.key(), spec.key());
}

#[test]
fn writing_output_does_not_change_the_simulation() {
    let mut a = gas_in_box(200, 9.81, RollingModel::Cdt, true);
    let mut b = gas_in_box(200, 9.81, RollingModel::Cdt, true);
    let dir = std::env::temp_dir().join(format!("cosim-dem-vtp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut entries = Vec::new();
    for k in 0..5 {
        a.advance(100).unwrap();
        b.advance(100).unwrap();
        let name = format!("p{k}.vtp");
        cosim_dem::output::write_vtp(&b, &dir.join(&name)).unwrap();
        let _ = b.energy();
        let _ = Snapshot::from_world(&b);
        entries.push((b.time(), name));
    }
    cosim_dem::output::write_pvd(&dir.join("run.pvd"), &entries).unwrap();
    let text = std::fs::read_to_string(dir.join("p4.vtp")).unwrap();
    assert!(text.contains("NumberOfPoints=\"200\"") && text.contains("Name=\"force\""));
    assert_eq!(Snapshot::from_world(&a), Snapshot::from_world(&b));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn coupled_body_impulse_equals_particle_momentum_change() {
    let mat = soil();
    let mut w = World::new(config(1e-5, 0.0), mat, props(0.66, 0.6, 0.0));
    let id = w.add_particle(ParticleInit::at_rest(V3::new(0.005, 0.0, 0.0), 0.02));
    let shell = Material {
        shear_modulus: 45e9,
        ..mat
    };
    let start = Pose::at(V3::new(0.0, 0.0, 0.13));
    let b = w.add_body(Body::new(
        Box::new(SphereShape::new(0.1)),
        shell,
        props(0.5, 0.6, 0.01),
        BodyState::at_rest(start),
        BodyMotion::Coupled,
    ));
    // Drive the body down at 1 m/s in coupling intervals of 100 steps.
    let mut total = V3::zeros();
    let mut peak: f64 = 0.0;
    for k in 1..=40 {
        let pose = Pose::at(start.position - V3::new(0.0, 0.0, 1e-3 * k as f64));
        w.set_body_target(b, pose, V3::new(0.0, 0.0, -1.0), V3::zeros());
        w.advance(100).unwrap();
        let wr = w.body_wrench(b);
        assert!((wr.duration - 1e-3).abs() < 1e-12);
        total += V3::from(wr.impulse);
        peak = peak.max(wr.peak_force);
        assert!((wr.force[2] * wr.duration - wr.impulse[2]).abs() < 1e-12);
    }
    let i = w.index_of(id).unwrap();
    let p = w.particles.vel[i] / w.particles.inv_mass[i];
    assert!(p.norm() > 0.0 && total.norm() > 0.0);
    assert!(
        (total + p).norm() < 1e-9 * p.norm().max(1e-12) + 1e-12,
        "impulse {total} vs momentum {p}"
    );
    assert!(peak > 0.0);
    assert!((w.body(b).state.pose.position.z - (0.13 - 0.04)).abs() < 1e-12);
}

#[test]
fn prescribed_plane_pushes_particle_and_guard_reports_excessive_overlap() {
    let mut cfg = config(1e-5, 0.0);
    cfg.guard.every = 1;
    let mut w = World::new(cfg, soil(), props(0.5, 0.5, 0.0));
    w.add_particle(ParticleInit::at_rest(V3::new(0.0, 0.0, 0.03), 0.02));
    w.add_body(Body::new(
        Box::new(Plane::new(V3::zeros(), V3::z())),
        soil(),
        props(0.5, 0.5, 0.0),
        BodyState {
            linear_velocity: V3::new(0.0, 0.0, 2000.0),
            ..BodyState::at_rest(Pose::at(V3::zeros()))
        },
        BodyMotion::ConstantVelocity,
    ));
    let err = w.advance(100).unwrap_err();
    assert!(
        matches!(
            err,
            cosim_dem::stability::StabilityError::ExcessiveOverlap { .. }
        ),
        "{err}"
    );
    assert!(w
        .particles
        .pos
        .iter()
        .all(|p| p.iter().all(|x| x.is_finite())));
}
