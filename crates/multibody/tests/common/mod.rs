//! Shared helpers for the verification tests.
#![allow(dead_code)]

use cosim_multibody::*;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// Complete elliptic integral of the first kind K(k) (modulus k) by the
/// arithmetic–geometric mean: K = π / (2 AGM(1, √(1−k²))).
pub fn ellip_k(k: f64) -> f64 {
    let (mut a, mut b) = (1.0f64, (1.0 - k * k).sqrt());
    for _ in 0..60 {
        let an = 0.5 * (a + b);
        b = (a * b).sqrt();
        a = an;
        if (a - b).abs() < 1e-16 * a {
            break;
        }
    }
    std::f64::consts::PI / (2.0 * a)
}

pub fn body(name: &str, mass: f64, inertia: Matrix3<f64>, position: Vector3<f64>) -> BodyDef {
    BodyDef::new(name, mass, inertia, position)
}

/// Joint of `kind` between the ground and `body` at world `origin`, axis world z.
pub fn ground_joint(name: &str, kind: JointKind, body: BodyId, origin: Vector3<f64>) -> JointDef {
    JointDef::world(name, kind, None, Some(body), origin, Vector3::z())
}

/// Thin rod of length `l` along the body x axis: J = diag(ε, m l²/12, m l²/12).
pub fn rod_inertia(m: f64, l: f64) -> Matrix3<f64> {
    let t = m * l * l / 12.0;
    Matrix3::from_diagonal(&Vector3::new(1e-4 * t, t, t))
}

pub fn rot_z(a: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a)
}

/// Linear interpolation of the time where `y` crosses zero between samples.
pub fn crossing(t0: f64, y0: f64, t1: f64, y1: f64) -> f64 {
    t0 + (t1 - t0) * y0 / (y0 - y1)
}
