//! What the adapter asks of an instantiated co-simulation FMU, whichever
//! FMI version it implements ([`crate::instance::Instance`] for FMI 2.0,
//! [`crate::instance3::Instance3`] for FMI 3.0).

use crate::error::CallError;

/// One FMU instance in co-simulation: initialise, exchange Float64 (Real)
/// values, step, and save or restore its state as bytes. Dropping it frees
/// the instance (terminated first, once initialised).
pub trait CoSimulation {
    /// Sets the `parameters` (value reference, value) and initialises the
    /// instance at `start_time` \[s\] (no tolerance, no stop time).
    fn initialise(&mut self, start_time: f64, parameters: &[(u32, f64)]) -> Result<(), CallError>;
    /// Sets `values[i]` to the variable `vrs[i]`.
    fn set_real(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), CallError>;
    /// Reads the variables `vrs` into `values`.
    fn get_real(&self, vrs: &[u32], values: &mut [f64]) -> Result<(), CallError>;
    /// One communication step from `t` by `h` \[s\].
    fn do_step(&mut self, t: f64, h: f64) -> Result<(), CallError>;
    /// Whether the FMU can save and restore its state as bytes.
    fn can_serialize_state(&self) -> bool;
    /// The FMU's state, serialized.
    fn serialize_state(&self) -> Result<Vec<u8>, CallError>;
    /// Restores a state that [`CoSimulation::serialize_state`] returned.
    fn restore_state(&mut self, bytes: &[u8]) -> Result<(), CallError>;
}
