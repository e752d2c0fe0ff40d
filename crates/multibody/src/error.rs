//! Errors of model assembly ([`BuildError`]) and of stepping ([`StepError`]).

use thiserror::Error;

/// Errors found while building a [`System`](crate::System).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum BuildError {
    /// Mass not positive or not finite.
    #[error("body '{body}': mass {mass} kg must be positive and finite")]
    InvalidMass {
        /// Body name.
        body: String,
        /// Offending mass \[kg\].
        mass: f64,
    },
    /// Inertia tensor not symmetric positive definite (singular mass matrix).
    #[error("body '{body}': inertia tensor is not symmetric positive definite (eigenvalues {eigenvalues:?} kg·m², asymmetry {asymmetry})")]
    SingularInertia {
        /// Body name.
        body: String,
        /// Eigenvalues of the symmetric part [kg·m²].
        eigenvalues: [f64; 3],
        /// `max |J − Jᵀ|` [kg·m²].
        asymmetry: f64,
    },
    /// A non-finite number in the input.
    #[error("non-finite input: {what}")]
    NonFinite {
        /// What was not finite.
        what: String,
    },
    /// A body id that does not exist.
    #[error("{context}: unknown body index {index} (system has {count} bodies)")]
    UnknownBody {
        /// Element referring to it.
        context: String,
        /// Index given.
        index: usize,
        /// Number of bodies.
        count: usize,
    },
    /// A joint id that does not exist.
    #[error("{context}: unknown joint index {index}")]
    UnknownJoint {
        /// Element referring to it.
        context: String,
        /// Index given.
        index: usize,
    },
    /// Joint or driver definition not meaningful.
    #[error("'{name}': {reason}")]
    InvalidDefinition {
        /// Element name.
        name: String,
        /// Reason.
        reason: String,
    },
    /// The initial configuration violates a constraint.
    #[error(
        "'{constraint}': initial constraint violation {residual:e} exceeds tolerance {tolerance:e}"
    )]
    InitialConstraintViolation {
        /// Joint or driver name.
        constraint: String,
        /// `max |Φ|` of its rows [m or rad].
        residual: f64,
        /// Allowed violation.
        tolerance: f64,
    },
    /// Assembly (projection of the initial configuration) did not converge.
    #[error("assembly did not converge: residual {residual:e}")]
    AssemblyFailed {
        /// Remaining `max |Φ|`.
        residual: f64,
    },
}

/// Errors raised while stepping.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum StepError {
    /// The state became non-finite (NaN or infinity).
    #[error("non-finite state of body '{body}' at t = {time} s")]
    NonFiniteState {
        /// Body name.
        body: String,
        /// Time of detection \[s\].
        time: f64,
    },
    /// A non-finite input value.
    #[error("non-finite input: {what}")]
    NonFiniteInput {
        /// What was not finite.
        what: String,
    },
    /// A body id that does not exist.
    #[error("unknown body index {index}")]
    UnknownBody {
        /// Index given.
        index: usize,
    },
    /// `dt_total` not positive/finite or zero substeps.
    #[error("invalid step: dt_total = {dt_total} s, substeps = {substeps}")]
    InvalidStep {
        /// Requested interval \[s\].
        dt_total: f64,
        /// Requested substeps.
        substeps: usize,
    },
    /// Newton iterations of the implicit integrator did not converge.
    #[error("Newton iterations did not converge at t = {time} s after {iterations} iterations (residual {residual:e})")]
    NewtonDiverged {
        /// Time \[s\].
        time: f64,
        /// Iterations made.
        iterations: usize,
        /// Last residual norm.
        residual: f64,
    },
    /// Newton iteration matrix singular.
    #[error("singular Newton iteration matrix at t = {time} s")]
    SingularIterationMatrix {
        /// Time \[s\].
        time: f64,
    },
    /// Position projection could not reach the tolerance.
    #[error("constraint projection failed at t = {time} s: residual {residual:e}")]
    ProjectionFailed {
        /// Time \[s\].
        time: f64,
        /// Remaining `max |Φ|`.
        residual: f64,
    },
}
