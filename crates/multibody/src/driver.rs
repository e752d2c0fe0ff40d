//! Prescribed motion (rheonomic constraints `Φ(q) − f(t) = 0`).
//!
//! * [`Driver::JointCoordinate`]: the revolute/cylindrical angle
//!   `θ = atan2((x_i × x_j)·z_i, x_i·x_j)` \[rad\] or the prismatic/cylindrical
//!   slide `s = z_i·(P_j − P_i)` \[m\] follows `f(t)` (absolute value of the
//!   coordinate, measured between the joint markers).
//! * [`Driver::BodyMotion`]: a body's reference point follows
//!   `r(t) = (f_x, f_y, f_z)` in the world \[m\]; optionally its orientation is
//!   locked to the assembly orientation. The reaction reported for this driver
//!   is the force and torque the prescribed motion needs (one-way coupling).
//!
//! The work done by drivers, `∫ −λᵀ Φ_t dt`, enters the energy audit.

use crate::body::BodyId;
use crate::joint::JointId;
use crate::time_function::TimeFunction;

/// Which coordinate of a joint a driver prescribes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointCoordinate {
    /// Rotation angle about the joint `z` axis \[rad\] (revolute, cylindrical).
    Angle,
    /// Translation along the joint `z` axis \[m\] (prismatic, cylindrical).
    Slide,
}

/// A prescribed motion.
#[derive(Debug, Clone)]
pub enum Driver {
    /// A joint coordinate follows `motion(t)`.
    JointCoordinate {
        /// Name used in reports and errors.
        name: String,
        /// Driven joint.
        joint: JointId,
        /// Driven coordinate.
        coordinate: JointCoordinate,
        /// `f(t)` \[rad\] or \[m\].
        motion: TimeFunction,
    },
    /// A body's reference point follows `position(t)`.
    BodyMotion {
        /// Name used in reports and errors.
        name: String,
        /// Driven body.
        body: BodyId,
        /// World coordinates `x(t), y(t), z(t)` of the reference point \[m\].
        position: [TimeFunction; 3],
        /// Keep the assembly orientation.
        lock_orientation: bool,
    },
}

impl Driver {
    /// Driver name.
    pub fn name(&self) -> &str {
        match self {
            Driver::JointCoordinate { name, .. } | Driver::BodyMotion { name, .. } => name,
        }
    }
}
