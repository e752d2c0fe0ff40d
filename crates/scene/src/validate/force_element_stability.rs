//! Springs, rotational springs and bushings against the multibody step of
//! an explicit integrator. A force element of stiffness `k` and damping `c`
//! on an effective mass `m_eff` has eigenvalues of magnitude at most
//! `λ = max(ω, c / m_eff)`, `ω = √(k / m_eff)`; an explicit scheme diverges
//! once `λ h` leaves its stability region, `h` the substep
//! (`coupling.interval / multibody.substeps`): `λ h ≤ 2` for the
//! Verlet-type `explicit`, `λ h ≤ 2.785` for `rk4` (the edge of its region
//! on the real axis; on the imaginary axis it is 2√2). `generalized_alpha`
//! is unconditionally stable and is not checked.
//!
//! `1 / m_eff` is bounded above by the bodies' free mobility at the
//! element's point and direction, `1/m + |r × n|² / J_min` per body
//! (`J_min` its smallest principal moment, ground contributing nothing):
//! joints only lower it, so the bound never passes an unstable element.

use super::mass_properties::{centre_of_mass, symmetric_eigenvalues};
use super::Checker;
use crate::schema::{Body, Integrator, Multibody, Scene};

/// Largest `λ h` the Verlet-type explicit integrator is stable at.
pub const EXPLICIT_STABILITY_LIMIT: f64 = 2.0;

/// Largest `λ h` classical RK4 is stable at on the real axis (2.785; the
/// imaginary axis reaches 2√2 ≈ 2.828).
pub const RK4_STABILITY_LIMIT: f64 = 2.785;

/// Mass and smallest principal moment of inertia of a body, and its centre
/// of mass at t = 0.
struct Inertial {
    mass: f64,
    least_moment: f64,
    com: [f64; 3],
}

fn inertial(b: &Body) -> Option<Inertial> {
    let [ixx, iyy, izz] = b.inertia;
    let [ixy, ixz, iyz] = b.inertia_products;
    let least = symmetric_eigenvalues([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])[0];
    (b.mass.is_finite() && b.mass > 0.0 && least.is_finite() && least > 0.0).then(|| Inertial {
        mass: b.mass,
        least_moment: least,
        com: centre_of_mass(b),
    })
}

/// Upper bound on one body's translational mobility (1/kg) at world point
/// `p` along unit direction `n` (`None`: any direction).
fn translational_mobility(body: &Inertial, p: &[f64; 3], n: Option<[f64; 3]>) -> f64 {
    let r: [f64; 3] = std::array::from_fn(|k| p[k] - body.com[k]);
    let lever2 = match n {
        Some(n) => {
            let c = [
                r[1] * n[2] - r[2] * n[1],
                r[2] * n[0] - r[0] * n[2],
                r[0] * n[1] - r[1] * n[0],
            ];
            c.iter().map(|x| x * x).sum::<f64>()
        }
        None => r.iter().map(|x| x * x).sum::<f64>(),
    };
    1.0 / body.mass + lever2 / body.least_moment
}

/// The step, the integrator's name and its limit; none for an integrator
/// without a step limit.
fn step_and_limit(scene: &Scene, mb: &Multibody) -> Option<(f64, &'static str, f64)> {
    let (name, limit) = match mb.integrator {
        Integrator::Explicit => ("explicit", EXPLICIT_STABILITY_LIMIT),
        Integrator::Rk4 => ("rk4", RK4_STABILITY_LIMIT),
        Integrator::GeneralizedAlpha => return None,
    };
    let h = scene.coupling.interval / f64::from(mb.substeps);
    (h.is_finite() && h > 0.0).then_some((h, name, limit))
}

/// One element's stiffness and damping on the mobility `mobility` (1/kg or
/// 1/(kg·m²)), checked against the step.
struct Element<'a> {
    key: String,
    what: &'a str,
    stiffness: f64,
    damping: f64,
    mobility: f64,
    units: [&'static str; 3],
}

