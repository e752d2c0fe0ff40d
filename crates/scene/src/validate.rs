//! Physical and referential rules of a scene, each reported by key path.

use std::fmt;
use std::path::Path;

use crate::schema::*;

pub mod bed_capacity;
pub mod dem_ranks;
pub mod force_element_stability;
pub mod mass_properties;
pub mod motion_history;
pub mod names;
pub mod particle_templates;
pub mod sieve_curve;
pub mod step_count;
pub mod wheel;

/// One broken rule: `key: rule, got value`.
#[derive(Clone, Debug, PartialEq)]
pub struct Issue {
    pub key: String,
    pub rule: String,
}

impl fmt::Display for Issue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.key, self.rule)
    }
}

struct Checker {
    issues: Vec<Issue>,
}

impl Checker {
    fn push(&mut self, key: impl Into<String>, rule: impl Into<String>) {
        self.issues.push(Issue {
            key: key.into(),
            rule: rule.into(),
        });
    }

    /// Finite and below [`ABSURD`] in magnitude.
    fn finite(&mut self, key: &str, v: f64) -> bool {
        if !v.is_finite() {
            self.push(key, format!("must be finite, got {v}"));
            false
        } else if v.abs() > ABSURD {
            self.push(
                key,
                format!("is absurdly large ({v:e}; at most {ABSURD:e} in SI units)"),
            );
            false
        } else {
            true
        }
    }

    fn positive(&mut self, key: &str, v: f64) {
        if self.finite(key, v) && v <= 0.0 {
            self.push(key, format!("must be > 0, got {v}"));
        }
    }

    fn non_negative(&mut self, key: &str, v: f64) {
        if self.finite(key, v) && v < 0.0 {
            self.push(key, format!("must be >= 0, got {v}"));
        }
    }

    fn range(&mut self, key: &str, v: f64, lo: f64, hi: f64, what: &str) {
        if self.finite(key, v) && !(lo..=hi).contains(&v) {
            self.push(key, format!("must be {what}, got {v}"));
        }
    }

    fn below(&mut self, key: &str, v: f64, max: f64, why: &str) {
        if v.is_finite() && v.abs() > max {
            self.push(
                key,
                format!("must be at most {max:e} in magnitude ({why}), got {v}"),
            );
        }
    }

    fn vec3(&mut self, key: &str, v: &[f64; 3], max: f64, why: &str) {
        for (i, x) in v.iter().enumerate() {
            let k = format!("{key}[{i}]");
            if self.finite(&k, *x) {
                self.below(&k, *x, max, why);
            }
        }
    }
}

/// No SI input of a scene is this large: a typo, not a scene.
const ABSURD: f64 = 1e15;

/// Largest coordinate [m], speed [m/s] and similar magnitudes accepted: beyond
/// these a value is a typo, not a scene.
const MAX_LENGTH_M: f64 = 1e4;
const MAX_SPEED_M_S: f64 = 1e4;
const MAX_PARTICLES: usize = 100_000_000;

/// Least material density accepted [kg/m³]: no solid is lighter than some
/// 0.16 kg/m³ (graphene aerogel); below this a density is a unit mistake.
pub const MIN_DENSITY_KG_M3: f64 = 0.1;

/// Smallest Poisson ratio accepted: the Rayleigh-time fit the DEM's
/// time-step check uses holds for 0 ≤ ν < 0.5 (auxetic particles are outside
/// it, and at a given shear modulus their contacts are softer).
pub const MIN_POISSON: f64 = 0.0;

/// Largest Poisson ratio accepted (0.5 is incompressible: E* unbounded).
pub const MAX_POISSON: f64 = 0.4999;

