//! The deepest overlap of a free collision at the impact speed, against
//! `dem.overlap_limit_fraction`: a contact so soft (a tiny shear modulus, a
//! Poisson ratio near −1, a body of vanishing radius) that two spheres
//! meeting at the body's impact speed already overlap past the limit stops
//! the run with "overlap exceeds" (or lets the body sink through the bed),
//! so it is refused before anything starts.
//!
//! A head-on collision of a free particle at speed v stops at the depth
//! * Hertz: δ = (15 m* v² / (16 E* √R*))^(2/5),
//! * linear: δ = v √(m* / k_n),
//!
//! with m* = m/2, R* = r/2 between two particles of the smallest radius r
//! and m* = m, R* = 1/(1/r + 1/R_body) against a body (R_body infinite for
//! flat faces: cylinders and meshes). In the bed a particle meets the body
//! backed by others, so the run's overlaps are deeper than this: the check
//! refuses only contacts the run cannot survive.

use cosim_dem::material::effective_youngs;
use cosim_dem::Material;
use cosim_scene::{ContactModel, Scene, Shape};

/// Depth \[m\] at which a free head-on collision at `v` [m/s] stops.
pub(crate) fn collision_depth(model: &Model, m_eff: f64, r_eff: f64, e_star: f64, v: f64) -> f64 {
    match model {
        Model::Hertz => (15.0 * m_eff * v * v / (16.0 * e_star * r_eff.sqrt())).powf(0.4),
        Model::Linear { kn } => v * (m_eff / kn).sqrt(),
    }
}

/// The normal contact law a depth is computed for.
pub(crate) enum Model {
    Hertz,
    Linear { kn: f64 },
}

/// What the preflight depth checks read from a scene: its smallest
/// particle, that particle's material and the normal law.
pub(crate) struct SmallestParticle<'a> {
    /// Radius \[m\].
    pub radius: f64,
    /// Mass \[kg\].
    pub mass: f64,
    /// The particles' material.
    pub material: Material,
    /// Its index in `materials` and its name, for the keys a message names.
    pub material_index: usize,
    pub material_name: &'a str,
    pub model: Model,
}

impl<'a> SmallestParticle<'a> {
    /// None when the scene has no DEM or particles, no size or material to
    /// read, or a linear law without `dem.linear` (validation names those).
    pub(crate) fn of(scene: &'a Scene) -> Option<Self> {
        let (dem, p) = (scene.dem.as_ref()?, scene.particles.as_ref()?);
        let size = cosim_scene::validate::min_radius(&p.size)?;
        // A clump's smallest sphere, carrying the clump's mass.
        let radius = size * crate::clump_bed::smallest_sphere_scale(scene);
        let material = material(scene.material(&p.material)?);
        let model = match (&dem.contact_model, &dem.linear) {
            (ContactModel::Linear, Some(l)) => Model::Linear { kn: l.kn },
            (ContactModel::Linear, None) => return None,
            (ContactModel::HertzMindlin, _) => Model::Hertz,
        };
        let material_index = scene
            .materials
            .iter()
            .position(|m| m.name == p.material)
            .unwrap_or(0);
        Some(Self {
            radius,
            mass: material.density * 4.0 / 3.0 * std::f64::consts::PI * size.powi(3),
            material,
            material_index,
            material_name: &p.material,
            model,
        })
    }

    /// Effective Young's modulus E* \[Pa\] of two such particles.
    pub(crate) fn e_star(&self) -> f64 {
        effective_youngs(&self.material, &self.material)
    }
}

/// The DEM material of a scene material.
fn material(m: &cosim_scene::Material) -> Material {
    Material {
        density: m.density,
        shear_modulus: m.shear_modulus,
        poisson: m.poisson,
    }
}

/// Refuses a scene whose particle–particle or particle–body collisions at
/// the impact speed `v` [m/s] overlap past `dem.overlap_limit_fraction` of
/// the smallest particle radius; the message names the keys that set it.
pub fn check_impact_overlap(scene: &Scene, v: f64) -> Result<(), String> {
    let (Some(dem), Some(smallest)) = (&scene.dem, SmallestParticle::of(scene)) else {
        return Ok(());
    };
    let SmallestParticle {
        radius: r,
        mass,
        material: particle,
        material_index: index,
        ref model,
        ..
    } = smallest;
    let limit = dem.overlap_limit_fraction;
    let stiffness_keys = match model {
        Model::Hertz => format!("materials[{index}].shear_modulus, materials[{index}].poisson"),
        Model::Linear { .. } => "dem.linear.kn".to_string(),
    };
    let depth = collision_depth(
        model,
        0.5 * mass,
        0.5 * r,
        effective_youngs(&particle, &particle),
        v,
    );
    if (depth / r).is_nan() || depth / r > limit {
        return Err(format!(
            "{stiffness_keys} ({:?}): two particles of radius {r} m meeting at the \
             impact speed {v:.3} m/s overlap by {:.3e} × their radius (head-on, free; E* = \
             {:.3e} Pa), which exceeds dem.overlap_limit_fraction = {limit}: the contact is too \
             soft for this impact and the run would stop at the step of the first such contact",
            smallest.material_name,
            depth / r,
            effective_youngs(&particle, &particle),
        ));
    }
    for (i, b) in scene.bodies.iter().enumerate() {
        let (Some(shape), Some(bm)) = (
            &b.shape,
            b.material.as_deref().and_then(|n| scene.material(n)),
        ) else {
            continue;
        };
        let body_radius = match shape {
            Shape::Sphere { radius } | Shape::HemisphericalShell { radius } => *radius,
            Shape::Cylinder { .. } | Shape::Mesh { .. } => f64::INFINITY,
        };
        let r_eff = 1.0 / (1.0 / r + 1.0 / body_radius);
        let e_star = effective_youngs(&particle, &material(bm));
        let depth = collision_depth(model, mass, r_eff, e_star, v);
        if (depth / r).is_nan() || depth / r > limit {
            let radius = if body_radius.is_finite() {
                format!(" and bodies[{i}].shape.radius = {body_radius:e} m")
            } else {
                String::new()
            };
            return Err(format!(
                "bodies[{i}]: a particle of radius {r} m meeting body {:?} at the impact speed \
                 {v:.3} m/s overlaps it by {:.3e} × its radius (head-on, free; R* = {r_eff:.3e} m, \
                 E* = {e_star:.3e} Pa from materials {:?} and {:?}{radius}), which exceeds \
                 dem.overlap_limit_fraction = {limit}: the bed cannot stop this body (a body far \
                 smaller than a particle, or of a far softer material, passes through it, or the \
                 run stops at the step of that contact)",
                b.name,
                depth / r,
                smallest.material_name,
                bm.name,
            ));
        }
    }
    Ok(())
}
