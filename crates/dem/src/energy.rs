//! Energy accounting.
//!
//! Balance (all in J, cumulative since [`crate::world::World::reset_energy_ledger`]):
//!
//! K + U − W_g − W_b + D_damp + D_fric + D_roll + D_adh = E₀
//!
//! * K: kinetic energy ½mv² + ½Iω²;
//! * U: stored elastic energy: Hertz 8/15 E*√R* δ^{5/2} (linear ½kₙδ²,
//!   JKR U(a)), tangential ½kₜ|ξ|², rolling spring ½|Mₖ|²/kᵣ;
//! * W_g = Σ m **g**·Δ**x**: work of gravity;
//! * W_b = Σ **F**_{b→p}·**v**_b Δt: work of the bodies on the particles;
//! * D_damp = Σ (Fₙ,d vₙ + cₜ|vₜ|²) Δt: viscous dissipation;
//! * D_fric: tangential work −**F**ₜ·**v**ₜΔt minus the change of ½kₜ|ξ|²
//!   minus tangential damping (Coulomb sliding);
//! * D_roll: rolling work minus the change of the rolling spring energy;
//! * D_adh: energy released when JKR bonds form or break.
//!
//! The residual is the integration error of velocity Verlet, O(Δt²), plus
//! the energy a changing kₜ(δ) gives the stored tangential spring
//! (tested to close within 1 % of the energy turned over).

/// Cumulative dissipation and work \[J\].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnergyLedger {
    /// Viscous damping (normal + tangential) \[J\].
    pub dissipated_damping: f64,
    /// Coulomb sliding \[J\].
    pub dissipated_friction: f64,
    /// Rolling resistance \[J\].
    pub dissipated_rolling: f64,
    /// JKR bond formation/breakage \[J\].
    pub dissipated_adhesion: f64,
    /// Work of gravity \[J\].
    pub work_gravity: f64,
    /// Work of the bodies on the particles \[J\].
    pub work_bodies: f64,
}

/// Energy state of a world.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnergyReport {
    /// ½mv² \[J\].
    pub kinetic_translational: f64,
    /// ½Iω² \[J\].
    pub kinetic_rotational: f64,
    /// Elastic energy in all contact springs \[J\].
    pub stored_elastic: f64,
    /// Viscous dissipation \[J\].
    pub dissipated_damping: f64,
    /// Sliding dissipation \[J\].
    pub dissipated_friction: f64,
    /// Rolling dissipation \[J\].
    pub dissipated_rolling: f64,
    /// Adhesion hysteresis \[J\].
    pub dissipated_adhesion: f64,
    /// Work of gravity \[J\].
    pub work_gravity: f64,
    /// Work of bodies \[J\].
    pub work_bodies: f64,
    /// K + U at the ledger reset \[J\] (None if never reset).
    pub reference: Option<f64>,
}

impl EnergyReport {
    pub(crate) fn new(kt: f64, kr: f64, u: f64, l: EnergyLedger, reference: Option<f64>) -> Self {
        EnergyReport {
            kinetic_translational: kt,
            kinetic_rotational: kr,
            stored_elastic: u,
            dissipated_damping: l.dissipated_damping,
            dissipated_friction: l.dissipated_friction,
            dissipated_rolling: l.dissipated_rolling,
            dissipated_adhesion: l.dissipated_adhesion,
            work_gravity: l.work_gravity,
            work_bodies: l.work_bodies,
            reference,
        }
    }

    /// K \[J\].
    pub fn kinetic_total(&self) -> f64 {
        self.kinetic_translational + self.kinetic_rotational
    }

    /// Total dissipated \[J\].
    pub fn dissipated_total(&self) -> f64 {
        self.dissipated_damping
            + self.dissipated_friction
            + self.dissipated_rolling
            + self.dissipated_adhesion
    }

    /// K + U + D − W_g − W_b − E₀ \[J\] (0 for a perfect balance).
    pub fn residual(&self) -> f64 {
        self.kinetic_total() + self.stored_elastic + self.dissipated_total()
            - self.work_gravity
            - self.work_bodies
            - self.reference.unwrap_or(0.0)
    }

    /// Energy turned over: E₀ + |W_g| + |W_b| \[J\], the scale of the residual.
    pub fn turnover(&self) -> f64 {
        self.reference.unwrap_or(0.0).abs() + self.work_gravity.abs() + self.work_bodies.abs()
    }
}
