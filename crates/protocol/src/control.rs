//! Control plane: orchestrator ↔ each server.
//!
//! Messages are serde types encoded with bincode 2 in a fixed configuration
//! ([`BINCODE_CONFIG`]: little endian, fixed-width integers), so a solver in
//! another language decodes them with plain struct unpacking: an enum is its
//! variant index as `u32`, a `String` or `Vec` a `u64` length then the items,
//! an `f64` 8 bytes IEEE-754, an `Option` one byte 0/1 then the value.

use crate::bed_report::BedReport;
use serde::{Deserialize, Serialize};

/// Encoding of every control message.
pub const BINCODE_CONFIG: bincode::config::Configuration<
    bincode::config::LittleEndian,
    bincode::config::Fixint,
    bincode::config::Limit<MAX_CONTROL_BYTES>,
> = bincode::config::standard()
    .with_little_endian()
    .with_fixed_int_encoding()
    .with_limit::<MAX_CONTROL_BYTES>();

/// Largest control message accepted \[bytes\].
pub const MAX_CONTROL_BYTES: usize = 64 * 1024;

/// The two server roles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Role {
    Dem,
    Multibody,
}

impl Role {
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Dem => "dem",
            Role::Multibody => "multibody",
        }
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What a server reports after each step. Energies in joules.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Kinetic energy of everything the server integrates \[J\].
    pub kinetic_energy: f64,
    /// Energy the server's models have dissipated so far \[J\].
    pub dissipated_energy: f64,
    /// Number of active contacts (DEM) or constraint-violation norm (multibody).
    pub contacts: u64,
    /// Largest overlap over the smaller radius (DEM), 0 otherwise.
    pub max_overlap_ratio: f64,
    /// Constraint violation norm (multibody) [m or rad].
    pub constraint_violation: f64,
    /// Wall time the server spent on this step \[s\].
    pub step_wall_s: f64,
    /// Further named figures, solver-specific.
    pub values: Vec<(String, f64)>,
}

/// Every control-plane message.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ControlMessage {
    /// Orchestrator → server: the run this server must join.
    Hello {
        protocol_version: u32,
        role: Role,
        run_id: String,
        scene_digest: String,
    },
    /// Server → orchestrator: model built, ready for step 0.
    Ready {
        protocol_version: u32,
        role: Role,
        scene_digest: String,
        /// Free text naming the implementation, e.g. "cosim-multibody 0.1.0".
        solver: String,
        /// The bed a DEM server runs on; `None` from a multibody server.
        bed: Option<BedReport>,
    },
    /// Orchestrator → server: advance the coupling interval `step`, from time
    /// `t` \[s\] by `dt` \[s\].
    Advance { step: u64, t: f64, dt: f64 },
    /// Server → orchestrator: interval `step` is done and its data published.
    Done { step: u64, diagnostics: Diagnostics },
    /// Orchestrator → server: write final output, release resources, exit 0.
    Shutdown,
    /// Either direction: the sender cannot go on.
    Error { reason: String },
    /// Orchestrator → server, between steps: steps `0..step` are done; write
    /// the state from which a restored server continues with `Advance{step}`
    /// to the file `path` (atomically: a temporary file, then a rename).
    Checkpoint { step: u64, path: String },
    /// Server → orchestrator: the state of `Checkpoint{step}` is in its file.
    CheckpointDone { step: u64 },
    /// Server → orchestrator, answering `Checkpoint`: this server cannot
    /// write checkpoints, so the run goes on without any.
    CheckpointUnsupported { reason: String },
    /// Orchestrator → server, after `Ready` and before any `Advance`: load
    /// the state a `Checkpoint{step, path}` wrote; the next command is
    /// `Advance{step}`.
    Restore { step: u64, path: String },
    /// Server → orchestrator: the state of `Restore{step}` is loaded.
    Restored { step: u64 },
}

/// A control message that could not be decoded.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DecodeError {
    #[error("malformed control message ({len} bytes): {detail}")]
    Malformed { len: usize, detail: String },
    #[error("control message has {extra} trailing bytes after a complete {kind} message")]
    TrailingBytes { kind: &'static str, extra: usize },
}

