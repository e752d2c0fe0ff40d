//! A hemispherical shell (bowl) opening towards +z.

use super::{radial_frame, Surface, SurfaceContact};
use nalgebra::Vector3;

/// Hemispherical shell: the lower half (z ≤ 0) of a spherical shell centred
/// on the body origin, outer radius R, wall thickness t (0 ≤ t < R), inner
/// radius Rᵢ = R − t.
///
/// # Body frame
/// The origin is the centre of the sphere, which lies in the plane of the
/// rim. The convex side faces −z: the lowest point of the outer surface is
/// (0, 0, −R), the rim is the circle ρ = R (and ρ = Rᵢ) in the plane z = 0,
/// and the open mouth faces +z. A body dropping convex side first onto soil
/// lying below it therefore moves along −z in this frame.
///
/// # Contact model
/// The shape is axisymmetric; with ρ = √(x² + y²), q = |**c**| and
/// **e_ρ** = (x, y, 0)/ρ, the solid in the meridian half-plane (ρ, z) is
/// {Rᵢ ≤ √(ρ² + z²) ≤ R, z ≤ 0}. For a centre outside the solid:
///
/// | region                   | feature            | point            | distance          |
/// |--------------------------|--------------------|------------------|-------------------|
/// | z ≤ 0, q ≥ R             | 0 outer surface    | R **c**/q        | q − R             |
/// | z ≤ 0, q ≤ Rᵢ            | 1 inner surface    | Rᵢ **c**/q       | Rᵢ − q            |
/// | z > 0, ρ > R             | 2 outer rim edge   | R **e_ρ**        | √((ρ − R)² + z²)  |
/// | z > 0, Rᵢ ≤ ρ ≤ R, t > 0 | 3 rim annulus      | ρ **e_ρ**        | z                 |
/// | z > 0, ρ < Rᵢ, t > 0     | 4 inner rim edge   | Rᵢ **e_ρ**       | √((Rᵢ − ρ)² + z²) |
///
/// With t = 0 the shell is a two-sided sheet: both rim edges are the same
/// circle, reported as feature 2, and the annulus has no width. The normal is
/// the unit vector from the point to the centre. A centre inside the wall
/// (possible only for t > 0) takes the nearest of the outer surface, inner
/// surface and annulus, with overlap r + depth. Exactly one contact is
/// reported; the distance is continuous across every region boundary.
#[derive(Clone, Debug, PartialEq)]
pub struct HemisphericalShell {
    radius: f64,
    thickness: f64,
}

impl HemisphericalShell {
    /// Feature id of the outer (convex) surface.
    pub const OUTER: u32 = 0;
    /// Feature id of the inner (concave) surface.
    pub const INNER: u32 = 1;
    /// Feature id of the outer rim circle ρ = R, z = 0.
    pub const RIM: u32 = 2;
    /// Feature id of the flat rim annulus Rᵢ ≤ ρ ≤ R, z = 0 (t > 0 only).
    pub const RIM_FACE: u32 = 3;
    /// Feature id of the inner rim circle ρ = Rᵢ, z = 0 (t > 0 only).
    pub const INNER_RIM: u32 = 4;

    /// Infinitely thin shell of radius `radius` \[m\].
    ///
    /// # Panics
    /// If `radius` is not finite and positive.
    pub fn new(radius: f64) -> Self {
        Self::with_thickness(radius, 0.0)
    }

    /// Shell of outer radius `radius` \[m\] and wall thickness `thickness` \[m\].
    ///
    /// # Panics
    /// If `radius` is not finite and positive or `thickness` is not in
    /// [0, radius).
    pub fn with_thickness(radius: f64, thickness: f64) -> Self {
        assert!(
            radius.is_finite() && radius > 0.0,
            "HemisphericalShell radius must be finite and positive, got {radius}"
        );
        assert!(
            thickness.is_finite() && (0.0..radius).contains(&thickness),
            "HemisphericalShell thickness must lie in [0, radius = {radius}), got {thickness}"
        );
        Self { radius, thickness }
    }

    /// Outer radius R \[m\].
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Wall thickness t \[m\].
    pub fn thickness(&self) -> f64 {
        self.thickness
    }

    /// Inner radius Rᵢ = R − t \[m\].
    pub fn inner_radius(&self) -> f64 {
        self.radius - self.thickness
    }

