//! A solid finite cylinder along the body z axis.

use super::{radial_frame, Surface, SurfaceContact};
use nalgebra::Vector3;

/// Solid cylinder ρ ≤ a, |z| ≤ h, with ρ = √(x² + y²), centred on the body
/// origin with its axis along z.
///
/// The problem is axisymmetric, so it is solved in the meridian half-plane
/// (ρ, z) where the solid is the rectangle [0, a] × [−h, h], then mapped back
/// with **e_ρ** = (x, y, 0)/ρ. For a centre outside the solid:
///
/// | region            | feature | point      | distance                    |
/// |-------------------|---------|------------|-----------------------------|
/// | ρ > a, \|z\| ≤ h  | 0 side  | (a, z)     | ρ − a                       |
/// | ρ ≤ a, z > h      | 1 top   | (ρ, h)     | z − h                       |
/// | ρ ≤ a, z < −h     | 2 bottom| (ρ, −h)    | −h − z                      |
/// | ρ > a, z > h      | 3 top rim edge    | (a, h)  | √((ρ−a)² + (z−h)²) |
/// | ρ > a, z < −h     | 4 bottom rim edge | (a, −h) | √((ρ−a)² + (z+h)²) |
///
/// For a centre inside the solid the face with the smallest depth (a − ρ,
/// h − z, z + h) is used, its outward normal is the contact normal and the
/// overlap is r + depth. Exactly one contact is reported.
#[derive(Clone, Debug, PartialEq)]
pub struct Cylinder {
    radius: f64,
    half_height: f64,
}

impl Cylinder {
    /// Feature id of the curved side.
    pub const SIDE: u32 = 0;
    /// Feature id of the cap at z = +h.
    pub const TOP: u32 = 1;
    /// Feature id of the cap at z = −h.
    pub const BOTTOM: u32 = 2;
    /// Feature id of the circular edge at z = +h.
    pub const TOP_RIM: u32 = 3;
    /// Feature id of the circular edge at z = −h.
    pub const BOTTOM_RIM: u32 = 4;

    /// Cylinder of radius `radius` \[m\] and half-height `half_height` \[m\].
    ///
    /// # Panics
    /// If either length is not finite and positive.
    pub fn new(radius: f64, half_height: f64) -> Self {
        assert!(
            radius.is_finite() && radius > 0.0,
            "Cylinder radius must be finite and positive, got {radius}"
        );
        assert!(
            half_height.is_finite() && half_height > 0.0,
            "Cylinder half-height must be finite and positive, got {half_height}"
        );
        Self {
            radius,
            half_height,
        }
    }

    /// Radius a \[m\].
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Half-height h \[m\].
    pub fn half_height(&self) -> f64 {
        self.half_height
    }
}

impl Surface for Cylinder {
    /// √(a² + h²), the distance from the origin to a rim.
    fn bounding_radius(&self) -> f64 {
        self.radius.hypot(self.half_height)
    }

    fn sphere_contacts(
        &self,
        c: &Vector3<f64>,
        r: f64,
        margin: f64,
        emit: &mut dyn FnMut(SurfaceContact),
    ) {
        let (a, h) = (self.radius, self.half_height);
        let (e_rho, rho) = radial_frame(c);
        let z = c.z;
        let ez = Vector3::z();
        let out_r = rho > a;
        let (point, normal, distance, feature) = if z > h || z < -h {
            let (zc, sign, cap, rim) = if z > h {
                (h, 1.0, Self::TOP, Self::TOP_RIM)
            } else {
                (-h, -1.0, Self::BOTTOM, Self::BOTTOM_RIM)
            };
            if out_r {
                let (dr, dz) = (rho - a, z - zc);
                let dist = dr.hypot(dz);
                let n = (dr * e_rho + dz * ez) / dist;
                (a * e_rho + zc * ez, n, dist, rim)
            } else {
                (rho * e_rho + zc * ez, sign * ez, sign * (z - zc), cap)
            }
        } else if out_r {
            (a * e_rho + z * ez, e_rho, rho - a, Self::SIDE)
        } else {
            let (d_side, d_top, d_bot) = (a - rho, h - z, z + h);
            if d_side <= d_top && d_side <= d_bot {
                (a * e_rho + z * ez, e_rho, -d_side, Self::SIDE)
            } else if d_top <= d_bot {
                (rho * e_rho + h * ez, ez, -d_top, Self::TOP)
            } else {
                (rho * e_rho - h * ez, -ez, -d_bot, Self::BOTTOM)
            }
        };
        let overlap = r - distance;
        if overlap > -margin {
            emit(SurfaceContact {
                point,
                normal,
                overlap,
                feature,
                curvature_radius: f64::INFINITY,
            });
        }
    }

