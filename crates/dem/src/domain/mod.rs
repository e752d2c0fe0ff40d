//! Domain decomposition over several processes (ranks): the transport a
//! [`DistributedWorld`](crate::world::DistributedWorld) needs ([`Comm`]),
//! an in-process one for tests ([`ThreadComm`]), and the byte packing of
//! what the ranks exchange ([`wire`]).
//!
//! An MPI transport lives with the DEM server (feature `mpi` of
//! `cosim-dem-server`); the engine itself does not depend on MPI.

mod comm;
mod thread_comm;
pub mod wire;

pub use comm::Comm;
pub use thread_comm::ThreadComm;