/// Checks every rule; an empty list means the scene can run. `base` is the
/// folder relative paths in the scene are resolved against.
pub fn validate(scene: &Scene, base: &Path) -> Vec<Issue> {
    let mut c = Checker { issues: Vec::new() };
    if scene.name.trim().is_empty() {
        c.push("name", "must not be empty");
    } else if !scene
        .name
        .chars()
        .all(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == '-')
    {
        c.push(
            "name",
            format!(
                "may hold only letters, digits, '_' and '-', got {:?}",
                scene.name
            ),
        );
    }
    c.positive("duration", scene.duration);
    c.below("duration", scene.duration, 1e6, "seconds of simulated time");
    c.vec3("gravity", &scene.gravity, 1e3, "m/s²");

    check_coupling(&mut c, scene);
    check_materials(&mut c, scene);
    if let Some(dem) = &scene.dem {
        check_dem(&mut c, scene, dem);
    } else if scene.particles.is_some() || scene.bed.is_some() {
        c.push("dem", "particles or a bed need a [dem] section");
    }
    if let Some(mb) = &scene.multibody {
        check_multibody(&mut c, scene, mb);
    }
    check_bodies(&mut c, scene, base);
    if let Some(p) = &scene.particles {
        particle_templates::check_templates(&mut c, &p.templates, base);
    }
    if !scene.needs_dem() && !scene.needs_multibody() {
        c.push(
            "bodies",
            "a scene with no [dem] section needs at least one dynamic body",
        );
    }
    if c.issues.is_empty() && scene.coupling_steps() > 1_000_000_000 {
        c.push(
            "duration",
            format!(
                "needs {} coupling steps; at most 1e9",
                scene.coupling_steps()
            ),
        );
    }
    if scene.output.every == 0 {
        c.push("output.every", "must be >= 1, got 0");
    }
    if let Some(g) = scene.output.reference_peak_g {
        c.positive("output.reference_peak_g", g);
    }
    if let Some(k) = &scene.checkpoint {
        check_checkpoint(&mut c, k);
    }
    if let Some(e) = &scene.ensemble {
        check_ensemble(&mut c, scene, e);
    }
    if let Some(w) = &scene.wheel {
        wheel::check_wheel(&mut c, scene, w);
    }
    c.issues
}

fn check_ensemble(c: &mut Checker, scene: &Scene, e: &Ensemble) {
    if scene.bed.is_none() {
        c.push(
            "ensemble",
            "needs a [bed] section (an ensemble runs the scene once per bed.seed)",
        );
    }
    if e.seeds.is_empty() {
        c.push("ensemble.seeds", "must list at least one bed seed, got []");
    }
    for (i, &s) in e.seeds.iter().enumerate() {
        if s > MAX_BED_SEED {
            c.push(
                format!("ensemble.seeds[{i}]"),
                format!("must be a bed seed from 0 to {MAX_BED_SEED}, got {s}"),
            );
        }
    }
    if let Some((i, j)) = repeated_seed(&e.seeds) {
        c.push(
            format!("ensemble.seeds[{j}]"),
            format!(
                "seed {} is listed twice (also ensemble.seeds[{i}]); each seed is one bed realisation",
                e.seeds[j]
            ),
        );
    }
}

fn check_checkpoint(c: &mut Checker, k: &Checkpoint) {
    match (k.every_steps, k.every_seconds) {
        (None, None) => c.push(
            "checkpoint",
            "needs every_steps or every_seconds (or leave the section out)",
        ),
        (Some(0), _) => c.push("checkpoint.every_steps", "must be >= 1, got 0"),
        _ => {}
    }
    if let Some(s) = k.every_seconds {
        c.positive("checkpoint.every_seconds", s);
    }
}

fn check_coupling(c: &mut Checker, scene: &Scene) {
    let k = &scene.coupling;
    c.positive("coupling.interval", k.interval);
    c.positive("coupling.step_deadline_s", k.step_deadline_s);
    c.positive("coupling.startup_deadline_s", k.startup_deadline_s);
    if k.interface_jacobian && k.scheme == Scheme::Parallel {
        let scheme = format!("{:?}", k.scheme).to_lowercase();
        c.push(
            "coupling.interface_jacobian",
            format!(
                "needs scheme \"serial\" (the multibody side linearises the wrench about the \
                 interval the DEM side has just stepped), got \"{scheme}\""
            ),
        );
    }
    check_implicit(c, scene);
    if k.spin_us > 1_000_000 {
        c.push(
            "coupling.spin_us",
            format!("must be at most 1000000, got {}", k.spin_us),
        );
    }
    if k.interval.is_finite()
        && k.interval > 0.0
        && scene.duration.is_finite()
        && k.interval > scene.duration
    {
        c.push(
            "coupling.interval",
            format!(
                "must not exceed duration {} s, got {}",
                scene.duration, k.interval
            ),
        );
    }
}

