//! Display triangles of the analytic shapes (body frame), for ParaView
//! output only: contact detection never uses them.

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

/// A closed cylinder of radius `r` and half-height `h` along z.
pub fn cylinder(r: f64, h: f64, out: &mut Vec<[V3; 3]>) {
    let tau = std::f64::consts::TAU;
    let at = |k: usize, z: f64| {
        let phi = tau * k as f64 / AROUND as f64;
        V3::new(r * phi.cos(), r * phi.sin(), z)
    };
    for k in 0..AROUND {
        let (a, b, c, d) = (at(k, -h), at(k + 1, -h), at(k + 1, h), at(k, h));
        out.push([a, b, c]);
        out.push([a, c, d]);
        out.push([V3::new(0.0, 0.0, h), d, c]);
        out.push([V3::new(0.0, 0.0, -h), b, a]);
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
}
