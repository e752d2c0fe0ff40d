#![allow(dead_code)]
use cosim_dem::bed::{BedSpec, SizeDistribution};
use cosim_dem::geometry::Plane;
use cosim_dem::rng::Rng;
use cosim_dem::{
    Body, BodyMotion, BodyState, Material, NormalModel, PairProperties, Pose, RollingModel, World,
    WorldConfig,
};
use nalgebra::Vector3;

pub type V3 = Vector3<f64>;

pub fn props(e: f64, mu: f64, mu_r: f64) -> PairProperties {
    PairProperties {
        restitution: e,
        friction: mu,
        rolling_friction: mu_r,
        surface_energy: 0.0,
    }
}

/// The seed paper's soil (Table 1): ρ 2203 kg/m³, G 1.538 MPa, ν 0.3.
pub fn soil() -> Material {
    Material {
        density: 2203.0,
        shear_modulus: 1.538e6,
        poisson: 0.3,
    }
}

/// A material stiff enough to act as a rigid plane (E* → E_p/(1−ν_p²)).
pub fn rigid() -> Material {
    Material::from_youngs(1e30, 0.3, 1e4)
}

pub fn floor(world: &mut World, mat: Material, pair: PairProperties) -> cosim_dem::BodyId {
    world.add_body(Body::new(
        Box::new(Plane::new(V3::zeros(), V3::z())),
        mat,
        pair,
        BodyState::at_rest(Pose::at(V3::zeros())),
        BodyMotion::Static,
    ))
}

pub fn config(dt: f64, gravity: f64) -> WorldConfig {
    WorldConfig {
        dt,
        gravity: [0.0, 0.0, -gravity],
        ..Default::default()
    }
}

pub fn rel(a: f64, b: f64) -> f64 {
    ((a - b) / b).abs()
}

/// Draws centres uniformly in the box [lo, hi] [m] until `n` of them lie
/// more than 2`r` apart, calling `add` with the same generator for each
/// accepted centre (so a caller may draw its velocities in between).
pub fn place_apart(
    rng: &mut Rng,
    n: usize,
    r: f64,
    lo: V3,
    hi: V3,
    mut add: impl FnMut(&mut Rng, V3),
) {
    let mut placed: Vec<V3> = Vec::new();
    while placed.len() < n {
        let p = V3::new(
            rng.range(lo.x, hi.x),
            rng.range(lo.y, hi.y),
            rng.range(lo.z, hi.z),
        );
        if placed.iter().all(|q| (q - p).norm() > 2.0 * r) {
            placed.push(p);
            add(rng, p);
        }
    }
}

/// A column of 300 spheres of radius 9–11 mm in a 12 cm square box with
/// frictionless walls, on [`soil_bed`]'s other settings.
pub fn column_spec() -> BedSpec {
    BedSpec {
        container_max: [0.12, 0.12, 0.7],
        fill_max: [0.12, 0.12, 0.6],
        count: 300,
        sizes: SizeDistribution::Uniform {
            min: 0.009,
            max: 0.011,
        },
        wall_pair: props(0.5, 0.0, 0.0),
        seed: 3,
        ..soil_bed()
    }
}

/// The test beds' common settings: 40 spheres of 6 mm of the soil material
/// in a 6 cm box, Hertz–Mindlin with CDT rolling, Δt 5e-5 s, settled to
/// 2e-8 J per particle. Tests change the fields they are about.
pub fn soil_bed() -> BedSpec {
    BedSpec {
        container_min: [0.0, 0.0, 0.0],
        container_max: [0.06, 0.06, 0.12],
        fill_min: [0.0, 0.0, 0.0],
        fill_max: [0.06, 0.06, 0.1],
        count: 40,
        sizes: SizeDistribution::Monodisperse { radius: 0.006 },
        material: soil(),
        pair: props(0.66, 0.6, 0.25),
        wall_material: soil(),
        wall_pair: props(0.5, 0.4, 0.0),
        normal: NormalModel::HertzMindlin,
        rolling: RollingModel::Cdt,
        gravity: 9.81,
        dt: 5e-5,
        seed: 5,
        settle_restitution: 0.2,
        settle_friction: None,
        settle_wall_friction: None,
        target_packing_fraction: None,
        ke_per_particle_threshold: 2e-8,
        max_settle_steps: 100_000,
        clumps: None,
    }
}