/// Scheme `implicit`: its `[coupling.implicit]` settings, and what the
/// repeated intervals need (the built-in multibody server, which keeps an
/// in-memory copy of its state; both servers present).
fn check_implicit(c: &mut Checker, scene: &Scene) {
    let k = &scene.coupling;
    if k.scheme != Scheme::Implicit {
        if k.implicit.is_some() {
            let scheme = format!("{:?}", k.scheme).to_lowercase();
            c.push(
                "coupling.implicit",
                format!("applies to scheme \"implicit\" only, got scheme \"{scheme}\""),
            );
        }
        return;
    }
    let s = k.implicit_settings();
    if c.finite("coupling.implicit.relaxation", s.relaxation)
        && !(s.relaxation > 0.0 && s.relaxation <= 1.0)
    {
        c.push(
            "coupling.implicit.relaxation",
            format!("must be in (0, 1], got {}", s.relaxation),
        );
    }
    c.positive("coupling.implicit.tolerance", s.tolerance);
    if !(1..=1000).contains(&s.max_iterations) {
        c.push(
            "coupling.implicit.max_iterations",
            format!("must be 1 to 1000, got {}", s.max_iterations),
        );
    }
    if s.reuse_intervals > 100 {
        c.push(
            "coupling.implicit.reuse_intervals",
            format!("must be at most 100, got {}", s.reuse_intervals),
        );
    }
    if k.interface_jacobian {
        c.push(
            "coupling.interface_jacobian",
            "needs scheme \"serial\"; scheme \"implicit\" iterates the wrench itself",
        );
    }
    if scene
        .multibody
        .as_ref()
        .is_some_and(|m| m.command.is_some())
    {
        c.push(
            "coupling.scheme",
            "\"implicit\" repeats intervals from an in-memory copy of each server's state, \
             which the built-in multibody server keeps; a solver of `multibody.command` is not \
             asked to: use scheme \"serial\" or remove multibody.command",
        );
    }
    if scene.checkpoint.is_some() {
        c.push(
            "checkpoint",
            "not with scheme \"implicit\": the acceleration's history of earlier intervals \
             is not checkpointed, so a resumed run would not continue as the first one",
        );
    }
    if !(scene.needs_dem() && scene.needs_multibody()) {
        c.push(
            "coupling.scheme",
            "\"implicit\" iterates between the DEM and multibody sides and needs both \
             (a [dem] section and a dynamic body)",
        );
    }
    if scene
        .particles
        .as_ref()
        .is_some_and(|p| !p.templates.is_empty())
    {
        c.push(
            "particles.templates",
            "not with scheme \"implicit\" yet: a world of clumps keeps no copy of its state \
             to repeat an interval from; use scheme \"serial\" or spheres",
        );
    }
    if scene.dem.as_ref().is_some_and(|d| d.ranks > 1) {
        c.push(
            "dem.ranks",
            "not with scheme \"implicit\" yet: several DEM ranks keep no copy of their state \
             to repeat an interval from; set dem.ranks = 1 or use scheme \"serial\"",
        );
    }
}

fn check_materials(c: &mut Checker, scene: &Scene) {
    for (i, m) in scene.materials.iter().enumerate() {
        let key = |f: &str| format!("materials[{i}].{f}");
        if scene.materials[..i].iter().any(|o| o.name == m.name) {
            c.push(key("name"), format!("duplicate material name {:?}", m.name));
        }
        c.positive(&key("density"), m.density);
        c.below(&key("density"), m.density, 1e6, "kg/m³");
        if m.density.is_finite() && m.density > 0.0 && m.density < MIN_DENSITY_KG_M3 {
            c.push(
                key("density"),
                format!(
                    "must be at least {MIN_DENSITY_KG_M3} kg/m³ (no solid is lighter than \
                     graphene aerogel, 0.16 kg/m³: a smaller value is a unit mistake), got {:e}",
                    m.density
                ),
            );
        }
        c.positive(&key("shear_modulus"), m.shear_modulus);
        c.below(&key("shear_modulus"), m.shear_modulus, 1e13, "Pa");
        c.range(
            &key("poisson"),
            m.poisson,
            MIN_POISSON,
            MAX_POISSON,
            &format!(
                "in [{MIN_POISSON}, {MAX_POISSON}] (the DEM's time-step check rests on the \
                 Rayleigh time πR√(ρ/G)/(0.1631ν + 0.8766), a fit for 0 ≤ ν < 0.5; below 0 a \
                 contact at the same shear modulus softens, E* = G/(1 − ν), and -0.99 stopped \
                 the small scene at step 1750 with overlap 0.502)"
            ),
        );
    }
    for (i, it) in scene.interactions.iter().enumerate() {
        let key = |f: &str| format!("interactions[{i}].{f}");
        for (j, name) in it.materials.iter().enumerate() {
            if scene.material(name).is_none() {
                c.push(
                    format!("interactions[{i}].materials[{j}]"),
                    format!("unknown material {name:?}"),
                );
            }
        }
        if c.finite(&key("restitution"), it.restitution)
            && !(it.restitution > 0.0 && it.restitution <= 1.0)
        {
            c.push(
                key("restitution"),
                format!("must be in (0, 1], got {}", it.restitution),
            );
        }
        c.non_negative(&key("friction"), it.friction);
        c.below(&key("friction"), it.friction, 100.0, "Coulomb coefficient");
        c.non_negative(&key("rolling_friction"), it.rolling_friction);
        c.below(
            &key("rolling_friction"),
            it.rolling_friction,
            100.0,
            "rolling coefficient",
        );
        c.non_negative(&key("surface_energy"), it.surface_energy);
        c.below(&key("surface_energy"), it.surface_energy, 1e6, "J/m²");
    }
}

