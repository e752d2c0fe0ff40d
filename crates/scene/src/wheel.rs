//! The motion a `[wheel]` section sets: from ω, R and the slip s, the travel
//! speed v = ωR(1 − s) goes into the wheel's prescribed velocity (one-way)
//! or into the carriage's slide driver (two-way), and ω into the wheel's
//! angular velocity or its spin driver. A value the file already sets is
//! kept only when it is the one the section gives; any other is refused, so
//! a sweep over `wheel.slip` cannot be undone by a stale velocity.

use crate::schema::{Motion, Scene, Wheel};
use crate::validate::Issue;

/// The scene with the wheel's motion filled in, and the values the file set
/// that contradict it. A section whose own numbers are out of range (see
/// [`crate::validate::wheel`]) or that names no body changes nothing.
pub fn resolve(mut scene: Scene) -> (Scene, Vec<Issue>) {
    let mut issues = Vec::new();
    let Some(w) = scene.wheel.clone() else {
        return (scene, issues);
    };
    if !inputs_usable(&w) {
        return (scene, issues);
    }
    let Some(wheel) = scene.bodies.iter().position(|b| b.name == w.body) else {
        return (scene, issues);
    };
    let v = w.travel_speed();
    let omega = w.angular_velocity;
    let mut set = |key: String, slot: &mut f64, value: f64| {
        if *slot == 0.0 || same(*slot, value) {
            *slot = value;
        } else {
            issues.push(Issue {
                key,
                rule: format!(
                    "is set by [wheel] to {value} (v = ωR(1 − s), ω about +y): leave it out, got {slot}"
                ),
            });
        }
    };
    let prescribed = matches!(scene.bodies[wheel].motion, Motion::Prescribed { .. });
    for (i, b) in scene.bodies.iter_mut().enumerate() {
        let moves = if prescribed {
            i == wheel
        } else {
            b.motion == Motion::Dynamic
        };
        if !moves {
            continue;
        }
        set(format!("bodies[{i}].velocity[0]"), &mut b.velocity[0], v);
        if i == wheel {
            set(
                format!("bodies[{i}].angular_velocity[1]"),
                &mut b.angular_velocity[1],
                omega,
            );
        }
    }
    if let (true, Some(plunge)) = (prescribed, w.plunge) {
        if let Motion::Prescribed { history, .. } = &mut scene.bodies[wheel].motion {
            let wanted = plunge_history(plunge, v, omega);
            let matches = history.len() == wanted.len()
                && history
                    .iter()
                    .flatten()
                    .zip(wanted.iter().flatten())
                    .all(|(a, b)| same(*a, *b));
            if history.is_empty() || matches {
                *history = wanted;
            } else {
                issues.push(Issue {
                    key: format!("bodies[{wheel}].motion.history"),
                    rule: "is set by [wheel] from its plunge and slip: leave it out".into(),
                });
            }
        }
    }
    if !prescribed {
        if let Some(mb) = &mut scene.multibody {
            for (name, rate) in [(&w.travel_driver, v), (&w.spin_driver, omega)] {
                let Some(name) = name else { continue };
                let Some(d) = mb.drivers.iter().position(|d| &d.name == name) else {
                    continue;
                };
                let c = &mut mb.drivers[d].coefficients;
                let wanted = vec![0.0, rate];
                if c.is_empty()
                    || (c.len() == 2 && c.iter().zip(&wanted).all(|(a, b)| same(*a, *b)))
                {
                    *c = wanted;
                } else {
                    issues.push(Issue {
                        key: format!("multibody.drivers[{d}].coefficients"),
                        rule: format!(
                            "are set by [wheel] to {wanted:?} (a constant rate from t = 0): leave them out, got {c:?}"
                        ),
                    });
                }
            }
        }
    }
    (scene, issues)
}

/// The velocity history of a plunge of `depth` over `duration` [m, s] at
/// travel speed `v` and spin `omega`: the sinking speed w ramps up over the
/// first tenth, holds, and ramps down over the last, so the centre descends
/// w (duration − ramp) = depth.
fn plunge_history([depth, duration]: [f64; 2], v: f64, omega: f64) -> Vec<[f64; 7]> {
    let ramp = 0.1 * duration;
    let w = depth / (duration - ramp);
    [(0.0, 0.0), (ramp, w), (duration - ramp, w), (duration, 0.0)]
        .map(|(t, sink)| [t, v, 0.0, -sink, 0.0, omega, 0.0])
        .to_vec()
}

/// The value the section gives, as a file (or the resolved JSON copy, whose
/// reader may round the last bit) holds it.
fn same(given: f64, value: f64) -> bool {
    (given - value).abs() <= 1e-12 * value.abs()
}

/// The section's own numbers are in range, so the motion they give means
/// something.
fn inputs_usable(w: &Wheel) -> bool {
    let positive = |x: f64| x.is_finite() && x > 0.0;
    positive(w.radius)
        && positive(w.angular_velocity)
        && w.plunge.is_none_or(|[d, t]| positive(d) && positive(t))
        && (crate::validate::wheel::SLIP_RANGE).contains(&w.slip)
}
