//! Stepping benchmark used by `cosim bench dem`: a settled bed of spheres
//! (R 20 mm, ρ 2203 kg/m³, G 1.538 MPa, ν 0.3, e 0.66, μ 0.6, μr 0.25,
//! Hertz–Mindlin + tangential history + CDT rolling, Δt 5e-5 s) in a box,
//! stepped under gravity. Only the stepping is timed; the bed comes from
//! the cache (generated on first use).

use crate::bed::{generate_or_load, BedError, BedSpec, SizeDistribution};
use crate::coordination::coordination_number;
use crate::material::{Material, PairProperties};
use crate::world::{NormalModel, RollingModel};
use std::path::Path;
use std::time::Instant;

/// Result of [`run`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BenchResult {
    /// Wall time per particle per step \[µs\].
    pub us_per_particle_step: f64,
    /// Particles.
    pub particles: usize,
    /// Rayon threads.
    pub threads: usize,
    /// Steps timed.
    pub steps: usize,
    /// Memory held by particle and pair arrays per particle \[B\].
    pub bytes_per_particle: f64,
    /// Active contacts per particle at the end.
    pub contacts_per_particle: f64,
    /// Share of the timed wall time spent in neighbour rebuilds.
    pub rebuild_share: f64,
    /// Groups of steps swept together (wavefront) completed and rolled
    /// back during the timed steps.
    pub wavefront_groups: (u64, u64),
    /// Neighbour-list rebuilds during the timed steps.
    pub rebuilds: u64,
    /// Verlet skin \[m\].
    pub skin: f64,
    /// Particle–particle contacts per particle at the end, each counted at
    /// both particles ([`coordination_number`]): the rule LIGGGHTS'
    /// `compute contact/atom` counts by.
    pub coordination_number: f64,
}

/// The seed-paper soil bed spec for `particles` spheres.
pub fn bench_spec(particles: usize) -> BedSpec {
    let r = 0.02;
    let soil = Material {
        density: 2203.0,
        shear_modulus: 1.538e6,
        poisson: 0.3,
    };
    let pair = PairProperties {
        restitution: 0.66,
        friction: 0.6,
        rolling_friction: 0.25,
        surface_energy: 0.0,
    };
    // A square box whose insertion slab, at the generator's solid fraction
    // of 0.35, is 0.9 m tall whatever the count (the bed settles to about
    // 0.55 m, the flagship's depth), so settling takes about the same number
    // of steps at every size and the cost per particle-step is comparable.
    let vol = particles as f64 * 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    let fill_h = 0.9;
    let side = ((vol / (0.35 * fill_h)).sqrt() + 2.0 * r).max(8.0 * r);
    BedSpec {
        container_min: [0.0, 0.0, 0.0],
        container_max: [side, side, fill_h + 0.15],
        fill_min: [0.0, 0.0, 0.0],
        fill_max: [side, side, fill_h + 0.05],
        count: particles,
        sizes: SizeDistribution::Monodisperse { radius: r },
        material: soil,
        pair,
        wall_material: soil,
        wall_pair: pair,
        normal: NormalModel::HertzMindlin,
        rolling: RollingModel::Cdt,
        gravity: 9.81,
        dt: 5e-5,
        seed: 1,
        settle_restitution: 0.3,
        settle_friction: None,
        settle_wall_friction: None,
        target_packing_fraction: None,
        ke_per_particle_threshold: 1e-7,
        max_settle_steps: 200_000,
        clumps: None,
    }
}

/// Settles (or loads) a bed of `particles`, then times `steps` steps on a
/// pool of `threads` rayon threads, in wavefront groups of `group_steps`
/// (`None`: the world's default, see `World::set_wavefront_steps`). With
/// no particle or no step the per-particle figures are NaN (`cosim bench
/// dem` refuses both).
pub fn run(
    particles: usize,
    threads: usize,
    steps: usize,
    group_steps: Option<usize>,
    cache_dir: &Path,
) -> Result<BenchResult, BedError> {
    let bed = generate_or_load(&bench_spec(particles), cache_dir)?;
    let mut w = bed.world();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| BedError::Format(e.to_string()))?;
    w.set_wavefront_steps(group_steps);
    pool.install(|| w.advance(1))?;
    let r0 = w.rebuild_seconds();
    let g0 = w.wavefront_groups();
    let rebuilds0 = w.diagnostics().rebuilds;
    let t0 = Instant::now();
    pool.install(|| w.advance(steps))?;
    let secs = t0.elapsed().as_secs_f64();
    let n = w.particles.len();
    Ok(BenchResult {
        us_per_particle_step: secs * 1e6 / (n as f64 * steps as f64),
        particles: n,
        threads: threads.max(1),
        steps,
        bytes_per_particle: w.memory_bytes() as f64 / n as f64,
        contacts_per_particle: w.diagnostics().active_contacts as f64 / n as f64,
        rebuild_share: (w.rebuild_seconds() - r0) / secs,
        wavefront_groups: {
            let g = w.wavefront_groups();
            (g.0 - g0.0, g.1 - g0.1)
        },
        rebuilds: w.diagnostics().rebuilds - rebuilds0,
        skin: w.skin(),
        coordination_number: coordination_number(&w.particles.pos, &w.particles.radius),
    })
}
