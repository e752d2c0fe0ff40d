//! Velocity Verlet for translation and rotation of spheres.
//!
//! For each particle, with a = F/m and α = τ/I (I = 2/5 m r², isotropic, so
//! the gyroscopic term ω × Iω vanishes):
//! 1. v ← v + ½Δt a(t), ω ← ω + ½Δt α(t)  ([`half_kick`])
//! 2. x ← x + Δt v  ([`drift`])
//! 3. forces at x(t+Δt) with the half-step velocities
//! 4. v ← v + ½Δt a(t+Δt), ω ← ω + ½Δt α(t+Δt)  ([`half_kick`])
//!
//! Sphere orientation is not tracked (spheres are isotropic).

use nalgebra::Vector3;

/// v ← v + ½Δt F/m (same form for ω with τ and 1/I).
#[inline(always)]
pub fn half_kick(v: &mut Vector3<f64>, f: &Vector3<f64>, inv_m: f64, dt: f64) {
    *v += f * (0.5 * dt * inv_m);
}

/// x ← x + Δt v; returns the displacement Δt v \[m\].
#[inline(always)]
pub fn drift(x: &mut Vector3<f64>, v: &Vector3<f64>, dt: f64) -> Vector3<f64> {
    let dx = v * dt;
    *x += dx;
    dx
}
