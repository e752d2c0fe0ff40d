//! Time integrators. All work on the COM state `(x, p, v, ω)`; rotations are
//! updated on SO(3) (exponential map or normalised quaternion stages).
//!
//! * [`Integrator::VelocityVerlet`] — explicit, second order:
//!   `u½ = uₙ + ½h u̇ₙ`, `qₙ₊₁ = qₙ ⊕ h u½` (`p⁺ = exp(h ω½) ⊗ p`),
//!   `u* = uₙ + h u̇ₙ`, `uₙ₊₁ = u½ + ½h u̇(qₙ₊₁, u*)`. Exact for constant
//!   accelerations; reduces to Störmer–Verlet for position-only forces.
//! * [`Integrator::Rk4`] — classic fourth-order Runge–Kutta on
//!   `(ẋ, ṗ, v̇, ω̇) = (v, ½(0,ω)⊗p, a, α)`, quaternion normalised per stage.
//! * [`Integrator::GeneralizedAlpha`] — implicit generalized-α (Chung–Hulbert)
//!   in Lie-group form (Arnold–Brüls) applied to the stabilised index-1
//!   equations, with Newton iterations:
//!   ```text
//!   (1−α_m) aₙ₊₁ + α_m aₙ = (1−α_f) u̇ₙ₊₁ + α_f u̇ₙ
//!   qₙ₊₁ = qₙ ⊕ h (uₙ + h(½−β) aₙ + hβ aₙ₊₁)
//!   uₙ₊₁ = uₙ + h(1−γ) aₙ + hγ aₙ₊₁
//!   u̇ₙ₊₁ = f(qₙ₊₁, uₙ₊₁, tₙ₊₁)
//!   α_m = (2ρ∞−1)/(ρ∞+1), α_f = ρ∞/(ρ∞+1), γ = ½ − α_m + α_f, β = ¼(γ+½)²
//!   ```
//!   The Newton matrix `I − ∂f/∂u̇ₙ₊₁` is formed by finite differences once per
//!   step (so stiff force elements are handled implicitly) and factored by LU.
//!   Iterations stop when `|Δu̇| ≤ tol (1 + |u̇|)`, or when they stagnate at
//!   round-off below `√tol (1 + |u̇|)`.
//!
//! Constraint drift is controlled by [`Stabilization`](crate::Stabilization):
//! projection after each substep and/or Baumgarte terms.
//!
//! Each scheme (one file each) advances a state under `u̇ = f(q, u, t)` given
//! explicitly: the dynamics (model and external wrenches), the state, the
//! evaluation cache holding `u̇ₙ` and its own preallocated scratch.

mod generalized_alpha;
mod rk4;
mod verlet;

pub(crate) use generalized_alpha::AlphaScratch;

use crate::body::State;
use crate::dynamics::{Dynamics, Eval};
use crate::error::StepError;
use generalized_alpha::{generalized_alpha, AlphaSettings};
use rk4::{rk4, Rk4Scratch};
use verlet::{verlet, VerletScratch};

/// Integration scheme chosen by the caller of [`System::advance`](crate::System::advance).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Integrator {
    /// Explicit second-order velocity-Verlet-like scheme (2 evaluations/step).
    VelocityVerlet,
    /// Classic explicit Runge–Kutta, fourth order (4 evaluations/step).
    Rk4,
    /// Implicit generalized-α with Newton iterations (second order).
    GeneralizedAlpha {
        /// Spectral radius at infinite frequency ρ∞ ∈ [0, 1] (1: no damping).
        rho_inf: f64,
        /// Newton tolerance on the acceleration increment, relative to `1 + |u̇|`.
        tolerance: f64,
        /// Newton iterations allowed per step.
        max_iterations: usize,
    },
}

impl Integrator {
    /// Generalized-α with ρ∞ and default Newton settings (tol 1e-10, 20 iterations).
    pub fn generalized_alpha(rho_inf: f64) -> Self {
        Integrator::GeneralizedAlpha {
            rho_inf,
            tolerance: 1e-10,
            max_iterations: 20,
        }
    }
}

/// Preallocated buffers of all integrators for `n` bodies, owned by the
/// [`System`](crate::System).
#[derive(Debug, Clone, Default)]
pub(crate) struct Scratch {
    verlet: VerletScratch,
    rk4: Rk4Scratch,
    /// Generalized-α buffers; its algorithmic acceleration carries over
    /// between steps (checkpoints save it).
    pub alpha: AlphaScratch,
}

impl Scratch {
    pub fn new(n: usize) -> Self {
        Scratch {
            verlet: VerletScratch::new(n),
            rk4: Rk4Scratch::new(n),
            alpha: AlphaScratch::new(n),
        }
    }
}

/// One substep `t → t + h` of `state` under `f`; `ev` must hold `u̇(tₙ)` on
/// entry. Returns the Newton iterations used.
pub(crate) fn step(
    f: Dynamics,
    state: &mut State,
    ev: &mut Eval,
    scratch: &mut Scratch,
    t: f64,
    h: f64,
    integrator: Integrator,
) -> Result<usize, StepError> {
    match integrator {
        Integrator::VelocityVerlet => {
            scratch.alpha.a_valid = false;
            verlet(f, state, ev, &mut scratch.verlet, t, h);
            Ok(0)
        }
        Integrator::Rk4 => {
            scratch.alpha.a_valid = false;
            rk4(f, state, ev, &mut scratch.rk4, t, h);
            Ok(0)
        }
        Integrator::GeneralizedAlpha {
            rho_inf,
            tolerance,
            max_iterations,
        } => {
            let settings = AlphaSettings {
                rho_inf,
                tolerance,
                max_iterations,
            };
            generalized_alpha(f, state, ev, &mut scratch.alpha, t, h, &settings)
        }
    }
}
