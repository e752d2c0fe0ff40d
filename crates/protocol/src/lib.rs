//! The co-simulation protocol: what crosses between the orchestrator, the DEM
//! server and the multibody server, and how.
//!
//! * [`control`]: the control plane (handshake, advance/done, shutdown, error),
//!   serde + bincode 2 with a fixed, documented encoding.
//! * [`bed_report`]: the settled bed a DEM server reports in its `Ready`.
//! * [`wire`]: the data plane, fixed-layout `#[repr(C)]` payloads sent zero-copy
//!   every coupling step between the servers.
//! * [`names`]: per-run service names and the iceoryx2 resource prefix.
//! * [`transport`]: the iceoryx2 ports and the deadline-bounded wait.
//! * [`server`]: the server role's loop, written once for both roles.
//! * [`solver`]: the seam to a solver: the [`solver::Solver`] trait and its
//!   typed errors.
//! * [`controller`]: the orchestrator's side of the control plane, written
//!   once for the lock-step run and the conformance kit.
//! * [`scheme`]: the coupling schemes: who steps when, on which step's data.
//! * [`conformance`]: the conformance kit's checks, as data.
//! * [`cleanup`]: removal of a run's stale shared-memory resources.
//! * [`node_counter`]: the run's node-counter segment, created owner-only.
//! * [`checkpoint`]: the versioned, atomically written checkpoint files.
//!
//! `docs/PROTOCOL.md` at the repository root is the normative description.

// One unsafe call, in `node_counter` (naming a storage type as iceoryx2 does).
#![deny(unsafe_code)]

pub mod bed_report;
pub mod checkpoint;
pub mod cleanup;
pub mod conformance;
pub mod control;
pub mod controller;
pub mod names;
pub mod node_counter;
pub mod scheme;
pub mod server;
pub mod solver;
pub mod transport;
pub mod wire;

/// Version of the protocol. A peer announcing another version is refused.
/// Version 2 added the checkpoint messages (`Checkpoint` … `Restored`);
/// version 3 the bed report in `Ready` (it was named figures in every `Done`);
/// version 4 the interface Jacobian (stiffness, damping) in `BodyWrench`.
pub const PROTOCOL_VERSION: u32 = 4;

pub use bed_report::BedReport;
pub use control::{ControlMessage, DecodeError, Diagnostics, Role};
pub use names::RunNames;
pub use wire::{BodyPose, BodyWrench, StepHeader};