fn check_dem(c: &mut Checker, scene: &Scene, dem: &Dem) {
    c.positive("dem.dt", dem.dt);
    step_count::check_step_count(c, scene, dem);
    dem_ranks::check_dem_ranks(c, scene, dem);
    if dem.threads == 0 || dem.threads > 1024 {
        c.push(
            "dem.threads",
            format!("must be in 1..=1024, got {}", dem.threads),
        );
    }
    c.range(
        "dem.skin_fraction",
        dem.skin_fraction,
        0.01,
        2.0,
        "in [0.01, 2]",
    );
    c.range(
        "dem.overlap_limit_fraction",
        dem.overlap_limit_fraction,
        0.01,
        2.0,
        "in [0.01, 2]",
    );
    c.range(
        "dem.stability_factor",
        dem.stability_factor,
        0.01,
        10.0,
        "in [0.01, 10]",
    );
    if let Some(s) = dem.snapshot_interval {
        c.positive("dem.snapshot_interval", s);
    }
    if dem.contact_model == ContactModel::Linear {
        match &dem.linear {
            None => c.push(
                "dem.linear",
                "contact_model = \"linear\" needs dem.linear = { kn, kt }",
            ),
            Some(l) => {
                c.positive("dem.linear.kn", l.kn);
                c.positive("dem.linear.kt", l.kt);
            }
        }
    }
    let k = &scene.coupling;
    if dem.dt.is_finite()
        && dem.dt > 0.0
        && k.interval.is_finite()
        && k.interval > 0.0
        && scene.dem_steps_per_interval().is_none()
    {
        c.push(
            "coupling.interval",
            format!(
                "must be a whole multiple of dem.dt = {} s, got {} s ({} steps)",
                dem.dt,
                k.interval,
                k.interval / dem.dt
            ),
        );
    }
    match &scene.particles {
        None => c.push("particles", "a [dem] scene needs a [particles] section"),
        Some(p) => {
            if scene.material(&p.material).is_none() {
                c.push(
                    "particles.material",
                    format!("unknown material {:?}", p.material),
                );
            } else if scene.interaction(&p.material, &p.material).is_none() {
                c.push(
                    "interactions",
                    format!(
                        "no interaction for the particle pair [{:?}, {:?}]",
                        p.material, p.material
                    ),
                );
            }
            check_size(c, &p.size);
        }
    }
    match &scene.bed {
        None => c.push("bed", "a [dem] scene needs a [bed] section"),
        Some(b) => {
            c.vec3("bed.container_min", &b.container_min, MAX_LENGTH_M, "m");
            c.vec3("bed.container_max", &b.container_max, MAX_LENGTH_M, "m");
            for i in 0..3 {
                if b.container_max[i] <= b.container_min[i] {
                    c.push(
                        format!("bed.container_max[{i}]"),
                        format!(
                            "must exceed container_min[{i}] = {}, got {}",
                            b.container_min[i], b.container_max[i]
                        ),
                    );
                }
            }
            if b.count == 0 || b.count > MAX_PARTICLES {
                c.push(
                    "bed.count",
                    format!("must be in 1..={MAX_PARTICLES}, got {}", b.count),
                );
            } else if let Some(p) = scene
                .particles
                .as_ref()
                .filter(|p| size_is_accepted(&p.size))
            {
                bed_capacity::check_bed_capacity(c, b, &p.size);
            }
            c.positive("bed.settle_ke_per_particle", b.settle_ke_per_particle);
            if c.finite("bed.settle_restitution", b.settle_restitution)
                && !(b.settle_restitution > 0.0 && b.settle_restitution <= 1.0)
            {
                c.push(
                    "bed.settle_restitution",
                    format!("must be in (0, 1], got {}", b.settle_restitution),
                );
            }
            if let Some(mu) = b.settle_friction {
                if c.finite("bed.settle_friction", mu) && !(0.0..=10.0).contains(&mu) {
                    c.push(
                        "bed.settle_friction",
                        format!("must be in [0, 10], got {mu}"),
                    );
                }
            }
            if let Some([lo, hi]) = b.run_footprint {
                for k in 0..2 {
                    let axis = ["x", "y"][k];
                    if c.finite(&format!("bed.run_footprint[0][{k}]"), lo[k])
                        && c.finite(&format!("bed.run_footprint[1][{k}]"), hi[k])
                        && !(b.container_min[k] <= lo[k]
                            && lo[k] < hi[k]
                            && hi[k] <= b.container_max[k])
                    {
                        c.push(
                            "bed.run_footprint",
                            format!(
                                "{axis} range [{}, {}] must be non-empty and inside the container's [{}, {}]",
                                lo[k], hi[k], b.container_min[k], b.container_max[k]
                            ),
                        );
                    }
                }
            }
            if let Some(mu) = b.wall_friction {
                if c.finite("bed.wall_friction", mu) && !(0.0..=10.0).contains(&mu) {
                    c.push("bed.wall_friction", format!("must be in [0, 10], got {mu}"));
                }
            }
            if let Some(phi) = b.target_packing_fraction {
                if c.finite("bed.target_packing_fraction", phi) && !(0.3..=0.74).contains(&phi) {
                    c.push(
                        "bed.target_packing_fraction",
                        format!(
                            "must be in [0.3, 0.74] (random loose packing of spheres is ≈0.55, \
                             random close ≈0.64), got {phi}"
                        ),
                    );
                }
                if b.settle_friction.is_some() {
                    c.push(
                        "bed.target_packing_fraction",
                        "cannot be combined with bed.settle_friction: the target sets the \
                         settle friction; remove one of them",
                    );
                }
            }
            if let Some(p) = scene
                .particles
                .as_ref()
                .filter(|p| size_is_accepted(&p.size))
            {
                if let Some(r) = max_radius(&p.size) {
                    let width = (0..3)
                        .map(|i| b.container_max[i] - b.container_min[i])
                        .fold(f64::INFINITY, f64::min);
                    if width.is_finite() && width < 4.0 * r {
                        c.push(
                            "bed.container_max",
                            format!(
                                "container narrower than 4 particle radii ({width} m < {} m)",
                                4.0 * r
                            ),
                        );
                    }
                }
            }
        }
    }
}

