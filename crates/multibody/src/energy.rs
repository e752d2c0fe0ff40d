//! Energy audit: the work–energy balance of the whole system.
//!
//! ```text
//! E_mech = T + V_g + V_s
//! T   = Σ ½ m |v_c|² + ½ ωᵀ J_w ω          kinetic [J]
//! V_g = −Σ m g·x_c                         gravity potential [J]
//! V_s = Σ ½ K δ²                           elastic energy of force elements and limits [J]
//! balance = E_mech − E_mech(0) + D − W_ext − W_act − W_drv   (≈ 0)
//! ```
//!
//! `D = ∫ Σ C δ̇² dt` is the dissipated energy, `W_ext = ∫ F·v_ref + T·ω dt`
//! the work of the external wrenches, `W_act = ∫ F_a l̇ dt` the actuator work
//! and `W_drv = ∫ −λᵀ Φ_t dt` the work of prescribed motions. Time integrals
//! use the trapezoidal rule over each substep, so the balance closes to the
//! integrator's accuracy, not to round-off.

use serde::{Deserialize, Serialize};

/// Energy bookkeeping since the system was built (all in J).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EnergyAudit {
    /// Kinetic energy T.
    pub kinetic: f64,
    /// Gravity potential V_g (zero at the world origin).
    pub potential_gravity: f64,
    /// Elastic energy of springs, bushings and joint limits V_s.
    pub potential_spring: f64,
    /// Energy dissipated by dampers D (cumulative, ≥ 0).
    pub dissipated: f64,
    /// Work of external wrenches W_ext (cumulative).
    pub work_external: f64,
    /// Work of actuator forces W_act (cumulative).
    pub work_actuators: f64,
    /// Work of prescribed motions W_drv (cumulative).
    pub work_drivers: f64,
    /// Mechanical energy at build time E_mech(0).
    pub initial_mechanical: f64,
    /// `E_mech − E_mech(0) + D − W_ext − W_act − W_drv`.
    pub balance_error: f64,
}

impl EnergyAudit {
    /// `T + V_g + V_s`.
    pub fn mechanical(&self) -> f64 {
        self.kinetic + self.potential_gravity + self.potential_spring
    }

    pub(crate) fn close(&mut self) {
        self.balance_error = self.mechanical() - self.initial_mechanical + self.dissipated
            - self.work_external
            - self.work_actuators
            - self.work_drivers;
    }
}

/// Instantaneous powers \[W\] used for the trapezoidal work integrals.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Powers {
    pub dissipation: f64,
    pub external: f64,
    pub actuators: f64,
    pub drivers: f64,
}
