//! The checks of a `[wheel]` section (see [`crate::schema::Wheel`]).

use super::Checker;
use crate::schema::{DrivenCoordinate, JointKind, Motion, Scene, Shape, Wheel};

/// Slip ratios accepted. s = 1 − v/(ωR) measures a driven wheel: 0 is free
/// rolling (v = ωR), 1 spinning in place (v = 0). Outside, v would be
/// negative (s > 1: the wheel reverses while it spins forward) or the wheel
/// would be braked (s < 0: v > ωR), which this ratio describes badly (it
/// runs to −∞ as the wheel locks; braking is measured by skid, 1 − ωR/v).
pub const SLIP_RANGE: std::ops::RangeInclusive<f64> = 0.0..=1.0;

/// Largest spin accepted \[rad/s\]: beyond this a value is a unit mistake
/// (rpm for rad/s) rather than a soil-bin test.
pub const MAX_ANGULAR_VELOCITY: f64 = 1e3;

/// Refuses, by key, a wheel section the run cannot honour.
pub(super) fn check_wheel(c: &mut Checker, scene: &Scene, w: &Wheel) {
    c.positive("wheel.radius", w.radius);
    c.below("wheel.radius", w.radius, super::MAX_LENGTH_M, "m");
    if c.finite("wheel.angular_velocity", w.angular_velocity) {
        if w.angular_velocity <= 0.0 {
            c.push(
                "wheel.angular_velocity",
                format!(
                    "must be > 0 (the slip 1 − v/(ωR) is undefined at ω = 0; the wheel rolls towards +x about +y), got {}",
                    w.angular_velocity
                ),
            );
        }
        c.below(
            "wheel.angular_velocity",
            w.angular_velocity,
            MAX_ANGULAR_VELOCITY,
            "rad/s",
        );
    }
    c.range(
        "wheel.slip",
        w.slip,
        *SLIP_RANGE.start(),
        *SLIP_RANGE.end(),
        "in [0, 1] (0 free rolling, 1 spinning in place; a braked wheel, v > ωR, is described by skid)",
    );
    let [start, end] = w.steady_window;
    if c.finite("wheel.steady_window[0]", start)
        && c.finite("wheel.steady_window[1]", end)
        && (start < 0.0 || start >= end || end > scene.duration * (1.0 + 1e-12))
    {
        c.push(
            "wheel.steady_window",
            format!(
                "must satisfy 0 <= start < end <= duration ({} s), got [{start}, {end}]",
                scene.duration
            ),
        );
    }
    let Some(i) = scene.bodies.iter().position(|b| b.name == w.body) else {
        c.push("wheel.body", format!("no body named {:?}", w.body));
        return;
    };
    let body = &scene.bodies[i];
    match &body.shape {
        None => c.push(
            "wheel.body",
            format!("body {:?} has no contact shape", w.body),
        ),
        Some(Shape::Cylinder { radius, .. }) => {
            if (radius - w.radius).abs() > 1e-9 * radius.abs() {
                c.push(
                    "wheel.radius",
                    format!(
                        "must be the cylinder's radius (bodies[{i}].shape.radius = {radius}), got {}",
                        w.radius
                    ),
                );
            }
            let axle = rotate(body.orientation, [0.0, 0.0, 1.0]);
            if (axle[1].abs() - 1.0).abs() > 1e-6 {
                c.push(
                    format!("bodies[{i}].orientation"),
                    format!("must turn the cylinder's axis (body z) onto world y, the wheel's axle; it points along {axle:?}"),
                );
            }
        }
        Some(_) => {}
    }
    match &body.motion {
        Motion::Prescribed { velocity_csv, .. } => {
            if velocity_csv.is_some() {
                c.push(
                    format!("bodies[{i}].motion.velocity_csv"),
                    "[wheel] sets the wheel's motion from its slip: remove the CSV",
                );
            }
            if let Some([depth, duration]) = w.plunge {
                if c.finite("wheel.plunge[0]", depth) && (depth <= 0.0 || depth > w.radius) {
                    c.push(
                        "wheel.plunge[0]",
                        format!("the depth must be > 0 and at most the radius {} m (the axle stays above the soil's surface), got {depth}", w.radius),
                    );
                }
                if c.finite("wheel.plunge[1]", duration) && (duration <= 0.0 || duration > start) {
                    c.push(
                        "wheel.plunge[1]",
                        format!("the duration must be > 0 and end by the steady window's start ({start} s), got {duration}"),
                    );
                }
            }
            for (key, d) in [
                ("wheel.travel_driver", &w.travel_driver),
                ("wheel.spin_driver", &w.spin_driver),
            ] {
                if d.is_some() {
                    c.push(
                        key,
                        "drives a dynamic wheel (two-way); a prescribed wheel needs none",
                    );
                }
            }
        }
        Motion::Dynamic => {
            if w.plunge.is_some() {
                c.push(
                    "wheel.plunge",
                    "moves a prescribed wheel (one-way); a dynamic wheel sinks under its load",
                );
            }
            check_driver(
                c,
                scene,
                "wheel.travel_driver",
                &w.travel_driver,
                Drive::Travel,
            );
            check_driver(
                c,
                scene,
                "wheel.spin_driver",
                &w.spin_driver,
                Drive::Spin(&w.body),
            );
        }
    }
}

