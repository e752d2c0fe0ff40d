//! The checks of a prescribed body's inline history
//! (`motion = { kind = "prescribed", history = [[t, vx, vy, vz, wx, wy, wz], ...] }`),
//! the rules its CSV form obeys when read.

use super::Checker;
use crate::schema::Motion;

/// Refuses, by key, an inline history the motion cannot follow.
pub(super) fn check_motion_history(c: &mut Checker, i: usize, motion: &Motion) {
    let Motion::Prescribed {
        velocity_csv,
        history,
    } = motion
    else {
        return;
    };
    let key = format!("bodies[{i}].motion.history");
    if history.is_empty() {
        return;
    }
    if velocity_csv.is_some() {
        c.push(&key, "give the history inline or as velocity_csv, not both");
    }
    if history[0][0] != 0.0 {
        c.push(
            format!("{key}[0][0]"),
            format!("the first sample must be at t = 0, got {}", history[0][0]),
        );
    }
    for (n, row) in history.iter().enumerate() {
        for (k, x) in row.iter().enumerate() {
            c.finite(&format!("{key}[{n}][{k}]"), *x);
        }
        if n > 0 && row[0] <= history[n - 1][0] {
            c.push(
                format!("{key}[{n}][0]"),
                format!(
                    "times must increase, got {} after {}",
                    row[0],
                    history[n - 1][0]
                ),
            );
        }
    }
}
