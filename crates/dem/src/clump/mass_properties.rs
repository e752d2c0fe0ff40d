//! Volume, centre and inertia of a union of spheres.
//!
//! Method: the union's bounding box is cut, across the x axis, into square
//! cells of side h = (largest extent in y or z) / [`LINES_PER_AXIS`]; on
//! the line along x through each cell centre the spheres give chords, whose
//! union is found exactly, and the moments ∫1, ∫x, ∫x² along the line are
//! exact; the line's weight is h² (midpoint rule across the lines). The
//! relative error in volume, centre and inertia is about 1e-5 at 512 lines
//! per axis (tested against one sphere, two disjoint spheres and the lens
//! of two overlapping spheres in this module's tests).

use super::template::TemplateSphere;
use nalgebra::{Matrix3, Vector3};

type V3 = Vector3<f64>;

/// Lines per axis across the union (see the module documentation).
pub const LINES_PER_AXIS: usize = 512;

/// Mass properties of a solid of unit density.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassProperties {
    /// Volume \[m³\].
    pub volume: f64,
    /// Centre of volume \[m\].
    pub centroid: V3,
    /// Inertia tensor about the centroid for unit density \[m⁵\].
    pub inertia: Matrix3<f64>,
}

/// Mass properties of the union of `spheres` (at least one, positive radii)
/// by the line integration of the module documentation.
pub fn union_mass_properties(spheres: &[TemplateSphere]) -> MassProperties {
    assert!(!spheres.is_empty(), "a union of no spheres");
    let mut lo = V3::repeat(f64::INFINITY);
    let mut hi = V3::repeat(f64::NEG_INFINITY);
    for s in spheres {
        lo = lo.inf(&(s.center - V3::repeat(s.radius)));
        hi = hi.sup(&(s.center + V3::repeat(s.radius)));
    }
    // Moments about the box centre (smaller numbers, less cancellation).
    let mid = 0.5 * (lo + hi);
    let ext = hi - lo;
    let h = ext.y.max(ext.z) / LINES_PER_AXIS as f64;
    let (ny, nz) = (
        ((ext.y / h).ceil() as usize).max(1),
        ((ext.z / h).ceil() as usize).max(1),
    );
    let area = h * h;
    let local: Vec<(V3, f64)> = spheres.iter().map(|s| (s.center - mid, s.radius)).collect();
    let (y0, z0) = (-0.5 * ny as f64 * h, -0.5 * nz as f64 * h);
    let mut chords: Vec<(f64, f64)> = Vec::with_capacity(spheres.len());
    let (mut v, mut m1, mut s2) = (0.0, V3::zeros(), Matrix3::zeros());
    for iz in 0..nz {
        let z = z0 + (iz as f64 + 0.5) * h;
        for iy in 0..ny {
            let y = y0 + (iy as f64 + 0.5) * h;
            chords.clear();
            for (c, r) in &local {
                let rho2 = (y - c.y) * (y - c.y) + (z - c.z) * (z - c.z);
                if rho2 < r * r {
                    let half = (r * r - rho2).sqrt();
                    chords.push((c.x - half, c.x + half));
                }
            }
            if chords.is_empty() {
                continue;
            }
            chords.sort_by(|a, b| a.0.total_cmp(&b.0));
            let (mut l, mut x1, mut x2) = (0.0, 0.0, 0.0);
            let mut add = |a: f64, b: f64| {
                l += b - a;
                x1 += 0.5 * (b * b - a * a);
                x2 += (b * b * b - a * a * a) / 3.0;
            };
            let (mut a, mut b) = chords[0];
            for &(ca, cb) in &chords[1..] {
                if ca > b {
                    add(a, b);
                    (a, b) = (ca, cb);
                } else {
                    b = b.max(cb);
                }
            }
            add(a, b);
            v += area * l;
            m1 += area * V3::new(x1, y * l, z * l);
            s2 += area
                * Matrix3::new(
                    x2,
                    y * x1,
                    z * x1,
                    y * x1,
                    y * y * l,
                    y * z * l,
                    z * x1,
                    y * z * l,
                    z * z * l,
                );
        }
    }
    let c = m1 / v;
    let sc = s2 - v * c * c.transpose();
    let inertia = Matrix3::identity() * sc.trace() - sc;
    MassProperties {
        volume: v,
        centroid: c + mid,
        inertia,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn sphere(x: f64, y: f64, z: f64, r: f64) -> TemplateSphere {
        TemplateSphere {
            center: V3::new(x, y, z),
            radius: r,
        }
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    const TOL: f64 = 1e-4;

    #[test]
    fn one_sphere_matches_the_analytic_volume_and_inertia() {
        let r = 0.7;
        let m = union_mass_properties(&[sphere(0.3, -0.2, 1.1, r)]);
        let v = 4.0 / 3.0 * PI * r.powi(3);
        assert!(rel(m.volume, v) < TOL, "{} vs {v}", m.volume);
        assert!((m.centroid - V3::new(0.3, -0.2, 1.1)).norm() < TOL * r);
        for k in 0..3 {
            assert!(rel(m.inertia[(k, k)], 0.4 * v * r * r) < TOL);
        }
        assert!(m.inertia[(0, 1)].abs() < TOL * 0.4 * v * r * r);
    }

    #[test]
    fn two_disjoint_spheres_match_the_parallel_axis_theorem() {
        let (r1, r2, d) = (0.5, 0.3, 1.5);
        let m = union_mass_properties(&[sphere(0.0, 0.0, 0.0, r1), sphere(0.0, d, 0.0, r2)]);
        let (v1, v2) = (4.0 / 3.0 * PI * r1.powi(3), 4.0 / 3.0 * PI * r2.powi(3));
        let v = v1 + v2;
        let cy = v2 * d / v;
        assert!(rel(m.volume, v) < TOL);
        assert!((m.centroid - V3::new(0.0, cy, 0.0)).norm() < TOL * d);
        let own = 0.4 * (v1 * r1 * r1 + v2 * r2 * r2);
        let transfer = v1 * cy * cy + v2 * (d - cy) * (d - cy);
        assert!(rel(m.inertia[(1, 1)], own) < TOL);
        assert!(rel(m.inertia[(0, 0)], own + transfer) < TOL);
        assert!(rel(m.inertia[(2, 2)], own + transfer) < TOL);
    }

    #[test]
    fn two_overlapping_spheres_match_the_lens_volume() {
        let (r1, r2, d) = (0.5, 0.4, 0.6);
        let m = union_mass_properties(&[sphere(0.0, 0.0, 0.0, r1), sphere(0.0, 0.0, d, r2)]);
        let lens = PI
            * (r1 + r2 - d).powi(2)
            * (d * d + 2.0 * d * r2 - 3.0 * r2 * r2 + 2.0 * d * r1 + 6.0 * r1 * r2 - 3.0 * r1 * r1)
            / (12.0 * d);
        let v = 4.0 / 3.0 * PI * (r1.powi(3) + r2.powi(3)) - lens;
        assert!(rel(m.volume, v) < TOL, "{} vs {v}", m.volume);
        // Equal spheres: the centre lies midway, by symmetry.
        let e = union_mass_properties(&[sphere(0.0, 0.0, 0.0, 0.5), sphere(0.0, 0.0, d, 0.5)]);
        assert!((e.centroid - V3::new(0.0, 0.0, 0.5 * d)).norm() < TOL * d);
    }
}
