#![forbid(unsafe_code)]
//! # cosim-multibody — rigid multibody engine
//!
//! Rigid bodies (Newton–Euler with gyroscopic term, unit-quaternion
//! orientation), joints on marker frames enforced by Lagrange multipliers
//! (seed paper eqs. 8–9: `M q̈ + Φ_qᵀ λ − Q = 0`, `Φ(q) = 0`), force elements,
//! prescribed motions, explicit and implicit integrators and an energy audit.
//! SI units throughout.
//!
//! ## API used by the co-simulation server
//!
//! ```
//! use cosim_multibody::*;
//! use nalgebra::{Matrix3, UnitQuaternion, Vector3};
//!
//! let mut b = SystemBuilder::new(Vector3::new(0.0, 0.0, -9.81));
//! let shell = b.add_body(BodyDef {
//!     name: "shell".into(),
//!     mass: 12.05,
//!     inertia: Matrix3::from_diagonal_element(0.8),
//!     com_offset: Vector3::zeros(),
//!     position: Vector3::new(0.0, 0.0, 1.0),
//!     orientation: UnitQuaternion::identity(),
//!     velocity: Vector3::new(0.0, 0.0, -34.97),
//!     angular_velocity: Vector3::zeros(),
//! });
//! let mut sys = b.build().expect("valid model");
//! assert_eq!(sys.dof(), 6);
//! // every coupling interval: apply the DEM contact wrench, advance, read back
//! sys.set_external_wrench(shell, Vector3::new(0.0, 0.0, 100.0), Vector3::zeros()).unwrap();
//! let report = sys.advance(1e-3, 10, Integrator::VelocityVerlet).unwrap();
//! let s: BodyState = sys.body_state(shell);
//! assert!(s.position.z < 1.0 && report.constraint_violation == 0.0);
//! ```
//!
//! * [`SystemBuilder::new`]`(gravity)`, [`SystemBuilder::add_body`]`(BodyDef) -> BodyId`,
//!   [`SystemBuilder::add_joint`]`(JointDef) -> JointId`,
//!   [`SystemBuilder::add_force`]`(ForceElement) -> usize`,
//!   [`SystemBuilder::add_driver`]`(Driver) -> usize`,
//!   [`SystemBuilder::build`]`() -> Result<System, BuildError>`; [`System::dof`].
//! * [`System::set_external_wrench`]`(body, force_world, torque_world_about_reference_point)`:
//!   held constant over the following `advance` calls (Adams GFORCE equivalent);
//!   [`System::set_external_jacobian`]`(body, Some(WrenchJacobian))` makes it
//!   follow the body, linearised with a partner's stiffness and damping.
//! * [`System::advance`]`(dt_total, substeps, Integrator) -> Result<StepReport, StepError>`:
//!   the report carries the constraint violation norm and the [`EnergyAudit`].
//! * [`System::body_state`]`(body) -> BodyState` (reference point, world frame),
//!   [`System::joint_reactions`], [`System::driver_reactions`],
//!   [`System::spring_forces`], [`System::time`].
//!
//! A non-finite state is reported as [`StepError::NonFiniteState`]; the hot
//! loop (`advance`) works only on buffers preallocated at build.
//!
//! ## Modules
//! Model: [`body`], [`joint`], [`constraint`], [`force`], [`driver`],
//! [`time_function`], [`linearized_wrench`]. Assembly: [`build`]. Equations of motion: `kinematics`
//! (body-fixed points), `dynamics` (`u̇ = f(q, u, t)`). Time stepping:
//! [`integrate`], [`system`], [`energy`], [`checkpoint`]. Errors: [`error`].

pub mod body;
pub mod build;
pub mod checkpoint;
pub mod constraint;
pub mod driver;
mod dynamics;
pub mod energy;
pub mod error;
pub mod force;
pub mod integrate;
pub mod joint;
mod kinematics;
mod linalg;
pub mod linearized_wrench;
pub mod system;
pub mod time_function;

pub use body::{BodyDef, BodyId, BodyState};
pub use build::SystemBuilder;
pub use checkpoint::SystemState;
pub use constraint::{Baumgarte, JointReaction, Projection, Stabilization};
pub use driver::{Driver, JointCoordinate};
pub use energy::EnergyAudit;
pub use error::{BuildError, StepError};
pub use force::{ForceElement, SpringForce};
pub use integrate::Integrator;
pub use joint::{JointDef, JointFrame, JointId, JointKind, JointLimit, Marker};
pub use linearized_wrench::WrenchJacobian;
pub use system::{StepReport, System};
pub use time_function::{FunctionValue, TimeFunction};
