//! An external wrench linearised about a state of its body:
//!
//! ```text
//! (F, τ)(x, θ, v, ω) = (F̄, τ̄) + K (x − x̄, θ) + C (v − v̄, ω − ω̄)
//! ```
//!
//! with x, v the reference point's position and velocity, θ the rotation
//! vector of q q̄⁻¹ (world axes), and τ about the reference point. A
//! co-simulation partner's interface Jacobian (contact stiffness K and
//! damping C, 6×6 over (x, y, z, θx, θy, θz)) makes the wrench follow the
//! body within an interval instead of being held at its lagged value.

use nalgebra::{Matrix6, Vector3, Vector6};

use crate::body::BodyState;

/// Stiffness, damping and the state the held wrench (F̄, τ̄) belongs to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WrenchJacobian {
    /// K = ∂(F, τ)/∂(x, θ) [N/m, N/rad; N·m/m, N·m/rad].
    pub stiffness: Matrix6<f64>,
    /// C = ∂(F, τ)/∂(v, ω) [N·s/m, N·s/rad; N·m·s/m, N·m·s/rad].
    pub damping: Matrix6<f64>,
    /// x̄, q̄, v̄, ω̄ of the reference point.
    pub about: BodyState,
}

impl WrenchJacobian {
    /// Whether every entry and the state are finite.
    pub fn is_finite(&self) -> bool {
        let a = &self.about;
        self.stiffness
            .iter()
            .chain(self.damping.iter())
            .all(|x| x.is_finite())
            && a.position.iter().all(|x| x.is_finite())
            && a.velocity.iter().all(|x| x.is_finite())
            && a.angular_velocity.iter().all(|x| x.is_finite())
            && a.orientation.coords.iter().all(|x| x.is_finite())
    }

    /// The wrench change (ΔF \[N\], Δτ [N·m]) at reference-point state `s`.
    pub fn change_at(&self, s: &BodyState) -> (Vector3<f64>, Vector3<f64>) {
        let a = &self.about;
        let dx = s.position - a.position;
        let dth = (s.orientation * a.orientation.inverse()).scaled_axis();
        let dv = s.velocity - a.velocity;
        let dw = s.angular_velocity - a.angular_velocity;
        let d = self.stiffness * Vector6::new(dx.x, dx.y, dx.z, dth.x, dth.y, dth.z)
            + self.damping * Vector6::new(dv.x, dv.y, dv.z, dw.x, dw.y, dw.z);
        (
            d.fixed_rows::<3>(0).into_owned(),
            d.fixed_rows::<3>(3).into_owned(),
        )
    }
}
