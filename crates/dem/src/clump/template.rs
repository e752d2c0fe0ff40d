//! A clump template: the shape of a multi-sphere particle.

use super::mass_properties::union_mass_properties;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use thiserror::Error;

type V3 = Vector3<f64>;

/// One sphere of a template.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TemplateSphere {
    /// Centre in the template's frame \[m, or any unit\].
    pub center: V3,
    /// Radius, in the unit of `center`.
    pub radius: f64,
}

/// Why spheres do not make a template.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum TemplateError {
    /// No spheres.
    #[error("a template needs at least one sphere")]
    Empty,
    /// A radius is zero, negative or not finite.
    #[error("sphere {index} has radius {radius}; radii must be positive")]
    NonPositiveRadius {
        /// Index of the sphere.
        index: usize,
        /// Its radius.
        radius: f64,
    },
    /// A centre coordinate is not finite.
    #[error("sphere {index} has a centre that is not finite")]
    NonFinite {
        /// Index of the sphere.
        index: usize,
    },
}

/// A template reduced to volume-equivalent radius 1, its centre of mass at
/// the origin and its principal axes of inertia as the frame.
#[derive(Clone, Debug, PartialEq)]
pub struct ClumpTemplate {
    spheres: Vec<TemplateSphere>,
    inertia_per_mass: V3,
    isotropic: bool,
    bounding_radius: f64,
}

impl ClumpTemplate {
    /// The template of `spheres` (any frame and scale). One sphere is
    /// exact (a solid sphere: inertia 2/5 m r²); more are integrated by
    /// [`union_mass_properties`].
    pub fn new(spheres: &[TemplateSphere]) -> Result<Self, TemplateError> {
        if spheres.is_empty() {
            return Err(TemplateError::Empty);
        }
        for (index, s) in spheres.iter().enumerate() {
            if !(s.radius > 0.0 && s.radius.is_finite()) {
                return Err(TemplateError::NonPositiveRadius {
                    index,
                    radius: s.radius,
                });
            }
            if !s.center.iter().all(|x| x.is_finite()) {
                return Err(TemplateError::NonFinite { index });
            }
        }
        if spheres.len() == 1 {
            return Ok(ClumpTemplate {
                spheres: vec![TemplateSphere {
                    center: V3::zeros(),
                    radius: 1.0,
                }],
                inertia_per_mass: V3::repeat(0.4),
                isotropic: true,
                bounding_radius: 1.0,
            });
        }
        let mp = union_mass_properties(spheres);
        let r_eq = (3.0 * mp.volume / (4.0 * std::f64::consts::PI)).cbrt();
        // Principal axes, smallest moment first, as a right-handed frame.
        let eig = SymmetricEigen::new(mp.inertia);
        let mut idx = [0, 1, 2];
        idx.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
        let mut axes = Matrix3::from_columns(&idx.map(|k| eig.eigenvectors.column(k).into_owned()));
        if axes.determinant() < 0.0 {
            axes.set_column(2, &(-axes.column(2)));
        }
        let moments = V3::from(idx.map(|k| eig.eigenvalues[k]));
        let inertia_per_mass = moments / (mp.volume * r_eq * r_eq);
        let reduced: Vec<TemplateSphere> = spheres
            .iter()
            .map(|s| TemplateSphere {
                center: axes.transpose() * (s.center - mp.centroid) / r_eq,
                radius: s.radius / r_eq,
            })
            .collect();
        let bounding_radius = reduced
            .iter()
            .map(|s| s.center.norm() + s.radius)
            .fold(0.0, f64::max);
        Ok(ClumpTemplate {
            spheres: reduced,
            inertia_per_mass,
            isotropic: false,
            bounding_radius,
        })
    }

    /// The spheres, reduced (centre of mass at the origin, principal axes,
    /// volume-equivalent radius 1).
    pub fn spheres(&self) -> &[TemplateSphere] {
        &self.spheres
    }

    /// Principal moments of inertia ÷ (mass × volume-equivalent radius²),
    /// smallest first (0.4 for a sphere).
    pub fn inertia_per_mass(&self) -> V3 {
        self.inertia_per_mass
    }

    /// Whether the inertia is isotropic (a single sphere): the clump's
    /// rotation is then a sphere's.
    pub fn isotropic(&self) -> bool {
        self.isotropic
    }

    /// Radius of the sphere about the centre of mass that holds the clump,
    /// in volume-equivalent radii (1 for a sphere).
    pub fn bounding_radius(&self) -> f64 {
        self.bounding_radius
    }

    /// Smallest sphere's radius, in volume-equivalent radii.
    pub fn smallest_radius(&self) -> f64 {
        self.spheres
            .iter()
            .map(|s| s.radius)
            .fold(f64::INFINITY, f64::min)
    }

    /// Largest sphere's radius, in volume-equivalent radii.
    pub fn largest_radius(&self) -> f64 {
        self.spheres.iter().map(|s| s.radius).fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dumbbell_is_reduced_to_its_principal_frame() {
        let s = |x: f64| TemplateSphere {
            center: V3::new(x, 2.0, 0.0),
            radius: 1.0,
        };
        let t = ClumpTemplate::new(&[s(-1.5), s(1.5)]).expect("valid");
        // Long axis = smallest moment = first axis.
        let a = t.spheres()[0].center;
        assert!(
            a.y.abs() < 1e-9 && a.z.abs() < 1e-9 && (a.x.abs() - 1.5 / 2f64.cbrt()).abs() < 1e-4
        );
        assert!(t.inertia_per_mass()[0] < t.inertia_per_mass()[1]);
        assert!(!t.isotropic());
    }

    #[test]
    fn bad_spheres_are_refused() {
        assert_eq!(ClumpTemplate::new(&[]), Err(TemplateError::Empty));
        let bad = TemplateSphere {
            center: V3::zeros(),
            radius: 0.0,
        };
        assert_eq!(
            ClumpTemplate::new(&[bad]),
            Err(TemplateError::NonPositiveRadius {
                index: 0,
                radius: 0.0
            })
        );
    }
}
