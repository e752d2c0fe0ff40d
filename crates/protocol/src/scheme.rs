//! Coupling schemes, in one place: the order the orchestrator advances the
//! servers in each coupling step, which step's peer data each server uses,
//! and how the DEM side moves a body it has no end pose for.
//!
//! The orchestrator configures the scheme (`[coupling] scheme` of the
//! scene); the server loop ([`crate::server::serve`]) and the adapters apply
//! what this module says. Step k spans the interval [t_k, t_k+1].
//!
//! | scheme | order in step k | multibody uses | DEM uses |
//! |---|---|---|---|
//! | serial (Gauss–Seidel) | multibody, then DEM | wrench of k−1 | pose of k (the interval's end) |
//! | parallel (Jacobi) | both at once | wrench of k−1 | pose of k−1, extrapolated over the interval |
//! | implicit | multibody, then DEM, repeated | wrench of k (the orchestrator's iterate) | pose of k |
//!
//! In the implicit scheme the orchestrator repeats step k (a second
//! `Advance{k}` after `Done{k}`: each server returns to its state at t_k)
//! until the wrench the DEM side returns agrees with the one the multibody
//! side was given; the multibody side reads that wrench from the
//! orchestrator ([`crate::names::RunNames::coupled_wrenches`]), not from
//! the DEM side.
//!
//! On step 0 a lagging side has no peer data: the wrench is zero, and the
//! DEM side extrapolates the body's initial state.

use nalgebra::{UnitQuaternion, Vector3};

use crate::control::Role;
pub use cosim_scene::Scheme;

/// The servers that advance step k, stage by stage: the servers of one
/// stage advance at once, and a stage starts once the one before it is done.
/// `roles` are the servers the run has; absent ones are left out.
pub fn stages(scheme: Scheme, roles: &[Role]) -> Vec<Vec<Role>> {
    match scheme {
        Scheme::Serial | Scheme::Implicit => [Role::Multibody, Role::Dem]
            .into_iter()
            .filter(|r| roles.contains(r))
            .map(|r| vec![r])
            .collect(),
        Scheme::Parallel => vec![roles.to_vec()],
    }
}

/// Which step's peer data the server of `role` uses in step `step`, or
/// `None` when it uses none (no peer, or step 0 of a lagging side).
pub fn input_step(scheme: Scheme, role: Role, peer_present: bool, step: u64) -> Option<u64> {
    if !peer_present {
        return None;
    }
    match (role, scheme) {
        (Role::Dem, Scheme::Serial) | (_, Scheme::Implicit) => Some(step),
        (Role::Dem, Scheme::Parallel) | (Role::Multibody, _) => step.checked_sub(1),
    }
}

/// Where the DEM side takes a coupled body over one interval.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DemTarget {
    /// To the received pose: the multibody state at the interval's end.
    Received,
    /// From the received pose (or, on step 0, the body's current state) at
    /// constant velocity over the interval: [`extrapolate`].
    Extrapolated,
}

/// The DEM side's target for a coupled body under `scheme`.
pub fn dem_target(scheme: Scheme) -> DemTarget {
    match scheme {
        Scheme::Serial | Scheme::Implicit => DemTarget::Received,
        Scheme::Parallel => DemTarget::Extrapolated,
    }
}

/// Constant-velocity extrapolation of a rigid state over `dt` \[s\]:
/// x' = x + v dt, q' = exp(ω dt) q (ω in world axes [rad/s]).
pub fn extrapolate(
    position: Vector3<f64>,
    orientation: UnitQuaternion<f64>,
    velocity: Vector3<f64>,
    angular_velocity: Vector3<f64>,
    dt: f64,
) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let rot = UnitQuaternion::from_scaled_axis(angular_velocity * dt);
    (position + velocity * dt, rot * orientation)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serial_runs_multibody_first_and_parallel_runs_both_at_once() {
        let both = [Role::Multibody, Role::Dem];
        assert_eq!(
            stages(Scheme::Serial, &both),
            vec![vec![Role::Multibody], vec![Role::Dem]]
        );
        assert_eq!(stages(Scheme::Parallel, &both), vec![both.to_vec()]);
        assert_eq!(
            stages(Scheme::Implicit, &both),
            stages(Scheme::Serial, &both)
        );
        assert_eq!(stages(Scheme::Serial, &[Role::Dem]), vec![vec![Role::Dem]]);
    }

    #[test]
    fn only_the_serial_dem_side_and_the_implicit_sides_use_data_of_their_own_step() {
        use Role::*;
        assert_eq!(input_step(Scheme::Serial, Dem, true, 0), Some(0));
        assert_eq!(input_step(Scheme::Serial, Dem, true, 5), Some(5));
        assert_eq!(input_step(Scheme::Parallel, Dem, true, 0), None);
        assert_eq!(input_step(Scheme::Parallel, Dem, true, 5), Some(4));
        for role in [Dem, Multibody] {
            assert_eq!(input_step(Scheme::Implicit, role, true, 0), Some(0));
            assert_eq!(input_step(Scheme::Implicit, role, true, 5), Some(5));
        }
        for s in [Scheme::Serial, Scheme::Parallel] {
            assert_eq!(input_step(s, Multibody, true, 0), None);
            assert_eq!(input_step(s, Multibody, true, 5), Some(4));
            assert_eq!(input_step(s, Multibody, false, 5), None);
            assert_eq!(input_step(s, Dem, false, 5), None);
        }
    }

    #[test]
    fn extrapolation_moves_and_turns_at_constant_rates() {
        let (x, q) = extrapolate(
            Vector3::new(1.0, 0.0, 0.0),
            UnitQuaternion::identity(),
            Vector3::new(0.0, 2.0, 0.0),
            Vector3::new(0.0, 0.0, std::f64::consts::PI),
            0.5,
        );
        assert_eq!(x, Vector3::new(1.0, 1.0, 0.0));
        assert!((q.angle() - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    }
}
