//! Stage 2 of the build: joint markers resolved to the bodies' COM frames
//! from the initial poses, and the joints' constraint rows.
//!
//! A world frame `(o, A)` becomes, on body `b` with COM `x` and rotation `R`,
//! the marker `s = Rᵀ (o − x)`, axes `Rᵀ A`; an explicit marker at `r_m` from
//! the reference point sits at `s = r_m − c` from the COM.

use super::rows::RowLayout;
use super::{finite3, SystemBuilder};
use crate::body::{RigidBody, State};
use crate::constraint::joint_primitives;
use crate::error::BuildError;
use crate::joint::{Joint, JointFrame, Marker, ResolvedMarker};
use nalgebra::{UnitQuaternion, Vector3};

/// Marker of a world frame `(origin, orient)` on body `b` (or the ground).
fn world_marker(
    state: &State,
    b: Option<usize>,
    origin: &Vector3<f64>,
    orient: &UnitQuaternion<f64>,
) -> ResolvedMarker {
    match b {
        Some(b) => {
            let r = state.p[b].to_rotation_matrix().into_inner();
            ResolvedMarker {
                body: Some(b),
                s: r.transpose() * (origin - state.x[b]),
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

/// An explicit marker on body `b` (or the ground).
fn body_marker(bodies: &[RigidBody], b: Option<usize>, mk: &Marker) -> ResolvedMarker {
    ResolvedMarker {
        body: b,
        s: match b {
            Some(b) => mk.position - bodies[b].com_offset,
            None => mk.position,
        },
        axes: mk.orientation.to_rotation_matrix().into_inner(),
    }
}

impl SystemBuilder {
    /// Resolves every joint and appends its rows to `rows`.
    pub(super) fn resolve_joints(
        &self,
        bodies: &[RigidBody],
        state: &State,
        rows: &mut RowLayout,
    ) -> Result<Vec<Joint>, BuildError> {
        let mut joints = Vec::with_capacity(self.joints.len());
        for jd in &self.joints {
            let bi = self.body_index(jd.body_i, &jd.name)?;
            let bj = self.body_index(jd.body_j, &jd.name)?;
            if bi == bj {
                return Err(BuildError::InvalidDefinition {
                    name: jd.name.clone(),
                    reason: "a joint needs two different bodies (or a body and the ground)".into(),
                });
            }
            let (mi, mj) = match &jd.frame {
                JointFrame::World {
                    origin,
                    orientation,
                } => {
                    if !finite3(origin) {
                        return Err(BuildError::NonFinite {
                            what: format!("joint '{}' origin", jd.name),
                        });
                    }
                    (
                        world_marker(state, bi, origin, orientation),
                        world_marker(state, bj, origin, orientation),
                    )
                }
                JointFrame::Markers { i, j } => {
                    (body_marker(bodies, bi, i), body_marker(bodies, bj, j))
                }
            };
            let row0 = rows.m;
            for p in joint_primitives(jd.kind, &mi, &mj) {
                rows.push(p);
            }
            let (row0, count) = rows.close(&jd.name, row0);
            joints.push(Joint {
                name: jd.name.clone(),
                kind: jd.kind,
                mi,
                mj,
                limit: jd.limit,
                row0,
                rows: count,
            });
        }
        Ok(joints)
    }
}
