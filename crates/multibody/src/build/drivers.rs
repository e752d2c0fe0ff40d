//! Stage 3 of the build: prescribed motions as rheonomic constraint rows
//! (see [`crate::driver`]), appended after the joints' rows.

use super::pose::InitialPose;
use super::rows::RowLayout;
use super::SystemBuilder;
use crate::constraint::Primitive;
use crate::driver::{Driver, JointCoordinate};
use crate::dynamics::DriverRows;
use crate::error::BuildError;
use crate::joint::{Joint, JointId};
use crate::kinematics::{Attach, Dir};
use crate::time_function::TimeFunction;
use nalgebra::Vector3;

/// The primitive making `coordinate` of `joint` follow `motion`.
fn joint_coordinate_row(
    name: &str,
    joint: &Joint,
    coordinate: JointCoordinate,
    motion: &TimeFunction,
) -> Result<Primitive, BuildError> {
    let ok = match coordinate {
        JointCoordinate::Angle => joint.kind.has_angle(),
        JointCoordinate::Slide => joint.kind.has_slide(),
    };
    if !ok {
        return Err(BuildError::InvalidDefinition {
            name: name.to_string(),
            reason: format!(
                "{:?} joint '{}' has no {:?} coordinate",
                joint.kind, joint.name, coordinate
            ),
        });
    }
    Ok(match coordinate {
        JointCoordinate::Angle => Primitive::Angle {
            xa: joint.mi.axis(0),
            za: joint.mi.axis(2),
            xb: joint.mj.axis(0),
            f: motion.clone(),
        },
        JointCoordinate::Slide => Primitive::Perp2 {
            e: joint.mi.axis(2),
            a: joint.mi.origin(),
            b: joint.mj.origin(),
            offset: motion.clone(),
        },
    })
}

/// Rows making the reference point of body `b` follow `position(t)`, and
/// with `lock_orientation` keeping its initial orientation `R₀`
/// (`(R₀ e_z)·(R e_x) = (R₀ e_z)·(R e_y) = (R₀ e_x)·(R e_y) = 0`).
fn body_motion_rows(
    rows: &mut RowLayout,
    pose: InitialPose,
    b: usize,
    position: &[TimeFunction; 3],
    lock_orientation: bool,
) {
    rows.push(Primitive::Coincident {
        a: Attach {
            body: None,
            s: Vector3::zeros(),
        },
        b: Attach {
            body: Some(b),
            s: -pose.bodies[b].com_offset,
        },
        target: Some(position.clone()),
    });
    if lock_orientation {
        let r0 = pose.state.p[b].to_rotation_matrix().into_inner();
        let ground = |k: usize| Dir {
            body: None,
            e: r0.column(k).into_owned(),
        };
        let body = |k: usize| Dir {
            body: Some(b),
            e: Vector3::ith(k, 1.0),
        };
        for (ga, bb) in [(2, 0), (2, 1), (0, 1)] {
            rows.push(Primitive::Perp1 {
                a: ground(ga),
                b: body(bb),
            });
        }
    }
}

impl SystemBuilder {
    /// Appends every driver's rows to `rows`; returns their row ranges.
    pub(super) fn resolve_drivers(
        &self,
        joints: &[Joint],
        pose: InitialPose,
        rows: &mut RowLayout,
    ) -> Result<Vec<DriverRows>, BuildError> {
        let mut drivers = Vec::with_capacity(self.drivers.len());
        for d in &self.drivers {
            let row0 = rows.m;
            match d {
                Driver::JointCoordinate {
                    name,
                    joint: JointId(j),
                    coordinate,
                    motion,
                } => {
                    let joint = joints.get(*j).ok_or_else(|| BuildError::UnknownJoint {
                        context: name.clone(),
                        index: *j,
                    })?;
                    rows.push(joint_coordinate_row(name, joint, *coordinate, motion)?);
                }
                Driver::BodyMotion {
                    name,
                    body,
                    position,
                    lock_orientation,
                } => {
                    let b = self.body_index(Some(*body), name)?.expect("some");
                    body_motion_rows(rows, pose, b, position, *lock_orientation);
                }
            }
            let (row0, count) = rows.close(d.name(), row0);
            drivers.push((d.name().to_string(), row0, count));
        }
        Ok(drivers)
    }
}