/// Refuses every spring, rotational spring and bushing whose `λ h` passes
/// the explicit integrator's stability limit.
pub(super) fn check_force_element_stability(c: &mut Checker, scene: &Scene, mb: &Multibody) {
    let Some((h, integrator, limit)) = step_and_limit(scene, mb) else {
        return;
    };
    let body = |name: &str| -> Option<Option<Inertial>> {
        if name == "ground" {
            return Some(None);
        }
        scene
            .bodies
            .iter()
            .find(|b| b.name == name)
            .map(inertial)
            .filter(Option::is_some)
    };
    let mut elements = Vec::new();
    for (i, s) in mb.springs.iter().enumerate() {
        let (Some(a), Some(b)) = (body(&s.body_a), body(&s.body_b)) else {
            continue;
        };
        let d: [f64; 3] = std::array::from_fn(|k| s.point_b[k] - s.point_a[k]);
        let len = d.iter().map(|x| x * x).sum::<f64>().sqrt();
        let n = (len > 0.0).then(|| d.map(|x| x / len));
        let mobility = a
            .as_ref()
            .map_or(0.0, |a| translational_mobility(a, &s.point_a, n))
            + b.as_ref()
                .map_or(0.0, |b| translational_mobility(b, &s.point_b, n));
        elements.push(Element {
            key: format!("multibody.springs[{i}]"),
            what: &s.name,
            stiffness: s.stiffness,
            damping: s.damping,
            mobility,
            units: ["N/m", "N·s/m", "kg"],
        });
    }
    for (i, r) in mb.rotational_springs.iter().enumerate() {
        let (Some(a), Some(b)) = (body(&r.body_a), body(&r.body_b)) else {
            continue;
        };
        let mobility: f64 = [a, b].iter().flatten().map(|x| 1.0 / x.least_moment).sum();
        elements.push(Element {
            key: format!("multibody.rotational_springs[{i}]"),
            what: &r.name,
            stiffness: r.stiffness,
            damping: r.damping,
            mobility,
            units: ["N·m/rad", "N·m·s/rad", "kg·m²"],
        });
    }
    for (i, u) in mb.bushings.iter().enumerate() {
        let (Some(a), Some(b)) = (body(&u.body_a), body(&u.body_b)) else {
            continue;
        };
        for k in 0..3 {
            let mut n = [0.0; 3];
            n[k] = 1.0;
            let mobility: f64 = [&a, &b]
                .iter()
                .filter_map(|x| x.as_ref())
                .map(|x| translational_mobility(x, &u.point, Some(n)))
                .sum();
            elements.push(Element {
                key: format!("multibody.bushings[{i}].stiffness[{k}]"),
                what: &u.name,
                stiffness: u.stiffness[k],
                damping: u.damping[k],
                mobility,
                units: ["N/m", "N·s/m", "kg"],
            });
            let rotational: f64 = [&a, &b]
                .iter()
                .filter_map(|x| x.as_ref())
                .map(|x| 1.0 / x.least_moment)
                .sum();
            elements.push(Element {
                key: format!("multibody.bushings[{i}].rotational_stiffness[{k}]"),
                what: &u.name,
                stiffness: u.rotational_stiffness[k],
                damping: u.rotational_damping[k],
                mobility: rotational,
                units: ["N·m/rad", "N·m·s/rad", "kg·m²"],
            });
        }
    }
    for e in elements {
        check_element(c, &e, h, integrator, limit, scene.coupling.interval);
    }
}

fn check_element(
    c: &mut Checker,
    e: &Element,
    h: f64,
    integrator: &str,
    limit: f64,
    interval: f64,
) {
    if !(e.mobility.is_finite() && e.mobility > 0.0 && e.stiffness >= 0.0 && e.damping >= 0.0) {
        return;
    }
    let omega = (e.stiffness * e.mobility).sqrt();
    let rate = e.damping * e.mobility;
    let (lambda, what, value, unit, term) = if omega >= rate {
        (
            omega,
            "stiffness",
            e.stiffness,
            e.units[0],
            "ω = √(k / m_eff)",
        )
    } else {
        (rate, "damping", e.damping, e.units[1], "c / m_eff")
    };
    if !(lambda.is_finite() && lambda * h > limit) {
        return;
    }
    let substeps = (lambda * interval / limit).ceil();
    let key = if e.key.contains("].stiffness[") || e.key.contains("].rotational_stiffness[") {
        if what == "damping" {
            e.key
                .replace("].stiffness[", "].damping[")
                .replace("].rotational_stiffness[", "].rotational_damping[")
        } else {
            e.key.clone()
        }
    } else {
        format!("{}.{what}", e.key)
    };
    c.push(
        key,
        format!(
            "{what} {value:e} {unit} of {:?} gives {term} = {lambda:.4e} /s on m_eff >= {:.4e} {} \
             and λ h = {:.3} at the multibody step h = coupling.interval / multibody.substeps = \
             {h:e} s, past the {integrator} integrator's stability limit λ h <= {limit} (the run \
             would diverge): set multibody.substeps to at least {substeps:.0} or integrator = \
             \"generalized_alpha\"",
            e.what,
            1.0 / e.mobility,
            e.units[2],
            lambda * h,
        ),
    );
}
