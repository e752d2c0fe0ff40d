//! Stage 4 of the build: force elements attached to the bodies from the
//! initial poses. A world point `P` on body `b` becomes `s = p⁻¹ (P − x)`
//! from the COM (body frame); world axes and reference rotations are taken
//! relative to body i: `p_i⁻¹ a`, `p_i⁻¹ p_j`.

use super::SystemBuilder;
use crate::body::State;
use crate::error::BuildError;
use crate::force::{Element, ForceElement, SpringForce};
use crate::kinematics::Attach;
use nalgebra::{UnitQuaternion, Vector3};

/// The initial pose of the bodies, for attaching force elements.
struct InitialPose<'a> {
    state: &'a State,
}

impl InitialPose<'_> {
    /// World point `p` fixed in body `b` (or the ground).
    fn attach(&self, b: Option<usize>, p: &Vector3<f64>) -> Attach {
        match b {
            Some(b) => Attach {
                body: Some(b),
                s: self.state.p[b].inverse() * (p - self.state.x[b]),
            },
            None => Attach { body: None, s: *p },
        }
    }

    /// Orientation of body `b` (identity for the ground).
    fn orientation(&self, b: Option<usize>) -> UnitQuaternion<f64> {
        b.map(|b| self.state.p[b])
            .unwrap_or_else(UnitQuaternion::identity)
    }
}

impl SystemBuilder {
    /// Resolves every force element; returns the elements and one report
    /// slot per translational spring.
    pub(super) fn resolve_forces(
        &self,
        state: &State,
    ) -> Result<(Vec<Element>, Vec<SpringForce>), BuildError> {
        let pose = InitialPose { state };
        let mut elements = Vec::with_capacity(self.forces.len());
        let mut springs = Vec::new();
        for f in &self.forces {
            match f {
                ForceElement::TranslationalSpringDamper {
                    name,
                    body_i,
                    point_i,
                    body_j,
                    point_j,
                    stiffness,
                    damping,
                    free_length,
                    actuator,
                } => {
                    let bi = self.body_index(*body_i, name)?;
                    let bj = self.body_index(*body_j, name)?;
                    springs.push(SpringForce {
                        name: name.clone(),
                        ..Default::default()
                    });
                    elements.push(Element::Spring {
                        i: pose.attach(bi, point_i),
                        j: pose.attach(bj, point_j),
                        k: *stiffness,
                        c: *damping,
                        l0: *free_length,
                        act: actuator.clone(),
                        report: springs.len() - 1,
                    });
                }
                ForceElement::RotationalSpringDamper {
                    name,
                    body_i,
                    body_j,
                    axis,
                    stiffness,
                    damping,
                    free_angle,
                } => {
                    let bi = self.body_index(*body_i, name)?;
                    let bj = self.body_index(*body_j, name)?;
                    let an = axis.norm();
                    if !(an > 0.0 && an.is_finite()) {
                        return Err(BuildError::InvalidDefinition {
                            name: name.clone(),
                            reason: "rotational spring axis must be a non-zero finite vector"
                                .into(),
                        });
                    }
                    elements.push(Element::Torsion {
                        bi,
                        bj,
                        axis_i: pose.orientation(bi).inverse() * (axis / an),
                        rel0: pose.orientation(bi).inverse() * pose.orientation(bj),
                        k: *stiffness,
                        c: *damping,
                        theta0: *free_angle,
                    });
                }
                ForceElement::Bushing {
                    name,
                    body_i,
                    body_j,
                    point,
                    orientation,
                    stiffness,
                    damping,
                    rot_stiffness,
                    rot_damping,
                } => {
                    let bi = self.body_index(*body_i, name)?;
                    let bj = self.body_index(*body_j, name)?;
                    elements.push(Element::Bushing {
                        i: pose.attach(bi, point),
                        j: pose.attach(bj, point),
                        axes_i: (pose.orientation(bi).inverse() * orientation)
                            .to_rotation_matrix()
                            .into_inner(),
                        rel0: pose.orientation(bi).inverse() * pose.orientation(bj),
                        k: *stiffness,
                        c: *damping,
                        kr: *rot_stiffness,
                        cr: *rot_damping,
                    });
                }
            }
        }
        Ok((elements, springs))
    }
}
