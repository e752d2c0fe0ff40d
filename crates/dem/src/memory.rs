//! What a world of n particles will hold in memory, estimated before it is
//! built (`cosim validate` and `cosim run` set it against the machine's
//! available memory).
//!
//! The estimate follows the structure-of-arrays layout of
//! [`crate::world::World`] (counted by [`crate::world::World::memory_bytes`]):
//! per particle six 3-vectors (position, velocity, angular velocity, force,
//! torque, position at the last rebuild), radius, 1/m, 1/I, id and four
//! body-contact history slots; per neighbour pair three indices, four
//! 3-vectors of history and reactions and two flags, held twice (current
//! and spare list); and the wavefront groups' saved copies of both. A
//! settled bed's world holds about 1050 B per particle
//! (`crates/dem/tests/memory_estimate.rs`). It is an estimate: the pair
//! count follows the packing and the contacts of an impact, and preparing
//! the bed holds its insertion arrays besides.

/// Estimated bytes a world holds per particle \[B\]: twice what a settled
/// bed's world measures, for the pairs an impact adds and the bed
/// preparation (a test keeps it above the measured figure and within four
/// times it).
pub const ESTIMATED_BYTES_PER_PARTICLE: u64 = 2048;

/// Estimated bytes a world of `particles` holds \[B\].
pub fn estimated_bytes(particles: usize) -> u64 {
    ESTIMATED_BYTES_PER_PARTICLE.saturating_mul(particles as u64)
}