    fn display_triangles(&self, out: &mut Vec<[Vector3<f64>; 3]>) {
        super::tessellate::cylinder(self.radius, self.half_height, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::test_support::{assert_close, assert_vec, contacts};

    fn one(s: &Cylinder, c: Vector3<f64>, r: f64) -> SurfaceContact {
        let k = contacts(s, c, r, 0.0);
        assert_eq!(k.len(), 1, "expected one contact at {c:?}, got {k:?}");
        k[0]
    }

    #[test]
    fn side_contact() {
        let s = Cylinder::new(0.3, 0.5);
        let dir = Vector3::new(0.6, 0.8, 0.0);
        let k = one(&s, 0.35 * dir + Vector3::new(0.0, 0.0, 0.2), 0.1);
        assert_eq!(k.feature, Cylinder::SIDE);
        assert_close(k.overlap, 0.05, 1e-15);
        assert_vec(k.normal, dir, 1e-15);
        assert_vec(k.point, Vector3::new(0.18, 0.24, 0.2), 1e-15);
    }

    #[test]
    fn cap_contacts() {
        let s = Cylinder::new(0.3, 0.5);
        let k = one(&s, Vector3::new(0.1, -0.1, 0.58), 0.1);
        assert_eq!(k.feature, Cylinder::TOP);
        assert_close(k.overlap, 0.02, 1e-15);
        assert_vec(k.normal, Vector3::z(), 0.0);
        assert_vec(k.point, Vector3::new(0.1, -0.1, 0.5), 1e-15);
        let k = one(&s, Vector3::new(0.0, 0.0, -0.55), 0.1);
        assert_eq!(k.feature, Cylinder::BOTTOM);
        assert_close(k.overlap, 0.05, 1e-15);
        assert_vec(k.normal, -Vector3::z(), 0.0);
    }

    #[test]
    fn rim_edge_contact() {
        let s = Cylinder::new(0.3, 0.5);
        // 0.03 out radially and 0.04 above: distance 0.05 from the rim.
        let k = one(&s, Vector3::new(0.0, 0.33, 0.54), 0.06);
        assert_eq!(k.feature, Cylinder::TOP_RIM);
        assert_close(k.overlap, 0.01, 1e-14);
        assert_vec(k.normal, Vector3::new(0.0, 0.6, 0.8), 1e-13);
        assert_vec(k.point, Vector3::new(0.0, 0.3, 0.5), 1e-15);
        let k = one(&s, Vector3::new(-0.33, 0.0, -0.54), 0.06);
        assert_eq!(k.feature, Cylinder::BOTTOM_RIM);
        assert_vec(k.normal, Vector3::new(-0.6, 0.0, -0.8), 1e-13);
    }

    #[test]
    fn centre_inside_uses_nearest_face() {
        let s = Cylinder::new(0.3, 0.5);
        let k = one(&s, Vector3::new(0.0, 0.28, 0.0), 0.01);
        assert_eq!(k.feature, Cylinder::SIDE);
        assert_close(k.overlap, 0.03, 1e-15);
        assert_vec(k.normal, Vector3::y(), 0.0);
        let k = one(&s, Vector3::new(0.0, 0.0, 0.45), 0.01);
        assert_eq!(k.feature, Cylinder::TOP);
        assert_close(k.overlap, 0.06, 1e-15);
    }

    #[test]
    fn beyond_margin() {
        let s = Cylinder::new(0.3, 0.5);
        assert!(contacts(&s, Vector3::new(0.45, 0.0, 0.0), 0.1, 0.04).is_empty());
        assert!(contacts(&s, Vector3::new(0.4, 0.0, 0.6), 0.1, 0.04).is_empty());
        assert_eq!(
            contacts(&s, Vector3::new(0.45, 0.0, 0.0), 0.1, 0.06).len(),
            1
        );
        assert_close(s.bounding_radius(), 0.34f64.sqrt(), 1e-15);
    }
}
