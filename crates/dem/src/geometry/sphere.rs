//! A solid sphere centred on the body origin.

use super::{Surface, SurfaceContact};
use nalgebra::Vector3;

/// Solid sphere of radius R centred on the body origin.
///
/// For a particle (**c**, r) with ρ = |**c**|: normal **n** = **c**/ρ, contact
/// point R **n**, overlap δ = r − (ρ − R) (which stays correct when the centre
/// is inside the sphere). A centre exactly at the origin uses **n** = +z.
/// The single feature id is 0.
#[derive(Clone, Debug, PartialEq)]
pub struct SphereShape {
    radius: f64,
}

impl SphereShape {
    /// Sphere of radius `radius` \[m\].
    ///
    /// # Panics
    /// If `radius` is not finite and positive.
    pub fn new(radius: f64) -> Self {
        assert!(
            radius.is_finite() && radius > 0.0,
            "SphereShape radius must be finite and positive, got {radius}"
        );
        Self { radius }
    }

    /// Radius R \[m\].
    pub fn radius(&self) -> f64 {
        self.radius
    }
}

impl Surface for SphereShape {
    fn bounding_radius(&self) -> f64 {
        self.radius
    }

    fn sphere_contacts(
        &self,
        c: &Vector3<f64>,
        r: f64,
        margin: f64,
        emit: &mut dyn FnMut(SurfaceContact),
    ) {
        let rho = c.norm();
        let overlap = r - (rho - self.radius);
        if overlap > -margin {
            let normal = if rho > 0.0 { c / rho } else { Vector3::z() };
            emit(SurfaceContact {
                point: self.radius * normal,
                normal,
                overlap,
                feature: 0,
                curvature_radius: self.radius,
            });
        }
    }

    fn display_triangles(&self, out: &mut Vec<[Vector3<f64>; 3]>) {
        let rings = 2 * super::tessellate::POLE_TO_EQUATOR;
        super::tessellate::spherical_cap(self.radius, std::f64::consts::PI, rings, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::test_support::{assert_close, assert_vec, contacts};

    #[test]
    fn outside_touching() {
        let s = SphereShape::new(0.5);
        // |c| = 0.58 along the unit direction (3, 4, 12)/13.
        let dir = Vector3::new(3.0, 4.0, 12.0) / 13.0;
        let k = contacts(&s, 0.58 * dir, 0.1, 0.0);
        assert_eq!(k.len(), 1);
        assert_close(k[0].overlap, 0.02, 1e-15);
        assert_vec(k[0].normal, dir, 1e-15);
        assert_vec(k[0].point, 0.5 * dir, 1e-15);
    }

    #[test]
    fn centre_inside() {
        let s = SphereShape::new(1.0);
        let k = contacts(&s, Vector3::new(0.0, -0.9, 0.0), 0.2, 0.0);
        assert_eq!(k.len(), 1);
        assert_close(k[0].overlap, 0.3, 1e-15);
        assert_vec(k[0].normal, -Vector3::y(), 0.0);
        assert_vec(k[0].point, -Vector3::y(), 0.0);
    }

    #[test]
    fn beyond_margin() {
        let s = SphereShape::new(1.0);
        let c = Vector3::new(1.2, 0.0, 0.0);
        assert!(contacts(&s, c, 0.1, 0.09).is_empty());
        let k = contacts(&s, c, 0.1, 0.11);
        assert_eq!(k.len(), 1);
        assert_close(k[0].overlap, -0.1, 1e-15);
    }
}
