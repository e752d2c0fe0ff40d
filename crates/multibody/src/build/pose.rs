//! The bodies' initial pose, from which joint markers and force-element
//! attachments are fixed in the bodies.
//!
//! On body `b` with COM `x`, orientation `p` (rotation `R`) and COM offset
//! `c`: a world frame `(o, A)` becomes the marker `s = Rᵀ (o − x)`, axes
//! `Rᵀ A`; an explicit marker at `r_m` from the reference point sits at
//! `s = r_m − c`; a world point `P` becomes `s = p⁻¹ (P − x)`. On the ground
//! everything stays in world coordinates.

use crate::body::{RigidBody, State};
use crate::joint::{Marker, ResolvedMarker};
use crate::kinematics::Attach;
use nalgebra::{UnitQuaternion, Vector3};

/// Mass properties and initial COM state of all bodies.
#[derive(Clone, Copy)]
pub(super) struct InitialPose<'a> {
    pub bodies: &'a [RigidBody],
    pub state: &'a State,
}

impl InitialPose<'_> {
    /// Marker of the world frame `(origin, orient)` on body `b`.
    pub fn world_marker(
        &self,
        b: Option<usize>,
        origin: &Vector3<f64>,
        orient: &UnitQuaternion<f64>,
    ) -> ResolvedMarker {
        match b {
            Some(b) => {
                let r = self.state.p[b].to_rotation_matrix().into_inner();
                ResolvedMarker {
                    body: Some(b),
                    s: r.transpose() * (origin - self.state.x[b]),
                    axes: r.transpose() * orient.to_rotation_matrix().into_inner(),
                }
            }
            None => ResolvedMarker {
                body: None,
                s: *origin,
                axes: orient.to_rotation_matrix().into_inner(),
            },
        }
    }

    /// The explicit marker `mk` of body `b`, relative to its COM.
    pub fn body_marker(&self, b: Option<usize>, mk: &Marker) -> ResolvedMarker {
        ResolvedMarker {
            body: b,
            s: match b {
                Some(b) => mk.position - self.bodies[b].com_offset,
                None => mk.position,
            },
            axes: mk.orientation.to_rotation_matrix().into_inner(),
        }
    }

    /// World point `p` fixed in body `b`.
    pub fn attach(&self, b: Option<usize>, p: &Vector3<f64>) -> Attach {
        match b {
            Some(b) => Attach {
                body: Some(b),
                s: self.state.p[b].inverse() * (p - self.state.x[b]),
            },
            None => Attach { body: None, s: *p },
        }
    }

    /// Orientation of body `b` (identity for the ground).
    pub fn orientation(&self, b: Option<usize>) -> UnitQuaternion<f64> {
        b.map(|b| self.state.p[b])
            .unwrap_or_else(UnitQuaternion::identity)
    }
}
