//! Time-step limits and the run-time stability guard.
//!
//! * Rayleigh time T_R = π R_min √(ρ/G) / (0.1631ν + 0.8766) \[s\].
//! * Hertz contact time at impact speed v:
//!   t_c = 2.868 (m*²/(R* E*² v))^{1/5} \[s\], for the stiffest contact class
//!   (particle–particle, or particle–body with the body's E, ν).
//! * Limits enforced by [`TimeStepReport::check_time_step`]:
//!   Δt ≤ [`TimeStepLimits::rayleigh_fraction`]·T_R,
//!   t_c/Δt ≥ [`TimeStepLimits::min_steps_per_contact`],
//!   v Δt ≤ [`TimeStepLimits::max_travel_fraction`]·R_min.

use crate::material::{effective_youngs, Material};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why a time step or a running simulation is unstable.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum StabilityError {
    /// The time step is past a limit.
    #[error("time step {dt:e} s is too large: {reason} (limit {limit:e}); suggested dt = {suggested:e} s")]
    TimeStepTooLarge {
        /// Requested Δt \[s\].
        dt: f64,
        /// Which limit.
        reason: &'static str,
        /// Value of the limit in the reason's units.
        limit: f64,
        /// Largest Δt meeting every limit \[s\].
        suggested: f64,
    },
    /// A force or torque became non-finite; the step was not applied.
    #[error("non-finite force or torque at step {step}")]
    NonFinite {
        /// Step number.
        step: u64,
    },
    /// An overlap exceeded the allowed fraction of a radius.
    #[error("overlap {overlap_ratio:.3} × radius at step {step} exceeds {limit}")]
    ExcessiveOverlap {
        /// Step number.
        step: u64,
        /// Largest δ/r.
        overlap_ratio: f64,
        /// Allowed δ/r.
        limit: f64,
    },
    /// Mechanical energy grew with no energy input.
    #[error("energy grew from {previous:e} J to {current:e} J at step {step} without input")]
    EnergyGrowth {
        /// Step number.
        step: u64,
        /// Balance energy at the previous check \[J\].
        previous: f64,
        /// Balance energy now \[J\].
        current: f64,
    },
}

/// Run-time guard settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GuardConfig {
    /// Check every this many steps (non-finite forces are caught every step).
    pub every: u32,
    /// Largest allowed δ/r.
    pub max_overlap_ratio: f64,
    /// With energy tracking on: fail if K + U − W_g − W_b grows by more than
    /// this fraction of the energy scale between checks.
    pub energy_growth_tolerance: f64,
    /// Whether to run the energy-growth check (needs `track_energy`).
    pub check_energy_growth: bool,
}

impl Default for GuardConfig {
    fn default() -> Self {
        GuardConfig {
            every: 10,
            max_overlap_ratio: 0.5,
            energy_growth_tolerance: 1e-3,
            check_energy_growth: true,
        }
    }
}

/// Limits used by [`TimeStepReport::check_time_step`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeStepLimits {
    /// Largest Δt/T_R.
    pub rayleigh_fraction: f64,
    /// Fewest steps per Hertz contact at the impact speed.
    pub min_steps_per_contact: f64,
    /// Largest travel per step as a fraction of R_min.
    pub max_travel_fraction: f64,
}

impl Default for TimeStepLimits {
    fn default() -> Self {
        TimeStepLimits {
            rayleigh_fraction: 0.2,
            min_steps_per_contact: 20.0,
            max_travel_fraction: 0.1,
        }
    }
}

/// Time-scale summary for one time step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeStepReport {
    /// Time step Δt \[s\].
    pub dt: f64,
    /// Rayleigh time T_R \[s\].
    pub rayleigh_dt: f64,
    /// Hertz contact time at the impact speed for the stiffest class \[s\].
    pub hertz_contact_time: f64,
    /// t_c/Δt.
    pub steps_per_contact: f64,
    /// v Δt / R_min.
    pub travel_per_step: f64,
    /// Impact speed used [m/s].
    pub v_impact: f64,
    /// Smallest particle radius \[m\].
    pub r_min: f64,
}

/// Hertz contact time t_c = 2.868 (m*²/(R* E*² v))^{1/5} \[s\].
pub fn hertz_contact_time_at(e_star: f64, r_eff: f64, m_eff: f64, v: f64) -> f64 {
    2.868 * (m_eff * m_eff / (r_eff * e_star * e_star * v)).powf(0.2)
}