fn check_size(c: &mut Checker, size: &SizeDistribution) {
    match size {
        SizeDistribution::Mono { radius } => {
            c.positive("particles.size.radius", *radius);
            c.below("particles.size.radius", *radius, 10.0, "m");
        }
        SizeDistribution::Uniform { min, max } => {
            c.positive("particles.size.min", *min);
            c.positive("particles.size.max", *max);
            if min > max {
                c.push(
                    "particles.size.max",
                    format!("must be >= min = {min}, got {max}"),
                );
            }
        }
        SizeDistribution::Discrete { radii, fractions } => {
            if radii.is_empty() {
                c.push("particles.size.radii", "must not be empty");
            }
            if radii.len() != fractions.len() {
                c.push(
                    "particles.size.fractions",
                    format!(
                        "needs one fraction per radius ({}), got {}",
                        radii.len(),
                        fractions.len()
                    ),
                );
            }
            for (i, r) in radii.iter().enumerate() {
                c.positive(&format!("particles.size.radii[{i}]"), *r);
            }
            for (i, f) in fractions.iter().enumerate() {
                c.non_negative(&format!("particles.size.fractions[{i}]"), *f);
            }
            let sum: f64 = fractions.iter().sum();
            if sum.is_finite() && (sum - 1.0).abs() > 1e-6 {
                c.push(
                    "particles.size.fractions",
                    format!("must sum to 1, got {sum}"),
                );
            }
        }
        SizeDistribution::Sieve {
            sizes,
            passing,
            cutoff,
            scale_fines,
        } => sieve_curve::check_sieve_curve(c, sizes, passing, *cutoff, *scale_fines),
    }
}

/// Whether [`check_size`] accepts the distribution. The checks derived from
/// the sizes (bed capacity, container width, bed top) run only then: on a
/// refused distribution they would quote sizes the run never uses.
fn size_is_accepted(size: &SizeDistribution) -> bool {
    let mut scratch = Checker { issues: Vec::new() };
    check_size(&mut scratch, size);
    scratch.issues.is_empty()
}

/// Smallest particle radius of a distribution \[m\].
pub fn min_radius(size: &SizeDistribution) -> Option<f64> {
    let r = match size {
        SizeDistribution::Mono { radius } => *radius,
        SizeDistribution::Uniform { min, .. } => *min,
        SizeDistribution::Discrete { radii, .. } => radii.iter().copied().fold(f64::NAN, f64::min),
        SizeDistribution::Sieve {
            cutoff,
            scale_fines,
            ..
        } => 0.5 * scale_fines.map_or(*cutoff, |s| s.max(*cutoff)),
    };
    (r.is_finite() && r > 0.0).then_some(r)
}

/// Largest particle radius of a distribution \[m\].
pub fn max_radius(size: &SizeDistribution) -> Option<f64> {
    let r = match size {
        SizeDistribution::Mono { radius } => *radius,
        SizeDistribution::Uniform { max, .. } => *max,
        SizeDistribution::Discrete { radii, .. } => radii.iter().copied().fold(f64::NAN, f64::max),
        SizeDistribution::Sieve { sizes, .. } => 0.5 * sizes.last().copied().unwrap_or(f64::NAN),
    };
    (r.is_finite() && r > 0.0).then_some(r)
}

