//! Joint limits as force elements: one-sided penalty springs on a joint
//! coordinate `q` (angle \[rad\] for revolute, slide \[m\] for prismatic and
//! cylindrical joints), Adams IMPACT-like.
//!
//! Beyond `q_max`, with penetration `δ = q − q_max`,
//! `f = min(0, −k δ − c·step(δ/d) q̇)`, `step(x) = x²(3 − 2x)` clipped to
//! [0, 1]; symmetrically below `q_min`. The load is continuous in `q`, which
//! the Newton iterations of the implicit integrator need. Potential `½ k δ²`,
//! dissipation `−(f + k δ) q̇`.

use super::{apply, ForceWork};
use crate::body::State;
use crate::joint::{joint_coords, Joint, JointKind, JointLimit};
use crate::kinematics::Kin;
use nalgebra::Vector3;

/// Penalty load of a limit: `(generalised force, potential, dissipation)`.
fn limit_load(l: &JointLimit, q: f64, qd: f64) -> (f64, f64, f64) {
    let (pen, sign) = if q > l.upper {
        (q - l.upper, 1.0)
    } else if q < l.lower {
        (q - l.lower, -1.0)
    } else {
        return (0.0, 0.0, 0.0);
    };
    let x = if l.damping_depth > 0.0 {
        (pen.abs() / l.damping_depth).min(1.0)
    } else {
        1.0
    };
    let c = l.damping * x * x * (3.0 - 2.0 * x);
    let mut f = -l.stiffness * pen - c * qd;
    if f * sign > 0.0 {
        f = 0.0;
    }
    let damping_force = f + l.stiffness * pen;
    (f, 0.5 * l.stiffness * pen * pen, -damping_force * qd)
}

/// Adds the penalty loads of active joint limits: a torque `τ z_i` for
/// revolute joints, a force `f z_i` at marker j for sliding joints (and the
/// opposite load on body i).
pub(crate) fn eval_limits(joints: &[Joint], st: &State, kin: &Kin, fw: &mut ForceWork) {
    for j in joints {
        let Some(l) = &j.limit else { continue };
        let c = joint_coords(j, st, kin);
        let z = Vector3::zeros();
        if j.kind == JointKind::Revolute {
            let (tau, v, d) = limit_load(l, c.angle, c.angle_rate);
            if tau != 0.0 || v != 0.0 {
                let t = c.z_i * tau;
                apply(fw, st, j.mj.body, &c.p_j, &z, &t);
                apply(fw, st, j.mi.body, &c.p_j, &z, &(-t));
                fw.spring_energy += v;
                fw.dissipation += d;
            }
        } else if j.kind.has_slide() {
            let (f, v, d) = limit_load(l, c.slide, c.slide_rate);
            if f != 0.0 || v != 0.0 {
                let fv = c.z_i * f;
                apply(fw, st, j.mj.body, &c.p_j, &fv, &z);
                apply(fw, st, j.mi.body, &c.p_j, &(-fv), &z);
                fw.spring_energy += v;
                fw.dissipation += d;
            }
        }
    }
}