/// Rayleigh time T_R = π R √(ρ/G) / (0.1631ν + 0.8766) \[s\].
pub fn rayleigh_time(r: f64, m: &Material) -> f64 {
    std::f64::consts::PI * r * (m.density / m.shear_modulus).sqrt() / (0.1631 * m.poisson + 0.8766)
}

impl TimeStepReport {
    /// Time scales for particles of `particle` material, smallest radius
    /// `r_min` \[m\], bodies of materials `bodies`, impact speed `v_impact`
    /// [m/s] and step `dt` \[s\].
    pub fn new(
        particle: &Material,
        r_min: f64,
        bodies: &[Material],
        v_impact: f64,
        dt: f64,
    ) -> Self {
        let m = particle.density * 4.0 / 3.0 * std::f64::consts::PI * r_min.powi(3);
        let v = v_impact.max(1e-6);
        let mut tc = hertz_contact_time_at(
            effective_youngs(particle, particle),
            0.5 * r_min,
            0.5 * m,
            v,
        );
        for b in bodies {
            tc = tc.min(hertz_contact_time_at(
                effective_youngs(particle, b),
                r_min,
                m,
                v,
            ));
        }
        TimeStepReport {
            dt,
            rayleigh_dt: rayleigh_time(r_min, particle),
            hertz_contact_time: tc,
            steps_per_contact: tc / dt,
            travel_per_step: v_impact * dt / r_min,
            v_impact,
            r_min,
        }
    }

    /// Largest Δt meeting every limit \[s\].
    pub fn suggested_dt(&self, l: &TimeStepLimits) -> f64 {
        let mut s = l.rayleigh_fraction * self.rayleigh_dt;
        s = s.min(self.hertz_contact_time / l.min_steps_per_contact);
        if self.v_impact > 0.0 {
            s = s.min(l.max_travel_fraction * self.r_min / self.v_impact);
        }
        s
    }

    /// Refuses Δt past any limit, naming the limit and a suggested Δt.
    pub fn check_time_step(&self, l: &TimeStepLimits) -> Result<(), StabilityError> {
        let suggested = self.suggested_dt(l);
        let err = |reason, limit| StabilityError::TimeStepTooLarge {
            dt: self.dt,
            reason,
            limit,
            suggested,
        };
        if self.dt > l.rayleigh_fraction * self.rayleigh_dt {
            return Err(err(
                "dt exceeds the Rayleigh fraction [s]",
                l.rayleigh_fraction * self.rayleigh_dt,
            ));
        }
        if self.steps_per_contact < l.min_steps_per_contact {
            return Err(err(
                "too few steps per Hertz contact",
                l.min_steps_per_contact,
            ));
        }
        if self.travel_per_step > l.max_travel_fraction {
            return Err(err(
                "travel per step exceeds the fraction of R_min",
                l.max_travel_fraction,
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn soil() -> Material {
        Material {
            density: 2203.0,
            shear_modulus: 1.538e6,
            poisson: 0.3,
        }
    }

    #[test]
    fn rayleigh_time_of_seed_paper_soil_is_2_57_ms() {
        let t = rayleigh_time(0.02, &soil());
        assert!((t - 2.57e-3).abs() < 0.01e-3, "{t}");
    }

    #[test]
    fn shell_contact_at_35_m_s_lasts_about_2_4_ms() {
        let shell = Material {
            density: 2700.0,
            shear_modulus: 45e9,
            poisson: 0.3,
        };
        let r = TimeStepReport::new(&soil(), 0.02, &[shell], 34.97, 5e-5);
        assert!(
            (r.hertz_contact_time - 2.4e-3).abs() < 0.15e-3,
            "{}",
            r.hertz_contact_time
        );
    }

    #[test]
    fn paper_step_of_1_ms_is_refused_with_a_smaller_suggestion() {
        let r = TimeStepReport::new(&soil(), 0.02, &[], 34.97, 1e-3);
        match r.check_time_step(&TimeStepLimits::default()) {
            Err(StabilityError::TimeStepTooLarge { suggested, .. }) => {
                assert!(suggested < 1e-4);
                let ok = TimeStepReport::new(&soil(), 0.02, &[], 34.97, suggested);
                assert!(ok.check_time_step(&TimeStepLimits::default()).is_ok());
            }
            other => panic!("expected refusal, got {other:?}"),
        }
    }
}
