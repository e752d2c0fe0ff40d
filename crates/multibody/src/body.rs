//! Rigid bodies: mass properties, pose and twist, Newton–Euler equations.
//!
//! A body is described by the user at its **reference point** `r` (world
//! position \[m\]) with orientation `R` (unit quaternion, body → world). The
//! centre of mass (COM) sits at `x = r + R c`, where `c` is the COM offset in
//! the body frame \[m\]. Internally the engine integrates the COM motion, where
//! the Newton–Euler equations decouple:
//!
//! ```text
//! m ẍ = F                                  (N)
//! J_w ω̇ = τ_c − ω × (J_w ω),  J_w = R J Rᵀ   (N·m)
//! ```
//!
//! with `J` the inertia tensor about the COM in the body frame [kg·m²], `ω` the
//! angular velocity in the world frame [rad/s] and `τ_c` the torque about the
//! COM. The orientation obeys `ṗ = ½ (0, ω) ⊗ p`; discrete updates use the
//! exponential map `p⁺ = exp(½ h ω) ⊗ p`, which keeps `|p| = 1`.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Index of a body in a [`System`](crate::System), returned by
/// [`SystemBuilder::add_body`](crate::SystemBuilder::add_body).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct BodyId(pub usize);

/// Definition of a rigid body at assembly time.
#[derive(Debug, Clone)]
pub struct BodyDef {
    /// Name used in reports and errors.
    pub name: String,
    /// Mass `m` \[kg\], must be positive and finite.
    pub mass: f64,
    /// Inertia tensor `J` about the COM, body frame [kg·m²]; symmetric positive definite.
    pub inertia: Matrix3<f64>,
    /// COM offset `c` from the reference point, body frame \[m\].
    pub com_offset: Vector3<f64>,
    /// Reference point position `r`, world frame \[m\].
    pub position: Vector3<f64>,
    /// Orientation (body → world).
    pub orientation: UnitQuaternion<f64>,
    /// Velocity of the reference point, world frame [m/s].
    pub velocity: Vector3<f64>,
    /// Angular velocity, world frame [rad/s].
    pub angular_velocity: Vector3<f64>,
}

impl BodyDef {
    /// A body at rest at `position` with identity orientation, COM at the
    /// reference point.
    pub fn new(
        name: impl Into<String>,
        mass: f64,
        inertia: Matrix3<f64>,
        position: Vector3<f64>,
    ) -> Self {
        BodyDef {
            name: name.into(),
            mass,
            inertia,
            com_offset: Vector3::zeros(),
            position,
            orientation: UnitQuaternion::identity(),
            velocity: Vector3::zeros(),
            angular_velocity: Vector3::zeros(),
        }
    }
}

/// Kinematic state of a body, all world frame, at its reference point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BodyState {
    /// Reference point position \[m\].
    pub position: Vector3<f64>,
    /// Orientation (body → world).
    pub orientation: UnitQuaternion<f64>,
    /// Reference point velocity [m/s].
    pub velocity: Vector3<f64>,
    /// Angular velocity [rad/s].
    pub angular_velocity: Vector3<f64>,
}

/// Mass properties of a body, fixed after build.
#[derive(Debug, Clone)]
pub(crate) struct RigidBody {
    pub name: String,
    pub mass: f64,
    pub inertia: Matrix3<f64>,
    pub inertia_inv: Matrix3<f64>,
    pub com_offset: Vector3<f64>,
}

/// Generalised coordinates and velocities of all bodies (COM based).
#[derive(Debug, Clone, Default)]
pub(crate) struct State {
    /// COM positions `x` \[m\].
    pub x: Vec<Vector3<f64>>,
    /// Orientations.
    pub p: Vec<UnitQuaternion<f64>>,
    /// COM velocities [m/s].
    pub v: Vec<Vector3<f64>>,
    /// Angular velocities, world [rad/s].
    pub w: Vec<Vector3<f64>>,
}

impl State {
    pub fn with_len(n: usize) -> Self {
        State {
            x: vec![Vector3::zeros(); n],
            p: vec![UnitQuaternion::identity(); n],
            v: vec![Vector3::zeros(); n],
            w: vec![Vector3::zeros(); n],
        }
    }

    /// Copies `other` into `self` without reallocating.
    pub fn copy_from(&mut self, other: &State) {
        self.x.copy_from_slice(&other.x);
        self.p.copy_from_slice(&other.p);
        self.v.copy_from_slice(&other.v);
        self.w.copy_from_slice(&other.w);
    }

    pub fn is_finite(&self, b: usize) -> bool {
        let q = self.p[b].quaternion();
        self.x[b].iter().all(|c| c.is_finite())
            && self.v[b].iter().all(|c| c.is_finite())
            && self.w[b].iter().all(|c| c.is_finite())
            && q.coords.iter().all(|c| c.is_finite())
    }
}

/// Whether all three components of `v` are finite.
pub(crate) fn finite3(v: &Vector3<f64>) -> bool {
    v.iter().all(|c| c.is_finite())
}

/// Rotates `p` by the world-frame rotation vector `theta` \[rad\]:
/// `p⁺ = exp(θ) ⊗ p` (exponential map of SO(3)).
pub(crate) fn rotate_world(p: &UnitQuaternion<f64>, theta: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(*theta) * p
}

impl RigidBody {
    /// World inertia `J_w = R J Rᵀ` [kg·m²].
    pub fn inertia_world(&self, r: &Matrix3<f64>) -> Matrix3<f64> {
        r * self.inertia * r.transpose()
    }

    /// World inverse inertia `J_w⁻¹ = R J⁻¹ Rᵀ` [1/(kg·m²)].
    pub fn inertia_inv_world(&self, r: &Matrix3<f64>) -> Matrix3<f64> {
        r * self.inertia_inv * r.transpose()
    }

    /// Kinetic energy `½ m |v|² + ½ ωᵀ J_w ω` \[J\].
    pub fn kinetic_energy(&self, r: &Matrix3<f64>, v: &Vector3<f64>, w: &Vector3<f64>) -> f64 {
        0.5 * self.mass * v.norm_squared() + 0.5 * w.dot(&(self.inertia_world(r) * w))
    }

    /// Converts a user (reference point) state to the internal COM state.
    pub fn com_from_reference(
        &self,
        pos: &Vector3<f64>,
        q: &UnitQuaternion<f64>,
        vel: &Vector3<f64>,
        w: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let arm = q * self.com_offset;
        (pos + arm, vel + w.cross(&arm))
    }

    /// Converts the internal COM state back to the reference point.
    pub fn reference_from_com(
        &self,
        x: &Vector3<f64>,
        q: &UnitQuaternion<f64>,
        v: &Vector3<f64>,
        w: &Vector3<f64>,
    ) -> BodyState {
        let arm = q * self.com_offset;
        BodyState {
            position: x - arm,
            orientation: *q,
            velocity: v - w.cross(&arm),
            angular_velocity: *w,
        }
    }
}
