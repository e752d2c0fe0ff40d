//! Stage 2 of the build: joint markers resolved to the bodies' COM frames
//! from the initial pose (see [`super::pose`]), and the joints' constraint
//! rows (see [`crate::joint`]).

use super::pose::InitialPose;
use super::rows::RowLayout;
use super::{finite3, SystemBuilder};
use crate::constraint::joint_primitives;
use crate::error::BuildError;
use crate::joint::{Joint, JointFrame};

impl SystemBuilder {
    /// Resolves every joint and appends its rows to `rows`.
    pub(super) fn resolve_joints(
        &self,
        pose: InitialPose,
        rows: &mut RowLayout,
    ) -> Result<Vec<Joint>, BuildError> {
        let mut joints = Vec::with_capacity(self.joints.len());
        for jd in &self.joints {
            let (bi, bj) = self.body_pair(jd.body_i, jd.body_j, &jd.name)?;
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
                        pose.world_marker(bi, origin, orientation),
                        pose.world_marker(bj, origin, orientation),
                    )
                }
                JointFrame::Markers { i, j } => (pose.body_marker(bi, i), pose.body_marker(bj, j)),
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