    /// Closest point, unit normal, signed distance and feature for `c`.
    fn closest(&self, c: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>, f64, u32) {
        let (ro, ri) = (self.radius, self.inner_radius());
        let thick = self.thickness > 0.0;
        let (e_rho, rho) = radial_frame(c);
        let ez = Vector3::z();
        let z = c.z;
        if z > 0.0 {
            let (edge, feature) = if rho > ro {
                (ro, Self::RIM)
            } else if rho < ri {
                (ri, if thick { Self::INNER_RIM } else { Self::RIM })
            } else {
                return (rho * e_rho, ez, z, Self::RIM_FACE);
            };
            let dr = rho - edge;
            let dist = dr.hypot(z);
            return (edge * e_rho, (dr * e_rho + z * ez) / dist, dist, feature);
        }
        let q = c.norm();
        let radial = if q > 0.0 { c / q } else { -ez };
        if q >= ro {
            (ro * radial, radial, q - ro, Self::OUTER)
        } else if q <= ri {
            (ri * radial, -radial, ri - q, Self::INNER)
        } else {
            let (d_out, d_in, d_top) = (ro - q, q - ri, -z);
            if d_out <= d_in && d_out <= d_top {
                (ro * radial, radial, -d_out, Self::OUTER)
            } else if d_in <= d_top {
                (ri * radial, -radial, -d_in, Self::INNER)
            } else {
                (rho * e_rho, ez, -d_top, Self::RIM_FACE)
            }
        }
    }
}