fn check_multibody(c: &mut Checker, scene: &Scene, mb: &Multibody) {
    c.non_negative("multibody.emulated_call_cost_s", mb.emulated_call_cost_s);
    c.below(
        "multibody.emulated_call_cost_s",
        mb.emulated_call_cost_s,
        10.0,
        "s per interval",
    );
    if mb.emulated_call_cost_s > 0.0 && mb.command.is_some() {
        c.push(
            "multibody.emulated_call_cost_s",
            "is a setting of the built-in multibody server; multibody.command is set",
        );
    }
    if let Some(cmd) = &mb.command {
        if cmd.is_empty() || cmd[0].trim().is_empty() {
            c.push(
                "multibody.command",
                "must name a program, got an empty list",
            );
        }
    }
    if let Some(dir) = &mb.working_dir {
        let path = std::path::Path::new(dir);
        if mb.command.is_none() {
            c.push(
                "multibody.working_dir",
                "is the directory of `multibody.command`, which is not set",
            );
        } else if path.is_absolute() && !path.is_dir() {
            c.push(
                "multibody.working_dir",
                format!("{dir:?} is not a directory"),
            );
        }
    }
    if mb.substeps == 0 || mb.substeps > 100_000 {
        c.push(
            "multibody.substeps",
            format!("must be in 1..=100000, got {}", mb.substeps),
        );
    }
    let known = |n: &str| n == "ground" || scene.bodies.iter().any(|b| b.name == n);
    for (i, j) in mb.joints.iter().enumerate() {
        for (f, n) in [("body_a", &j.body_a), ("body_b", &j.body_b)] {
            if !known(n) {
                c.push(
                    format!("multibody.joints[{i}].{f}"),
                    format!("unknown body {n:?}"),
                );
            }
        }
        if j.body_a == j.body_b {
            c.push(
                format!("multibody.joints[{i}].body_b"),
                format!("must differ from body_a {:?}", j.body_a),
            );
        }
        c.vec3(
            &format!("multibody.joints[{i}].point"),
            &j.point,
            MAX_LENGTH_M,
            "m",
        );
        c.vec3(
            &format!("multibody.joints[{i}].axis"),
            &j.axis,
            1e6,
            "direction",
        );
        let n = j.axis.iter().map(|x| x * x).sum::<f64>().sqrt();
        if n.is_finite() && n < 1e-12 {
            c.push(
                format!("multibody.joints[{i}].axis"),
                "must not be the zero vector",
            );
        }
        if let Some([lo, hi]) = j.limits {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                c.push(
                    format!("multibody.joints[{i}].limits"),
                    format!("must be finite with lower < upper, got [{lo}, {hi}]"),
                );
            }
        }
    }
    for (i, r) in mb.rotational_springs.iter().enumerate() {
        let key = |f: &str| format!("multibody.rotational_springs[{i}].{f}");
        names::check_csv_name(c, &key("name"), &r.name);
        for (f, n) in [("body_a", &r.body_a), ("body_b", &r.body_b)] {
            if !known(n) {
                c.push(key(f), format!("unknown body {n:?}"));
            }
        }
        c.vec3(&key("axis"), &r.axis, 1e6, "direction");
        if r.axis.iter().all(|x| *x == 0.0) {
            c.push(key("axis"), "must not be the zero vector");
        }
        c.non_negative(&key("stiffness"), r.stiffness);
        c.non_negative(&key("damping"), r.damping);
        c.finite(&key("free_angle"), r.free_angle);
    }
    for (i, b) in mb.bushings.iter().enumerate() {
        let key = |f: &str| format!("multibody.bushings[{i}].{f}");
        names::check_csv_name(c, &key("name"), &b.name);
        for (f, n) in [("body_a", &b.body_a), ("body_b", &b.body_b)] {
            if !known(n) {
                c.push(key(f), format!("unknown body {n:?}"));
            }
        }
        c.vec3(&key("point"), &b.point, MAX_LENGTH_M, "m");
        for (f, v) in [
            ("stiffness", &b.stiffness),
            ("damping", &b.damping),
            ("rotational_stiffness", &b.rotational_stiffness),
            ("rotational_damping", &b.rotational_damping),
        ] {
            for (j, x) in v.iter().enumerate() {
                c.non_negative(&format!("multibody.bushings[{i}].{f}[{j}]"), *x);
            }
        }
    }
    for (i, d) in mb.drivers.iter().enumerate() {
        let key = |f: &str| format!("multibody.drivers[{i}].{f}");
        names::check_csv_name(c, &key("name"), &d.name);
        match mb.joints.get(d.joint) {
            None => c.push(
                key("joint"),
                format!("no joint {} (there are {})", d.joint, mb.joints.len()),
            ),
            Some(j) => {
                let ok = match d.coordinate {
                    DrivenCoordinate::Angle => {
                        matches!(j.kind, JointKind::Revolute | JointKind::Cylindrical)
                    }
                    DrivenCoordinate::Slide => {
                        matches!(j.kind, JointKind::Prismatic | JointKind::Cylindrical)
                    }
                };
                if !ok {
                    c.push(
                        key("coordinate"),
                        format!("a {:?} joint has no {:?} coordinate", j.kind, d.coordinate),
                    );
                }
            }
        }
        for (j, x) in d.coefficients.iter().enumerate() {
            c.finite(&format!("multibody.drivers[{i}].coefficients[{j}]"), *x);
        }
        c.finite(&key("amplitude"), d.amplitude);
        c.finite(&key("omega"), d.omega);
        c.finite(&key("phase"), d.phase);
    }
    for (i, s) in mb.springs.iter().enumerate() {
        let key = |f: &str| format!("multibody.springs[{i}].{f}");
        names::check_csv_name(c, &key("name"), &s.name);
        for (f, n) in [("body_a", &s.body_a), ("body_b", &s.body_b)] {
            if !known(n) {
                c.push(key(f), format!("unknown body {n:?}"));
            }
        }
        c.vec3(&key("point_a"), &s.point_a, MAX_LENGTH_M, "m");
        c.vec3(&key("point_b"), &s.point_b, MAX_LENGTH_M, "m");
        c.non_negative(&key("stiffness"), s.stiffness);
        c.non_negative(&key("damping"), s.damping);
        c.finite(&key("actuator_force"), s.actuator_force);
        if let Some(l0) = s.free_length {
            c.non_negative(&key("free_length"), l0);
        }
    }
    force_element_stability::check_force_element_stability(c, scene, mb);
}

