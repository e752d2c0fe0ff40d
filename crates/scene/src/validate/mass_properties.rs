//! Bounds on body masses and inertias beyond positivity: the smallest mass
//! that is a body rather than a typo, an inertia tensor that a rigid body can
//! have, and moments of inertia the multibody solver can integrate.
//!
//! The multibody solver enforces joints by Lagrange multipliers and factors
//! `G M⁻¹ Gᵀ` with a rank-revealing Cholesky that drops a row as redundant
//! when its pivot falls below 1e-10 of its diagonal. A joint row of a body
//! at lever arm `L` has a diagonal of about `1/m + L²/J` and, once the
//! rotational rows are eliminated, a pivot of about `1/m`: for `J` near
//! 1e-10 `m L²` real constraint rows are dropped and the joint drifts apart.
//! On `configs/pendulum.toml` (m = 1 kg, L = 1 m) a bob of 3e-11 kg·m² still
//! swings; one of 1e-11 stops at step 264 ("constraint projection failed").
//! [`MIN_INERTIA_RATIO`] keeps a factor of 100 from the drop.
//!
//! From above, no mass distribution within a distance R of its centre of
//! mass has a moment larger than m R² about an axis through it (all of the
//! mass on a ring of radius R): a larger principal moment of a body with an
//! analytic contact shape is a typo (a factor of 1000, a moment given about
//! another point), unless the body is a lumped model whose mass lies beyond
//! its shape and its attachment points, which the scene says with
//! `lumped_inertia = true`.

use super::{shape_radius, Checker};
use crate::schema::{Body, Scene, Shape};

/// Smallest body mass accepted \[kg\] (a grain of fine sand).
pub const MIN_BODY_MASS_KG: f64 = 1e-9;

/// Smallest mass of a body with a contact shape relative to a solid of its
/// material filling its bounding sphere (a thin shell is some 1e-3).
pub const MIN_MASS_FRACTION_OF_SOLID: f64 = 1e-6;

/// Smallest principal moment of inertia relative to `m L²`, `L` the body's
/// size or lever arm (a thin rod about its own axis is some 1e-4; the
/// solver loses joint rows near 1e-10, see the module notes).
pub const MIN_INERTIA_RATIO: f64 = 1e-8;

/// Largest principal moment of inertia relative to `m R²`, `R` the body's
/// farthest extent from its centre of mass ([`farthest_extent`]): a ring of
/// radius R reaches 1.
pub const MAX_INERTIA_RATIO: f64 = 1.0;

/// Eigenvalues of a symmetric 3 × 3 matrix, ascending (closed form).
pub fn symmetric_eigenvalues(a: [[f64; 3]; 3]) -> [f64; 3] {
    let off = a[0][1].powi(2) + a[0][2].powi(2) + a[1][2].powi(2);
    let mut e = if off == 0.0 {
        [a[0][0], a[1][1], a[2][2]]
    } else {
        let q = (a[0][0] + a[1][1] + a[2][2]) / 3.0;
        let p =
            (((a[0][0] - q).powi(2) + (a[1][1] - q).powi(2) + (a[2][2] - q).powi(2) + 2.0 * off)
                / 6.0)
                .sqrt();
        let b = |i: usize, j: usize| (a[i][j] - if i == j { q } else { 0.0 }) / p;
        let det = b(0, 0) * (b(1, 1) * b(2, 2) - b(1, 2) * b(2, 1))
            - b(0, 1) * (b(1, 0) * b(2, 2) - b(1, 2) * b(2, 0))
            + b(0, 2) * (b(1, 0) * b(2, 1) - b(1, 1) * b(2, 0));
        let phi = (det / 2.0).clamp(-1.0, 1.0).acos() / 3.0;
        let hi = q + 2.0 * p * phi.cos();
        let lo = q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos();
        [lo, 3.0 * q - hi - lo, hi]
    };
    e.sort_by(f64::total_cmp);
    e
}

/// The body's centre of mass at t = 0, world frame \[m\].
pub(super) fn centre_of_mass(b: &Body) -> [f64; 3] {
    let [w, x, y, z] = b.orientation;
    let n = (w * w + x * x + y * y + z * z).sqrt();
    let (w, u) = (w / n, [x / n, y / n, z / n]);
    let c = b.com_offset;
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let t = cross(u, c).map(|v| 2.0 * v);
    let ut = cross(u, t);
    std::array::from_fn(|k| b.position[k] + c[k] + w * t[k] + ut[k])
}

/// The body's length scale \[m\]: the larger of its contact shape's
/// bounding radius and its distance from its centre of mass to the points
/// where joints, springs and bushings attach it (none: a free body without
/// shape, whose rotation nothing couples to).
pub fn length_scale(scene: &Scene, b: &Body) -> Option<f64> {
    let com = centre_of_mass(b);
    let arm = |p: &[f64; 3]| (0..3).map(|k| (p[k] - com[k]).powi(2)).sum::<f64>().sqrt();
    let mut points: Vec<&[f64; 3]> = Vec::new();
    if let Some(mb) = &scene.multibody {
        let ours = |a: &str, bb: &str| a == b.name || bb == b.name;
        points.extend(
            mb.joints
                .iter()
                .filter(|j| ours(&j.body_a, &j.body_b))
                .map(|j| &j.point),
        );
        points.extend(
            mb.bushings
                .iter()
                .filter(|j| ours(&j.body_a, &j.body_b))
                .map(|j| &j.point),
        );
        for s in &mb.springs {
            if s.body_a == b.name {
                points.push(&s.point_a);
            }
            if s.body_b == b.name {
                points.push(&s.point_b);
            }
        }
    }
    let shape = b.shape.as_ref().and_then(shape_radius).unwrap_or(0.0);
    let l = points.into_iter().map(arm).fold(shape, f64::max);
    (l.is_finite() && l > 0.0).then_some(l)
}

