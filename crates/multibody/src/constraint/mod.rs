//! Holonomic constraints `Φ(q, t) = 0` enforced with Lagrange multipliers.
//!
//! With generalised velocities `u = [v_c, ω]` per body (COM velocity and world
//! angular velocity), the constrained Newton–Euler equations (seed paper eq. 9,
//! with `λ_here = −λ_paper`) are
//!
//! ```text
//! M u̇ = Q + Gᵀ λ,     G u̇ = c − 2α Φ̇ − β² Φ,     Φ̇ = G u + Φ_t
//! ```
//!
//! where `G = ∂Φ̇/∂u` is the velocity Jacobian, `c = −(∂(G u)/∂q) u − Φ_tt` the
//! acceleration right-hand side and `α, β` the optional Baumgarte gains [1/s].
//! `λ` comes from the Schur complement `W λ = c_b − G M⁻¹ Q`, `W = G M⁻¹ Gᵀ`,
//! factored by a rank-revealing Cholesky so redundant rows get `λ = 0`.
//!
//! Drift control by projection after each step: positions by the mass-weighted
//! Newton iteration `Δu = −M⁻¹ Gᵀ W⁺ Φ` (applied through the exponential map),
//! then velocities by `u ← u − M⁻¹ Gᵀ W⁺ (G u + Φ_t)`.

mod primitive;
mod projection;
mod reaction;
mod work;

pub(crate) use primitive::{joint_primitives, Primitive};
pub(crate) use projection::Manifold;
pub use reaction::JointReaction;
pub(crate) use reaction::{update_reactions, Reactions};
pub(crate) use work::ConstraintWork;

/// Relative pivot tolerance below which a constraint row counts as redundant.
pub(crate) const REDUNDANCY_TOL: f64 = 1e-10;

/// Baumgarte stabilisation gains: `G u̇ = c − 2α Φ̇ − β² Φ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Baumgarte {
    /// Velocity gain α [1/s].
    pub alpha: f64,
    /// Position gain β [1/s].
    pub beta: f64,
}

/// Post-step projection onto the constraint manifold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Stop when `max |Φ_k|` is below this value [m or rad].
    pub tolerance: f64,
    /// Newton iterations allowed for the position projection.
    pub max_iterations: usize,
}

/// Drift control of the constraint equations; both mechanisms may be combined.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stabilization {
    /// Baumgarte terms in the acceleration equation.
    pub baumgarte: Option<Baumgarte>,
    /// Projection of positions and velocities after every substep.
    pub projection: Option<Projection>,
}

impl Default for Stabilization {
    fn default() -> Self {
        Stabilization {
            baumgarte: None,
            projection: Some(Projection {
                tolerance: 1e-11,
                max_iterations: 10,
            }),
        }
    }
}