fn check_bodies(c: &mut Checker, scene: &Scene, base: &Path) {
    for (i, b) in scene.bodies.iter().enumerate() {
        let key = |f: &str| format!("bodies[{i}].{f}");
        if b.name.is_empty() || b.name == "ground" {
            c.push(
                key("name"),
                format!("must be non-empty and not \"ground\", got {:?}", b.name),
            );
        }
        if scene.bodies[..i].iter().any(|o| o.name == b.name) {
            c.push(key("name"), format!("duplicate body name {:?}", b.name));
        }
        names::check_csv_name(c, &key("name"), &b.name);
        c.positive(&key("mass"), b.mass);
        c.below(&key("mass"), b.mass, 1e12, "kg");
        for (j, v) in b.inertia.iter().enumerate() {
            c.positive(&format!("bodies[{i}].inertia[{j}]"), *v);
        }
        let [a, bb, cc] = b.inertia;
        if a > 0.0
            && bb > 0.0
            && cc > 0.0
            && (a + bb < cc * (1.0 - 1e-9)
                || a + cc < bb * (1.0 - 1e-9)
                || bb + cc < a * (1.0 - 1e-9))
        {
            c.push(key("inertia"), format!("violates the triangle inequality (each moment <= sum of the other two), got {:?}", b.inertia));
        }
        mass_properties::check_mass_properties(c, scene, i, b);
        for (j, v) in b.inertia_products.iter().enumerate() {
            c.finite(&format!("bodies[{i}].inertia_products[{j}]"), *v);
        }
        c.vec3(&key("com_offset"), &b.com_offset, MAX_LENGTH_M, "m");
        c.vec3(&key("position"), &b.position, MAX_LENGTH_M, "m");
        c.vec3(&key("velocity"), &b.velocity, MAX_SPEED_M_S, "m/s");
        c.vec3(&key("angular_velocity"), &b.angular_velocity, 1e5, "rad/s");
        let qn = b.orientation.iter().map(|x| x * x).sum::<f64>().sqrt();
        if !qn.is_finite() || (qn - 1.0).abs() > 1e-6 {
            c.push(
                key("orientation"),
                format!("must be a unit quaternion (w, x, y, z), got norm {qn}"),
            );
        }
        if let Some(shape) = &b.shape {
            match &b.material {
                None => c.push(key("material"), "a body with a shape needs a material"),
                Some(m) => {
                    if scene.material(m).is_none() {
                        c.push(key("material"), format!("unknown material {m:?}"));
                    } else if let Some(p) = &scene.particles {
                        if scene.interaction(&p.material, m).is_none() {
                            c.push("interactions", format!("no interaction for the pair [{:?}, {m:?}] (particles–bodies[{i}])", p.material));
                        }
                    }
                }
            }
            check_shape(c, i, shape, base);
        }
        if let Motion::Prescribed {
            velocity_csv: Some(p),
            ..
        } = &b.motion
        {
            if !base.join(p).is_file() {
                c.push(
                    key("motion.velocity_csv"),
                    format!("file {p:?} not found (relative to the scene file)"),
                );
            }
        }
        motion_history::check_motion_history(c, i, &b.motion);
        if b.motion == Motion::Dynamic
            && scene.needs_dem()
            && b.shape.is_none()
            && scene.multibody.is_none()
        {
            c.push(
                key("shape"),
                "a dynamic body in a DEM scene without [multibody] needs a shape",
            );
        }
    }
    check_initial_overlap(c, scene);
}