/// The farthest a point of the body can be from its centre of mass \[m\]:
/// its analytic contact shape's bounding radius plus the centre of mass's
/// offset from the shape's centre, or farther where the body is attached
/// (joints, springs, bushings); none for a body without an analytic shape.
pub fn farthest_extent(scene: &Scene, b: &Body) -> Option<f64> {
    let shape = match b.shape.as_ref()? {
        Shape::Mesh { .. } => return None,
        s => shape_radius(s)?,
    };
    let offset = b.com_offset.iter().map(|x| x * x).sum::<f64>().sqrt();
    let r = length_scale(scene, b).map_or(shape + offset, |l| l.max(shape + offset));
    (r.is_finite() && r > 0.0).then_some(r)
}

/// Checks body `i`'s mass and inertia against the floors above and the
/// rigid-body conditions on its full inertia tensor.
pub(super) fn check_mass_properties(c: &mut Checker, scene: &Scene, i: usize, b: &Body) {
    let key = |f: &str| format!("bodies[{i}].{f}");
    let m = b.mass;
    if !(m.is_finite() && m > 0.0) {
        return;
    }
    if m < MIN_BODY_MASS_KG {
        c.push(
            key("mass"),
            format!("must be at least {MIN_BODY_MASS_KG:e} kg, got {m:e}"),
        );
        return;
    }
    let solid = match (
        &b.shape,
        b.material.as_deref().and_then(|n| scene.material(n)),
    ) {
        (
            Some(
                shape @ (Shape::Sphere { .. }
                | Shape::HemisphericalShell { .. }
                | Shape::Cylinder { .. }),
            ),
            Some(mat),
        ) => {
            shape_radius(shape).map(|r| mat.density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3))
        }
        _ => None,
    };
    if let Some(solid) = solid.filter(|s| s.is_finite() && *s > 0.0) {
        let least = MIN_MASS_FRACTION_OF_SOLID * solid;
        if m < least {
            c.push(
                key("mass"),
                format!(
                    "must be at least {least:e} kg ({MIN_MASS_FRACTION_OF_SOLID:e} of a solid of its \
                     material filling its bounding sphere, {solid:.4e} kg), got {m:e}"
                ),
            );
        }
    }
    let [ixx, iyy, izz] = b.inertia;
    let [ixy, ixz, iyz] = b.inertia_products;
    let all = [ixx, iyy, izz, ixy, ixz, iyz];
    if !(all.iter().all(|v| v.is_finite()) && ixx > 0.0 && iyy > 0.0 && izz > 0.0) {
        return;
    }
    let principal = symmetric_eigenvalues([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]);
    let [lo, mid, hi] = principal;
    if b.inertia_products.iter().any(|v| *v != 0.0) {
        if lo <= 0.0 {
            c.push(
                key("inertia_products"),
                format!(
                    "make the inertia tensor not positive definite (principal moments {principal:?} kg·m²)"
                ),
            );
            return;
        }
        if lo + mid < hi * (1.0 - 1e-9) {
            c.push(
                key("inertia_products"),
                format!(
                    "give principal moments {principal:?} kg·m² that violate the triangle inequality \
                     (each moment <= sum of the other two)"
                ),
            );
        }
    }
    if let Some(r) = farthest_extent(scene, b).filter(|_| !b.lumped_inertia) {
        let most = MAX_INERTIA_RATIO * m * r * r;
        if most.is_finite() && hi > most * (1.0 + 1e-9) {
            c.push(
                key("inertia"),
                format!(
                    "largest principal moment {hi:e} kg·m² exceeds m R² = {most:e} kg·m² (m = {m} \
                     kg, R = {r:.4e} m: the farthest point of bodies[{i}].shape or of its joints \
                     and springs from its centre of mass), which no mass distribution within R \
                     reaches; set bodies[{i}].lumped_inertia = true if the body carries mass \
                     beyond them"
                ),
            );
        }
    }
    if let Some(l) = length_scale(scene, b) {
        let least = MIN_INERTIA_RATIO * m * l * l;
        if least.is_finite() && lo < least {
            c.push(
                key("inertia"),
                format!(
                    "smallest principal moment {lo:e} kg·m² is below {MIN_INERTIA_RATIO:e} m L² = \
                     {least:e} kg·m² (m = {m} kg, L = {l:.4} m: its size or lever arm to its \
                     joints and springs); below some 1e-10 m L² the multibody solver drops its \
                     joint equations as redundant"
                ),
            );
        }
    }
}
