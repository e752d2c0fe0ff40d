//! Triangles of the analytic shapes (body frame): coarse ones for ParaView
//! output (contact detection never uses them), and fine ones
//! ([`cube_sphere`]) from which tests and the mesh benchmark build contact
//! meshes to compare against the analytic shape.

use nalgebra::Vector3;

type V3 = Vector3<f64>;

/// Segments around the axis of a tessellated shape.
pub const AROUND: usize = 48;
/// Segments from pole to equator of a tessellated hemisphere.
pub const POLE_TO_EQUATOR: usize = 12;

/// Point of the sphere of radius `r` at polar angle θ from −z and azimuth φ.
fn on_sphere(r: f64, theta: f64, phi: f64) -> V3 {
    V3::new(
        r * theta.sin() * phi.cos(),
        r * theta.sin() * phi.sin(),
        -r * theta.cos(),
    )
}

/// The band θ ∈ [0, θ_max] of a sphere of radius `r` (θ from the −z pole),
/// as `rings` × [`AROUND`] quads split into triangles.
pub fn spherical_cap(r: f64, theta_max: f64, rings: usize, out: &mut Vec<[V3; 3]>) {
    let tau = std::f64::consts::TAU;
    for i in 0..rings {
        let (t0, t1) = (
            theta_max * i as f64 / rings as f64,
            theta_max * (i + 1) as f64 / rings as f64,
        );
        for j in 0..AROUND {
            let (p0, p1) = (
                tau * j as f64 / AROUND as f64,
                tau * (j + 1) as f64 / AROUND as f64,
            );
            let (a, b, c, d) = (
                on_sphere(r, t0, p0),
                on_sphere(r, t0, p1),
                on_sphere(r, t1, p1),
                on_sphere(r, t1, p0),
            );
            if i > 0 {
                out.push([a, b, c]);
            }
            out.push([a, c, d]);
        }
    }
}

/// A closed cylinder of radius `r` and half-height `h` along z, in
/// [`AROUND`] segments.
pub fn cylinder(r: f64, h: f64, out: &mut Vec<[V3; 3]>) {
    cylinder_in(r, h, AROUND, out);
}

/// A closed cylinder of radius `r` and half-height `h` along z, in `around`
/// segments, triangulated as CAD programs export one: each segment of the
/// side is two slivers the full height of the cylinder, each cap a fan of
/// slivers from its centre (4 `around` triangles in all).
pub fn cylinder_in(r: f64, h: f64, around: usize, out: &mut Vec<[V3; 3]>) {
    let tau = std::f64::consts::TAU;
    let at = |k: usize, z: f64| {
        let phi = tau * k as f64 / around as f64;
        V3::new(r * phi.cos(), r * phi.sin(), z)
    };
    for k in 0..around {
        let (a, b, c, d) = (at(k, -h), at(k + 1, -h), at(k + 1, h), at(k, h));
        out.push([a, b, c]);
        out.push([a, c, d]);
        out.push([V3::new(0.0, 0.0, h), d, c]);
        out.push([V3::new(0.0, 0.0, -h), b, a]);
    }
}

/// A sphere of radius `r` about the origin as 12 `n`² triangles: each face
/// of a cube split into `n` × `n` cells at equal angles, projected onto
/// the sphere. Vertices lie on the sphere; triangles are counter-clockwise
/// seen from outside, each cell is split along the diagonal that keeps the
/// mesh convex, and a vertex shared by two cube faces is computed with the
/// same operations on both, so the soup welds exactly.
pub fn cube_sphere(r: f64, n: usize, out: &mut Vec<[V3; 3]>) {
    let n = n.max(1);
    // Coordinate along a cube face, at equal angles from its centre; the
    // ends are exact so cube edges are shared bit for bit.
    let at = |i: usize| -> f64 {
        match i {
            0 => -1.0,
            i if i == n => 1.0,
            i => (std::f64::consts::FRAC_PI_4 * (2.0 * i as f64 / n as f64 - 1.0)).tan(),
        }
    };
    let (x, y, z) = (V3::x(), V3::y(), V3::z());
    // (normal, t1, t2) with t1 × t2 = normal, so cells counter-clockwise in
    // (t1, t2) face outwards.
    for (normal, t1, t2) in [
        (x, y, z),
        (-x, z, y),
        (y, z, x),
        (-y, x, z),
        (z, x, y),
        (-z, y, x),
    ] {
        let p = |i: usize, j: usize| {
            let q = normal + at(i) * t1 + at(j) * t2;
            q * (r / q.norm())
        };
        for j in 0..n {
            for i in 0..n {
                let (a, b, c, d) = (p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1));
                // The four corners are not coplanar: split the cell along
                // the diagonal that folds outwards, so the mesh is convex.
                if (d - a).dot(&(b - a).cross(&(c - a))) <= 0.0 {
                    out.push([a, b, c]);
                    out.push([a, c, d]);
                } else {
                    out.push([a, b, d]);
                    out.push([b, c, d]);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area(tris: &[[V3; 3]]) -> f64 {
        tris.iter()
            .map(|[a, b, c]| 0.5 * (b - a).cross(&(c - a)).norm())
            .sum()
    }

    #[test]
    fn tessellated_areas_approach_the_exact_ones() {
        let mut t = Vec::new();
        spherical_cap(0.408, std::f64::consts::FRAC_PI_2, POLE_TO_EQUATOR, &mut t);
        let exact = 2.0 * std::f64::consts::PI * 0.408f64.powi(2);
        assert!((area(&t) - exact).abs() / exact < 0.01, "{}", area(&t));
        assert!(t
            .iter()
            .flatten()
            .all(|p| p.z <= 1e-12 && (p.norm() - 0.408).abs() < 1e-12));
        let mut c = Vec::new();
        cylinder(0.1, 0.2, &mut c);
        let exact = 2.0 * std::f64::consts::PI * 0.1 * (0.1 + 0.4);
        assert!((area(&c) - exact).abs() / exact < 0.01, "{}", area(&c));
    }

    #[test]
    fn cube_sphere_is_closed_outward_and_on_the_sphere() {
        let mut t = Vec::new();
        cube_sphere(0.3, 8, &mut t);
        assert_eq!(t.len(), 12 * 64);
        let exact = 4.0 * std::f64::consts::PI * 0.09;
        assert!((area(&t) - exact).abs() / exact < 0.01, "{}", area(&t));
        assert!(t.iter().flatten().all(|p| (p.norm() - 0.3).abs() < 1e-15));
        for [a, b, c] in &t {
            let n = (b - a).cross(&(c - a));
            assert!(n.dot(&(a + b + c)) > 0.0, "inward face");
            let above = t
                .iter()
                .flatten()
                .map(|p| (p - a).dot(&n))
                .fold(0.0, f64::max);
            assert!(above <= 1e-15 * n.norm(), "not convex: {above}");
        }
        let mesh = crate::geometry::TriMesh::from_triangles(&t, 0.0).unwrap();
        assert_eq!(mesh.vertices().len(), 6 * 64 + 2);
        assert!((0..mesh.edge_count() as u32).all(|e| mesh.edge_face_count(e) == 2));
    }
}
