//! Basic constraint equations (primitives) and their rows `Φ`, `∂Φ/∂t`,
//! Jacobian blocks of `G` and acceleration right-hand side `c`.

use crate::body::State;
use crate::joint::{JointKind, ResolvedMarker};
use crate::kinematics::{dir, point, Attach, Dir, Kin};
use crate::time_function::TimeFunction;
use nalgebra::Vector3;

/// Basic constraint equations from which joints and drivers are built.
#[derive(Debug, Clone)]
pub(crate) enum Primitive {
    /// `P_b − P_a − r(t) = 0` (3 rows); `r` only for drivers.
    Coincident {
        a: Attach,
        b: Attach,
        target: Option<[TimeFunction; 3]>,
    },
    /// `e_a · e_b = 0` (1 row).
    Perp1 { a: Dir, b: Dir },
    /// `e_a · (P_b − P_a) − f(t) = 0`, `e_a` and `P_a` on the same body (1 row).
    Perp2 {
        e: Dir,
        a: Attach,
        b: Attach,
        offset: TimeFunction,
    },
    /// `atan2((x_a × x_b)·z_a, x_a·x_b) − f(t) = 0` (1 row), for revolute drivers.
    Angle {
        xa: Dir,
        za: Dir,
        xb: Dir,
        f: TimeFunction,
    },
}

impl Primitive {
    pub fn rows(&self) -> usize {
        match self {
            Primitive::Coincident { .. } => 3,
            _ => 1,
        }
    }
}

/// One constraint row: Jacobian blocks for its (up to) two bodies.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Row {
    pub body: [Option<usize>; 2],
    pub jt: [Vector3<f64>; 2],
    pub jr: [Vector3<f64>; 2],
    /// `Φ`
    pub phi: f64,
    /// `∂Φ/∂t`
    pub phi_t: f64,
    /// Acceleration right-hand side `c` (without Baumgarte terms).
    pub c: f64,
}

/// `ω × (ω × a)`
fn centripetal(w: &Vector3<f64>, a: &Vector3<f64>) -> Vector3<f64> {
    w.cross(&w.cross(a))
}

fn wrap_angle(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let mut r = a % two_pi;
    if r > std::f64::consts::PI {
        r -= two_pi;
    } else if r < -std::f64::consts::PI {
        r += two_pi;
    }
    r
}

impl Primitive {
    /// Writes this primitive's rows (`out.len() == self.rows()`).
    pub fn eval(&self, st: &State, kin: &Kin, t: f64, out: &mut [Row]) {
        match self {
            Primitive::Coincident { a, b, target } => {
                let pa = point(st, kin, a);
                let pb = point(st, kin, b);
                let d = pb.p - pa.p;
                let quad = centripetal(&pb.w, &pb.arm) - centripetal(&pa.w, &pa.arm);
                for (k, row) in out.iter_mut().enumerate() {
                    let e = Vector3::ith(k, 1.0);
                    let (f0, f1, f2) = match target {
                        Some(tf) => {
                            let v = tf[k].eval(t);
                            (v.value, v.rate, v.accel)
                        }
                        None => (0.0, 0.0, 0.0),
                    };
                    *row = Row {
                        body: [a.body, b.body],
                        jt: [-e, e],
                        jr: [-pa.arm.cross(&e), pb.arm.cross(&e)],
                        phi: d[k] - f0,
                        phi_t: -f1,
                        c: -quad[k] + f2,
                    };
                }
            }
            Primitive::Perp1 { a, b } => {
                let (ea, wa) = dir(st, kin, a);
                let (eb, wb) = dir(st, kin, b);
                let n = ea.cross(&eb);
                let quad = centripetal(&wa, &ea).dot(&eb)
                    + 2.0 * wa.cross(&ea).dot(&wb.cross(&eb))
                    + ea.dot(&centripetal(&wb, &eb));
                out[0] = Row {
                    body: [a.body, b.body],
                    jt: [Vector3::zeros(), Vector3::zeros()],
                    jr: [n, -n],
                    phi: ea.dot(&eb),
                    phi_t: 0.0,
                    c: -quad,
                };
            }
            Primitive::Perp2 { e, a, b, offset } => {
                let (ea, wa) = dir(st, kin, e);
                let pa = point(st, kin, a);
                let pb = point(st, kin, b);
                let d = pb.p - pa.p;
                let dd = pb.vel - pa.vel;
                let f = offset.eval(t);
                let quad = centripetal(&wa, &ea).dot(&d)
                    + 2.0 * wa.cross(&ea).dot(&dd)
                    + ea.dot(&(centripetal(&pb.w, &pb.arm) - centripetal(&pa.w, &pa.arm)));
                out[0] = Row {
                    body: [a.body, b.body],
                    jt: [-ea, ea],
                    jr: [ea.cross(&(d + pa.arm)), pb.arm.cross(&ea)],
                    phi: ea.dot(&d) - f.value,
                    phi_t: -f.rate,
                    c: -quad + f.accel,
                };
            }
            Primitive::Angle { xa, za, xb, f } => {
                let (xaw, wa) = dir(st, kin, xa);
                let (zaw, _) = dir(st, kin, za);
                let (xbw, wb) = dir(st, kin, xb);
                let theta = xaw.cross(&xbw).dot(&zaw).atan2(xaw.dot(&xbw));
                let fv = f.eval(t);
                let quad = wa.cross(&zaw).dot(&(wb - wa));
                out[0] = Row {
                    body: [xa.body, xb.body],
                    jt: [Vector3::zeros(), Vector3::zeros()],
                    jr: [-zaw, zaw],
                    phi: wrap_angle(theta - fv.value),
                    phi_t: -fv.rate,
                    c: -quad + fv.accel,
                };
            }
        }
    }
}

/// Joint rows expressed as primitives (see the table in [`crate::joint`]).
pub(crate) fn joint_primitives(
    kind: JointKind,
    mi: &ResolvedMarker,
    mj: &ResolvedMarker,
) -> Vec<Primitive> {
    let (pi, pj) = (mi.origin(), mj.origin());
    let coincident = Primitive::Coincident {
        a: pi,
        b: pj,
        target: None,
    };
    let perp1 = |a: Dir, b: Dir| Primitive::Perp1 { a, b };
    let perp2 = |e: Dir| Primitive::Perp2 {
        e,
        a: pi,
        b: pj,
        offset: TimeFunction::Constant(0.0),
    };
    let (xi, yi, zi) = (mi.axis(0), mi.axis(1), mi.axis(2));
    let (xj, yj) = (mj.axis(0), mj.axis(1));
    match kind {
        JointKind::Spherical => vec![coincident],
        JointKind::Revolute => vec![coincident, perp1(zi, xj), perp1(zi, yj)],
        JointKind::Universal => vec![coincident, perp1(zi, xj)],
        JointKind::Cylindrical => vec![perp2(xi), perp2(yi), perp1(zi, xj), perp1(zi, yj)],
        JointKind::Prismatic => vec![
            perp2(xi),
            perp2(yi),
            perp1(zi, xj),
            perp1(zi, yj),
            perp1(xi, yj),
        ],
        JointKind::Fixed => vec![coincident, perp1(zi, xj), perp1(zi, yj), perp1(xi, yj)],
    }
}