impl ControlMessage {
    /// Name of the variant, for logs and errors.
    pub fn kind(&self) -> &'static str {
        match self {
            ControlMessage::Hello { .. } => "Hello",
            ControlMessage::Ready { .. } => "Ready",
            ControlMessage::Advance { .. } => "Advance",
            ControlMessage::Done { .. } => "Done",
            ControlMessage::Shutdown => "Shutdown",
            ControlMessage::Error { .. } => "Error",
            ControlMessage::Checkpoint { .. } => "Checkpoint",
            ControlMessage::CheckpointDone { .. } => "CheckpointDone",
            ControlMessage::CheckpointUnsupported { .. } => "CheckpointUnsupported",
            ControlMessage::Restore { .. } => "Restore",
            ControlMessage::Restored { .. } => "Restored",
        }
    }

    /// Encodes into `out` (cleared first).
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        out.clear();
        bincode::serde::encode_into_std_write(self, out, BINCODE_CONFIG)
            .expect("control messages always encode into a Vec");
    }

    pub fn encode(&self) -> Vec<u8> {
        let mut v = Vec::new();
        self.encode_into(&mut v);
        v
    }

    /// Decodes one whole message; trailing bytes or any malformation is an error.
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        let (msg, used): (ControlMessage, usize) =
            bincode::serde::decode_from_slice(bytes, BINCODE_CONFIG).map_err(|e| {
                DecodeError::Malformed {
                    len: bytes.len(),
                    detail: e.to_string(),
                }
            })?;
        if used != bytes.len() {
            return Err(DecodeError::TrailingBytes {
                kind: msg.kind(),
                extra: bytes.len() - used,
            });
        }
        if let ControlMessage::Advance { t, dt, .. } = &msg {
            if !t.is_finite() || !dt.is_finite() || *dt <= 0.0 {
                return Err(DecodeError::Malformed {
                    len: bytes.len(),
                    detail: format!("Advance with t = {t}, dt = {dt}"),
                });
            }
        }
        if let ControlMessage::Checkpoint { path, .. } | ControlMessage::Restore { path, .. } = &msg
        {
            if path.is_empty() {
                return Err(DecodeError::Malformed {
                    len: bytes.len(),
                    detail: format!("{} with an empty path", msg.kind()),
                });
            }
        }
        Ok(msg)
    }
}

/// Checks a Hello against this server's version, role and scene digest.
pub fn check_hello(
    msg: &ControlMessage,
    my_role: Role,
    my_digest: &str,
) -> Result<String, HandshakeError> {
    match msg {
        ControlMessage::Hello {
            protocol_version,
            role,
            run_id,
            scene_digest,
        } => {
            if *protocol_version != crate::PROTOCOL_VERSION {
                return Err(HandshakeError::Version {
                    ours: crate::PROTOCOL_VERSION,
                    theirs: *protocol_version,
                });
            }
            if *role != my_role {
                return Err(HandshakeError::Role {
                    ours: my_role,
                    theirs: *role,
                });
            }
            if scene_digest != my_digest {
                return Err(HandshakeError::Digest {
                    ours: my_digest.to_string(),
                    theirs: scene_digest.clone(),
                });
            }
            Ok(run_id.clone())
        }
        other => Err(HandshakeError::Unexpected {
            expected: "Hello",
            got: other.kind(),
        }),
    }
}

/// A handshake that must be refused; the message names both values.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum HandshakeError {
    #[error("protocol version mismatch: ours {ours}, peer's {theirs}")]
    Version { ours: u32, theirs: u32 },
    #[error("role mismatch: this process is {ours}, the peer addressed {theirs}")]
    Role { ours: Role, theirs: Role },
    #[error("scene digest mismatch: ours {ours}, peer's {theirs}")]
    Digest { ours: String, theirs: String },
    #[error("expected {expected}, got {got}")]
    Unexpected {
        expected: &'static str,
        got: &'static str,
    },
}