impl Surface for HemisphericalShell {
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
        let (point, normal, distance, feature) = self.closest(c);
        let overlap = r - distance;
        if overlap > -margin {
            let curvature_radius = match feature {
                Self::OUTER => self.radius,
                Self::INNER => -self.inner_radius(),
                _ => f64::INFINITY,
            };
            emit(SurfaceContact {
                point,
                normal,
                overlap,
                feature,
                curvature_radius,
            });
        }
    }

    fn display_triangles(&self, out: &mut Vec<[Vector3<f64>; 3]>) {
        super::tessellate::spherical_cap(
            self.radius,
            std::f64::consts::FRAC_PI_2,
            super::tessellate::POLE_TO_EQUATOR,
            out,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::test_support::{assert_close, assert_vec, contacts};

    fn one(s: &HemisphericalShell, c: Vector3<f64>, r: f64) -> SurfaceContact {
        let k = contacts(s, c, r, 0.0);
        assert_eq!(k.len(), 1, "expected one contact at {c:?}, got {k:?}");
        k[0]
    }

    #[test]
    fn lowest_point_of_bowl() {
        let s = HemisphericalShell::new(0.5);
        let k = one(&s, Vector3::new(0.0, 0.0, -0.58), 0.1);
        assert_eq!(k.feature, HemisphericalShell::OUTER);
        assert_close(k.overlap, 0.02, 1e-15);
        assert_vec(k.normal, -Vector3::z(), 0.0);
        assert_vec(k.point, Vector3::new(0.0, 0.0, -0.5), 0.0);
    }

    #[test]
    fn oblique_outer_contact() {
        let s = HemisphericalShell::new(0.5);
        let dir = Vector3::new(2.0, -1.0, -2.0) / 3.0;
        let k = one(&s, 0.54 * dir, 0.05);
        assert_eq!(k.feature, HemisphericalShell::OUTER);
        assert_close(k.overlap, 0.01, 1e-15);
        assert_vec(k.normal, dir, 1e-15);
        assert_vec(k.point, 0.5 * dir, 1e-15);
    }

    #[test]
    fn upper_half_is_open() {
        // Where the full sphere would have its north pole there is nothing.
        let s = HemisphericalShell::new(0.5);
        assert!(contacts(&s, Vector3::new(0.0, 0.0, 0.55), 0.1, 0.0).is_empty());
        assert!(contacts(&s, Vector3::new(0.2, 0.1, 0.48), 0.1, 0.0).is_empty());
    }

    #[test]
    fn rim_edge_from_outside_and_above() {
        let s = HemisphericalShell::new(0.5);
        // 0.03 beyond the rim radially and 0.04 above it: distance 0.05.
        let e = Vector3::new(0.8, 0.6, 0.0);
        let k = one(&s, 0.53 * e + Vector3::new(0.0, 0.0, 0.04), 0.06);
        assert_eq!(k.feature, HemisphericalShell::RIM);
        assert_close(k.overlap, 0.01, 1e-14);
        assert_vec(k.point, 0.5 * e, 1e-15);
        assert_vec(k.normal, 0.6 * e + Vector3::new(0.0, 0.0, 0.8), 1e-13);
        // 0.03 inside the rim and 0.04 above: the same circle, from inside.
        let k = one(&s, 0.47 * e + Vector3::new(0.0, 0.0, 0.04), 0.06);
        assert_eq!(k.feature, HemisphericalShell::RIM);
        assert_close(k.overlap, 0.01, 1e-14);
        assert_vec(k.normal, -0.6 * e + Vector3::new(0.0, 0.0, 0.8), 1e-13);
    }

    #[test]
    fn inside_of_thin_bowl() {
        let s = HemisphericalShell::new(0.5);
        let k = one(&s, Vector3::new(0.0, 0.0, -0.45), 0.1);
        assert_eq!(k.feature, HemisphericalShell::INNER);
        assert_close(k.overlap, 0.05, 1e-15);
        assert_vec(k.normal, Vector3::z(), 0.0);
        assert_vec(k.point, Vector3::new(0.0, 0.0, -0.5), 0.0);
    }

    #[test]
    fn continuous_across_rim_plane() {
        // Sweep a centre outside the bowl from below the rim plane to above
        // it: the gap must not jump where the feature changes.
        let s = HemisphericalShell::new(0.5);
        let e = Vector3::new(0.6, -0.8, 0.0);
        let mut prev: Option<f64> = None;
        for i in 0..=200 {
            let z = -0.01 + 0.02 * f64::from(i) / 200.0;
            let c = 0.52 * e + Vector3::new(0.0, 0.0, z);
            let k = one(&s, c, 0.05);
            let exact = if z <= 0.0 {
                0.05 - (c.norm() - 0.5)
            } else {
                0.05 - 0.02f64.hypot(z)
            };
            assert_close(k.overlap, exact, 1e-14);
            // The gap is 1-Lipschitz in the centre position: a step of 1e-4
            // may change it by at most 1e-4.
            if let Some(p) = prev {
                assert!((k.overlap - p).abs() <= 1e-4 + 1e-15, "jump at z = {z}");
            }
            prev = Some(k.overlap);
        }
    }

    #[test]
    fn thick_wall_rim_and_inner_surface() {
        let s = HemisphericalShell::with_thickness(0.5, 0.05);
        assert_close(s.inner_radius(), 0.45, 1e-15);
        // On the flat rim annulus.
        let k = one(&s, Vector3::new(0.0, -0.475, 0.03), 0.05);
        assert_eq!(k.feature, HemisphericalShell::RIM_FACE);
        assert_close(k.overlap, 0.02, 1e-15);
        assert_vec(k.normal, Vector3::z(), 0.0);
        assert_vec(k.point, Vector3::new(0.0, -0.475, 0.0), 1e-15);
        // Inner rim edge: 0.03 inside Rᵢ and 0.04 above.
        let k = one(&s, Vector3::new(0.42, 0.0, 0.04), 0.06);
        assert_eq!(k.feature, HemisphericalShell::INNER_RIM);
        assert_close(k.overlap, 0.01, 1e-14);
        assert_vec(k.normal, Vector3::new(-0.6, 0.0, 0.8), 1e-13);
        // Inner surface.
        let k = one(&s, Vector3::new(0.0, 0.0, -0.4), 0.06);
        assert_eq!(k.feature, HemisphericalShell::INNER);
        assert_close(k.overlap, 0.01, 1e-15);
        assert_vec(k.point, Vector3::new(0.0, 0.0, -0.45), 1e-15);
        // Centre inside the wall, nearer the outer surface.
        let k = one(&s, Vector3::new(0.0, 0.0, -0.49), 0.02);
        assert_eq!(k.feature, HemisphericalShell::OUTER);
        assert_close(k.overlap, 0.03, 1e-15);
        assert_vec(k.normal, -Vector3::z(), 0.0);
    }

    #[test]
    fn beyond_margin() {
        let s = HemisphericalShell::new(0.5);
        let c = Vector3::new(0.0, 0.0, -0.7);
        assert!(contacts(&s, c, 0.1, 0.09).is_empty());
        let k = contacts(&s, c, 0.1, 0.11);
        assert_eq!(k.len(), 1);
        assert_close(k[0].overlap, -0.1, 1e-15);
    }
}
