//! Stage 4 of the build: force elements attached to the bodies from the
//! initial pose (see [`super::pose`]); world axes and reference rotations
//! are taken relative to body i: `p_i⁻¹ a`, `p_i⁻¹ p_j`.

use super::pose::InitialPose;
use super::SystemBuilder;
use crate::error::BuildError;
use crate::force::{Element, ForceElement, SpringForce};

impl SystemBuilder {
    /// Resolves every force element; returns the elements and one report
    /// slot per translational spring.
    pub(super) fn resolve_forces(
        &self,
        pose: InitialPose,
    ) -> Result<(Vec<Element>, Vec<SpringForce>), BuildError> {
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
                    let (bi, bj) = self.body_pair(*body_i, *body_j, name)?;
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
                    let (bi, bj) = self.body_pair(*body_i, *body_j, name)?;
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
                    let (bi, bj) = self.body_pair(*body_i, *body_j, name)?;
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
