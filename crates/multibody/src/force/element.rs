//! Force elements after build: attachment points resolved to body frames
//! and their loads at a state (laws in [`crate::force`]).

use super::{apply, ForceWork};
use crate::body::State;
use crate::kinematics::{point, Attach, Kin};
use crate::time_function::TimeFunction;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// A force element with its attachment points fixed in the bodies.
#[derive(Debug, Clone)]
pub(crate) enum Element {
    Spring {
        i: Attach,
        j: Attach,
        k: f64,
        c: f64,
        l0: f64,
        act: TimeFunction,
        report: usize,
    },
    Torsion {
        bi: Option<usize>,
        bj: Option<usize>,
        axis_i: Vector3<f64>,
        rel0: UnitQuaternion<f64>,
        k: f64,
        c: f64,
        theta0: f64,
    },
    Bushing {
        i: Attach,
        j: Attach,
        axes_i: Matrix3<f64>,
        rel0: UnitQuaternion<f64>,
        k: Vector3<f64>,
        c: Vector3<f64>,
        kr: Vector3<f64>,
        cr: Vector3<f64>,
    },
}

fn orientation(st: &State, b: Option<usize>) -> UnitQuaternion<f64> {
    b.map(|b| st.p[b]).unwrap_or_else(UnitQuaternion::identity)
}

fn omega(st: &State, b: Option<usize>) -> Vector3<f64> {
    b.map(|b| st.w[b]).unwrap_or_else(Vector3::zeros)
}

fn rot_of(kin: &Kin, b: Option<usize>) -> Matrix3<f64> {
    b.map(|b| kin.rot[b]).unwrap_or_else(Matrix3::identity)
}

/// Rotation vector of body j relative to its assembly pose seen from body i,
/// in body i's frame: `log(R_iᵀ R_j R_rel0ᵀ)`.
fn relative_rotation(
    st: &State,
    bi: Option<usize>,
    bj: Option<usize>,
    rel0: &UnitQuaternion<f64>,
) -> Vector3<f64> {
    let qi = orientation(st, bi);
    let qj = orientation(st, bj);
    (qi.inverse() * qj * rel0.inverse()).scaled_axis()
}

/// Evaluates all elements at `(st, t)` and adds their loads to `fw`.
pub(crate) fn eval_elements(
    elements: &[Element],
    st: &State,
    kin: &Kin,
    t: f64,
    fw: &mut ForceWork,
) {
    for e in elements {
        match e {
            Element::Spring {
                i,
                j,
                k,
                c,
                l0,
                act,
                report,
            } => {
                let ai = point(st, kin, i);
                let aj = point(st, kin, j);
                let d = aj.p - ai.p;
                let l = d.norm();
                let n = if l > 0.0 { d / l } else { Vector3::zeros() };
                let ldot = n.dot(&(aj.vel - ai.vel));
                let fa = act.eval(t).value;
                let f = -k * (l - l0) - c * ldot + fa;
                let fv = n * f;
                let z = Vector3::zeros();
                apply(fw, st, j.body, &aj.p, &fv, &z);
                apply(fw, st, i.body, &ai.p, &(-fv), &z);
                fw.spring_energy += 0.5 * k * (l - l0) * (l - l0);
                fw.dissipation += c * ldot * ldot;
                fw.actuator_power += fa * ldot;
                let r = &mut fw.springs[*report];
                r.force = f;
                r.length = l;
                r.rate = ldot;
            }
            Element::Torsion {
                bi,
                bj,
                axis_i,
                rel0,
                k,
                c,
                theta0,
            } => {
                let phi = relative_rotation(st, *bi, *bj, rel0);
                let theta = phi.dot(axis_i) - theta0;
                let e = rot_of(kin, *bi) * axis_i;
                let rate = (omega(st, *bj) - omega(st, *bi)).dot(&e);
                let tau = e * (-k * theta - c * rate);
                if let Some(b) = bj {
                    fw.tau[*b] += tau;
                }
                if let Some(b) = bi {
                    fw.tau[*b] -= tau;
                }
                fw.spring_energy += 0.5 * k * theta * theta;
                fw.dissipation += c * rate * rate;
            }
            Element::Bushing {
                i,
                j,
                axes_i,
                rel0,
                k,
                c,
                kr,
                cr,
            } => {
                let ai = point(st, kin, i);
                let aj = point(st, kin, j);
                let ri = rot_of(kin, i.body);
                let a = ri * axes_i;
                let wi = omega(st, i.body);
                let wj = omega(st, j.body);
                let d = aj.p - ai.p;
                let delta = a.transpose() * d;
                let ddelta = a.transpose() * (aj.vel - ai.vel - wi.cross(&d));
                let phi = axes_i.transpose() * relative_rotation(st, i.body, j.body, rel0);
                let dphi = a.transpose() * (wj - wi);
                let fl = -k.component_mul(&delta) - c.component_mul(&ddelta);
                let tl = -kr.component_mul(&phi) - cr.component_mul(&dphi);
                let f = a * fl;
                let tau = a * tl;
                apply(fw, st, j.body, &aj.p, &f, &tau);
                apply(fw, st, i.body, &aj.p, &(-f), &(-tau));
                fw.spring_energy +=
                    0.5 * (delta.dot(&k.component_mul(&delta)) + phi.dot(&kr.component_mul(&phi)));
                fw.dissipation +=
                    ddelta.dot(&c.component_mul(&ddelta)) + dphi.dot(&cr.component_mul(&dphi));
            }
        }
    }
}
