//! The seam between the server loop and a solver: what an adapter
//! provides ([`Solver`]) and how it says what went wrong ([`SolverError`]).

use iceoryx2::prelude::ZeroCopySend;
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::bed_report::BedReport;
use crate::control::Diagnostics;
use crate::wire::CheckedElement;

/// The underlying error of a solver failure (the engine's own typed error,
/// an I/O error, or a message).
pub type Source = Box<dyn std::error::Error + Send + Sync>;

/// Why a solver could not do what the server loop asked. The variant says
/// which operation failed; its source says why.
#[derive(Debug, thiserror::Error)]
pub enum SolverError {
    /// The model could not be built from the scene.
    #[error("{0}")]
    Build(Source),
    /// An interval could not be integrated (an unstable or non-finite
    /// state, a missing input, a limit of the engine).
    #[error("{0}")]
    Step(Source),
    /// A result file (snapshot, final output) could not be written.
    #[error("{what}: {source}")]
    Output {
        what: String,
        source: std::io::Error,
    },
    /// The solver's state could not be saved or restored.
    #[error("{0}")]
    State(Source),
    /// The solver does not support checkpoints.
    #[error("{solver} cannot {action} checkpoints")]
    Unsupported {
        solver: String,
        action: &'static str,
    },
}

/// What a server adapter provides.
pub trait Solver {
    /// Data this role receives from its peer each step (poses or wrenches).
    type Input: std::fmt::Debug
        + ZeroCopySend
        + Copy
        + Default
        + CheckedElement
        + Serialize
        + DeserializeOwned
        + 'static;
    /// Data this role publishes each step.
    type Output: std::fmt::Debug + ZeroCopySend + Copy + Default + 'static;

    /// Number of bodies in every data slice (all scene bodies, scene order).
    fn n_bodies(&self) -> usize;
    /// Free text naming the implementation.
    fn name(&self) -> String;
    /// The bed the model runs on, sent once in `Ready` (a DEM solver's).
    fn bed_report(&self) -> Option<BedReport> {
        None
    }
    /// Which step's peer data interval `step` needs, or `None` when it needs
    /// none (the peer is absent, or this is the first step of a lagging scheme).
    fn input_step(&self, step: u64) -> Option<u64>;
    /// Advances the interval `step` from `t` by `dt` \[s\]. `input` holds the
    /// peer's data (or is empty when [`Solver::input_step`] gave `None`);
    /// `output` must be filled with one element per body.
    fn advance(
        &mut self,
        step: u64,
        t: f64,
        dt: f64,
        input: &[Self::Input],
        output: &mut Vec<Self::Output>,
    ) -> Result<Diagnostics, SolverError>;
    /// Writes final output. Called on Shutdown.
    fn finish(&mut self) -> Result<(), SolverError>;
    /// Whether [`Solver::save_state`] and [`Solver::restore_state`] work. A
    /// solver that cannot checkpoint answers `CheckpointUnsupported`.
    fn supports_checkpoints(&self) -> bool {
        false
    }
    /// Everything the solver needs to continue bitwise as if never stopped,
    /// after the last completed step (the peer data of the next step is kept
    /// by [`crate::server::serve`]).
    fn save_state(&self) -> Result<Vec<u8>, SolverError> {
        Err(SolverError::Unsupported {
            solver: self.name(),
            action: "write",
        })
    }
    /// Replaces the freshly built model's state by one [`Solver::save_state`]
    /// returned.
    fn restore_state(&mut self, _state: &[u8]) -> Result<(), SolverError> {
        Err(SolverError::Unsupported {
            solver: self.name(),
            action: "restore",
        })
    }
}