enum Drive<'a> {
    /// A slide along world +x.
    Travel,
    /// An angle about world +y of a joint that holds the wheel.
    Spin(&'a str),
}

fn check_driver(c: &mut Checker, scene: &Scene, key: &str, name: &Option<String>, drive: Drive) {
    let Some(name) = name else {
        c.push(
            key,
            "a dynamic wheel (two-way) needs it: the name of its joint driver",
        );
        return;
    };
    let drivers = scene
        .multibody
        .as_ref()
        .map(|m| &m.drivers[..])
        .unwrap_or(&[]);
    let Some(d) = drivers.iter().position(|d| &d.name == name) else {
        c.push(key, format!("no multibody.drivers entry named {name:?}"));
        return;
    };
    let driver = &drivers[d];
    let dkey = |f: &str| format!("multibody.drivers[{d}].{f}");
    if driver.amplitude != 0.0 {
        c.push(
            dkey("amplitude"),
            format!(
                "must be 0: [wheel] drives {name:?} at a constant rate, got {}",
                driver.amplitude
            ),
        );
    }
    let joints = scene
        .multibody
        .as_ref()
        .map(|m| &m.joints[..])
        .unwrap_or(&[]);
    let Some(joint) = joints.get(driver.joint) else {
        return;
    };
    let n = joint.axis.iter().map(|x| x * x).sum::<f64>().sqrt();
    let axis = joint.axis.map(|x| x / n);
    let (coordinate, kind, along, what) = match drive {
        Drive::Travel => (DrivenCoordinate::Slide, JointKind::Prismatic, 0, "+x"),
        Drive::Spin(_) => (DrivenCoordinate::Angle, JointKind::Revolute, 1, "+y"),
    };
    if driver.coordinate != coordinate {
        c.push(
            dkey("coordinate"),
            format!(
                "must be {coordinate:?} for {key}, got {:?}",
                driver.coordinate
            ),
        );
    }
    if joint.kind != kind || (axis[along] - 1.0).abs() > 1e-9 {
        c.push(
            format!("multibody.joints[{}]", driver.joint),
            format!(
                "{key} needs a {kind:?} joint with axis {what}, got a {:?} joint with axis {:?}",
                joint.kind, joint.axis
            ),
        );
    }
    if let Drive::Spin(body) = drive {
        if joint.body_b != body && joint.body_a != body {
            c.push(
                format!("multibody.joints[{}]", driver.joint),
                format!(
                    "{key} must turn the wheel {body:?}, the joint holds {:?} and {:?}",
                    joint.body_a, joint.body_b
                ),
            );
        }
    }
}

/// `v` rotated by the unit quaternion `q` (w, x, y, z).
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [w, x, y, z] = q;
    let u = [x, y, z];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let t = cross(u, v).map(|c| 2.0 * c);
    let ut = cross(u, t);
    std::array::from_fn(|k| v[k] + w * t[k] + ut[k])
}
