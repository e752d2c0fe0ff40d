//! Data plane: fixed-layout payloads exchanged every coupling step.
//!
//! All fields are little-endian on the supported (x86-64, aarch64) targets;
//! the byte layout is pinned by golden-byte tests and written out in
//! `docs/PROTOCOL.md`. Each sample carries a [`StepHeader`] user header and a
//! slice with one element per coupled body, in scene order. Poses and
//! wrenches also serialise (serde) into checkpoint files.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// User header of every data-plane sample (24 bytes).
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("cosim::StepHeader")]
#[repr(C)]
pub struct StepHeader {
    /// Coupling step index the data belongs to.
    pub step: u64,
    /// Simulated time the data refers to \[s\] (end of the interval).
    pub time: f64,
    /// Number of bodies in the slice.
    pub n_bodies: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

/// Multibody → DEM: state of one body at the end of a coupling interval,
/// world frame (112 bytes).
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("cosim::BodyPose")]
#[repr(C)]
pub struct BodyPose {
    /// Index of the body in the scene's `bodies` list.
    pub body_id: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Reference point \[m\].
    pub position: [f64; 3],
    /// Unit quaternion (w, x, y, z), body → world.
    pub orientation: [f64; 4],
    /// Velocity of the reference point [m/s].
    pub velocity: [f64; 3],
    /// Angular velocity [rad/s].
    pub angular_velocity: [f64; 3],
}

/// DEM → multibody: contact load on one body over a coupling interval, world
/// frame (640 bytes). Force and torque are interval averages (impulse ÷
/// interval), so momentum crosses the interface exactly. Stiffness and
/// damping are the interface Jacobian at the interval's end state, 6×6
/// row-major over (x, y, z, θx, θy, θz) of the reference point; all zero
/// from a DEM solver that does not compute them (a multibody solver may
/// ignore them).
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("cosim::BodyWrench")]
#[repr(C)]
pub struct BodyWrench {
    /// Index of the body in the scene's `bodies` list.
    pub body_id: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// Mean contact force \[N\].
    pub force: [f64; 3],
    /// Mean contact torque about the body reference point [N·m].
    pub torque: [f64; 3],
    /// Largest instantaneous contact-force magnitude within the interval \[N\].
    pub peak_force: f64,
    /// K = ∂(force, torque)/∂(position, rotation) [N/m, N/rad; N·m/m, N·m/rad].
    pub stiffness: [[f64; 6]; 6],
    /// C = ∂(force, torque)/∂(velocity, angular velocity)
    /// [N·s/m, N·s/rad; N·m·s/m, N·m·s/rad].
    pub damping: [[f64; 6]; 6],
}

/// A data-plane sample that must be refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DataError {
    #[error("{what} for step {got}, expected step {expected}")]
    WrongStep {
        what: &'static str,
        expected: u64,
        got: u64,
    },
    #[error("{what} for step {step} carries {got} bodies, expected {expected}")]
    WrongLength {
        what: &'static str,
        step: u64,
        expected: usize,
        got: usize,
    },
    #[error("{what} for step {step}: element {index} names body {got}, expected {index}")]
    WrongBody {
        what: &'static str,
        step: u64,
        index: usize,
        got: u32,
    },
    #[error("{what} for step {step}: non-finite {field} of body {body}: {value}")]
    NonFinite {
        what: &'static str,
        step: u64,
        body: u32,
        field: &'static str,
        /// The field's components as received, e.g. `[0.0, 0.0, NaN]`.
        value: String,
    },
}

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Field-level checks of one element, shared by poses and wrenches.
pub trait CheckedElement {
    const WHAT: &'static str;
    fn body_id(&self) -> u32;
    /// Name and components of the first non-finite field, if any.
    fn non_finite_field(&self) -> Option<(&'static str, &[f64])>;
}

impl CheckedElement for BodyPose {
    const WHAT: &'static str = "pose sample";
    fn body_id(&self) -> u32 {
        self.body_id
    }
    fn non_finite_field(&self) -> Option<(&'static str, &[f64])> {
        [
            ("position", &self.position[..]),
            ("orientation", &self.orientation[..]),
            ("velocity", &self.velocity[..]),
            ("angular_velocity", &self.angular_velocity[..]),
        ]
        .into_iter()
        .find(|(_, v)| !all_finite(v))
    }
}

impl CheckedElement for BodyWrench {
    const WHAT: &'static str = "wrench sample";
    fn body_id(&self) -> u32 {
        self.body_id
    }
    fn non_finite_field(&self) -> Option<(&'static str, &[f64])> {
        [
            ("force", &self.force[..]),
            ("torque", &self.torque[..]),
            ("peak_force", std::slice::from_ref(&self.peak_force)),
            ("stiffness", self.stiffness.as_flattened()),
            ("damping", self.damping.as_flattened()),
        ]
        .into_iter()
        .find(|(_, v)| !all_finite(v))
    }
}

/// Checks a received sample: the step it belongs to, its length (in the header
/// and in the slice), body order and finiteness.
pub fn check_sample<T: CheckedElement>(
    header: &StepHeader,
    items: &[T],
    expected_step: u64,
    expected_bodies: usize,
) -> Result<(), DataError> {
    if header.step != expected_step {
        return Err(DataError::WrongStep {
            what: T::WHAT,
            expected: expected_step,
            got: header.step,
        });
    }
    for got in [header.n_bodies as usize, items.len()] {
        if got != expected_bodies {
            return Err(DataError::WrongLength {
                what: T::WHAT,
                step: header.step,
                expected: expected_bodies,
                got,
            });
        }
    }
    for (index, item) in items.iter().enumerate() {
        if item.body_id() as usize != index {
            return Err(DataError::WrongBody {
                what: T::WHAT,
                step: header.step,
                index,
                got: item.body_id(),
            });
        }
        if let Some((field, value)) = item.non_finite_field() {
            return Err(DataError::NonFinite {
                what: T::WHAT,
                step: header.step,
                body: item.body_id(),
                field,
                value: format!("{value:?}"),
            });
        }
    }
    Ok(())
}

impl BodyPose {
    /// Whether `self` and `other` are the same to the bit (−0 ≠ +0, and a
    /// NaN equals a NaN of the same payload), as bitwise-restart checks need.
    pub fn bitwise_eq(&self, other: &Self) -> bool {
        let bits = |p: &Self| {
            let mut b = [0u64; 13];
            let values = p
                .position
                .iter()
                .chain(&p.orientation)
                .chain(&p.velocity)
                .chain(&p.angular_velocity);
            for (slot, v) in b.iter_mut().zip(values) {
                *slot = v.to_bits();
            }
            b
        };
        self.body_id == other.body_id
            && self.reserved == other.reserved
            && bits(self) == bits(other)
    }
}
