//! Rotation of a rigid clump with full (principal) inertia.
//!
//! The orientation q maps the body (principal) frame to the world frame;
//! the state is the world angular momentum L. Torques change L in the half
//! kicks of velocity Verlet; in the drift the clump rotates freely over Δt
//! by the symmetric splitting of the free rotor of Dullweber, Leimkuhler
//! and McLachlan (J. Chem. Phys. 107, 5840, 1997): exact rotations about
//! the body axes 1, 2, 3, 2, 1 over Δt/2, Δt/2, Δt, Δt/2, Δt/2, each with
//! the body-frame momentum of that moment. L is untouched by the drift (a
//! free rotation conserves it exactly) and the energy error is bounded,
//! second order in Δt (symplectic).

use nalgebra::{Unit, UnitQuaternion, Vector3};

type V3 = Vector3<f64>;

/// Rotates `q` freely over `dt` \[s\] with world angular momentum `l`
/// [kg·m²/s] and principal inverse moments `inv_i` [1/(kg·m²)].
#[inline]
pub fn free_rotation(q: &mut UnitQuaternion<f64>, l: &V3, inv_i: &V3, dt: f64) {
    let mut lb = q.inverse_transform_vector(l);
    for (axis, h) in [(0, 0.5), (1, 0.5), (2, 1.0), (1, 0.5), (0, 0.5)] {
        let angle = h * dt * lb[axis] * inv_i[axis];
        let turn = UnitQuaternion::from_axis_angle(&Unit::new_unchecked(V3::ith(axis, 1.0)), angle);
        *q *= turn;
        lb = turn.inverse_transform_vector(&lb);
    }
    q.renormalize_fast();
}

/// World angular velocity [rad/s] of a clump at orientation `q` with world
/// angular momentum `l` and principal inverse moments `inv_i`.
#[inline]
pub fn angular_velocity(q: &UnitQuaternion<f64>, l: &V3, inv_i: &V3) -> V3 {
    q.transform_vector(&q.inverse_transform_vector(l).component_mul(inv_i))
}

/// Rotates `q` by the world rotation vector `w dt` (an isotropic clump's
/// free rotation: ω is constant).
#[inline]
pub fn spin(q: &mut UnitQuaternion<f64>, w: &V3, dt: f64) {
    *q = UnitQuaternion::from_scaled_axis(w * dt) * *q;
    q.renormalize_fast();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_rotation_about_a_principal_axis_is_exact() {
        let mut q = UnitQuaternion::identity();
        let inv_i = V3::new(1.0, 0.5, 0.25);
        let l = V3::new(0.0, 0.0, 2.0);
        for _ in 0..100 {
            free_rotation(&mut q, &l, &inv_i, 0.01);
        }
        // ω = 0.5 rad/s about z for 1 s.
        assert!((q.angle() - 0.5).abs() < 1e-12);
    }
}