fn check_shape(c: &mut Checker, i: usize, shape: &Shape, base: &Path) {
    let key = |f: &str| format!("bodies[{i}].shape.{f}");
    match shape {
        Shape::Sphere { radius } | Shape::HemisphericalShell { radius } => {
            c.positive(&key("radius"), *radius);
            c.below(&key("radius"), *radius, MAX_LENGTH_M, "m");
        }
        Shape::Cylinder {
            radius,
            half_height,
        } => {
            c.positive(&key("radius"), *radius);
            c.positive(&key("half_height"), *half_height);
        }
        Shape::Mesh {
            path,
            scale,
            crease_angle,
        } => {
            c.positive(&key("scale"), *scale);
            if let Some(a) = *crease_angle {
                let k = key("crease_angle");
                if c.finite(&k, a) && !(0.0..std::f64::consts::FRAC_PI_2).contains(&a) {
                    c.push(k, format!("must lie in [0, π/2) rad, got {a}"));
                }
            }
            if !base.join(path).is_file() {
                c.push(
                    key("path"),
                    format!("file {path:?} not found (relative to the scene file)"),
                );
            }
        }
    }
}

/// Bounding radius of a body shape \[m\].
pub fn shape_radius(shape: &Shape) -> Option<f64> {
    match shape {
        Shape::Sphere { radius } | Shape::HemisphericalShell { radius } => Some(*radius),
        Shape::Cylinder {
            radius,
            half_height,
        } => Some(radius.hypot(*half_height)),
        Shape::Mesh { .. } => None,
    }
}

/// Bodies whose bounding spheres overlap at t = 0, or which start inside the
/// bed's fill, are refused: the first contact force would be arbitrary.
fn check_initial_overlap(c: &mut Checker, scene: &Scene) {
    let shaped: Vec<(usize, &Body, f64)> = scene
        .bodies
        .iter()
        .enumerate()
        .filter_map(|(i, b)| Some((i, b, shape_radius(b.shape.as_ref()?)?)))
        .collect();
    for (n, (i, a, ra)) in shaped.iter().enumerate() {
        for (j, b, rb) in &shaped[..n] {
            let d = (0..3)
                .map(|k| (a.position[k] - b.position[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            let joined = scene.multibody.as_ref().is_some_and(|m| {
                m.joints.iter().any(|jt| {
                    (jt.body_a == a.name && jt.body_b == b.name)
                        || (jt.body_a == b.name && jt.body_b == a.name)
                })
            });
            if d.is_finite() && d < ra + rb && !joined {
                c.push(
                    format!("bodies[{i}].position"),
                    format!("body {:?} overlaps body {:?} (bodies[{j}]) at t = 0: centres {d:.4} m apart < {:.4} m", a.name, b.name, ra + rb),
                );
            }
        }
    }
    let (Some(bed), Some(p)) = (&scene.bed, &scene.particles) else {
        return;
    };
    if !size_is_accepted(&p.size) {
        return;
    }
    let Some(r) = min_radius(&p.size) else { return };
    let Some(bed_top) = lowest_bed_top(bed, r) else {
        return;
    };
    for (i, b, rb) in &shaped {
        let lowest = b.position[2] - rb;
        if lowest.is_finite() && lowest < bed_top {
            let inside_xy = (0..2).all(|k| {
                b.position[k] > bed.container_min[k] - rb
                    && b.position[k] < bed.container_max[k] + rb
            });
            if inside_xy {
                c.push(
                    format!("bodies[{i}].position"),
                    format!(
                        "body {:?} starts inside the bed: its lowest point z = {lowest:.4} m is below the expected bed top z = {bed_top:.4} m",
                        b.name
                    ),
                );
            }
        }
    }
}

/// Lowest possible top of the settled bed \[m\]: all particles at the smallest
/// radius, packed at random close packing (0.64).
pub fn lowest_bed_top(bed: &Bed, min_radius: f64) -> Option<f64> {
    let area = (bed.container_max[0] - bed.container_min[0])
        * (bed.container_max[1] - bed.container_min[1]);
    if area.is_nan() || area <= 0.0 {
        return None;
    }
    let solids = bed.count as f64 * 4.0 / 3.0 * std::f64::consts::PI * min_radius.powi(3);
    Some(bed.container_min[2] + solids / (area * 0.64))
}
