//! The checks of clump templates (`[[particles.templates]]`).

use super::sieve_curve::MAX_SIEVE_SIZE_RATIO;
use super::Checker;
use crate::schema::ParticleTemplate;
use std::path::Path;

/// Most spheres in one template.
pub const MAX_TEMPLATE_SPHERES: usize = 64;

/// Largest ratio of a template's largest to its smallest sphere radius:
/// the neighbour grid's cells are sized by the largest sphere of any
/// particle, so a template's small spheres crowd the cells as the fines of
/// a sieve curve do ([`MAX_SIEVE_SIZE_RATIO`]).
pub const MAX_TEMPLATE_RADIUS_RATIO: f64 = MAX_SIEVE_SIZE_RATIO;

/// Refuses, by key, templates the bed cannot use.
pub(super) fn check_templates(c: &mut Checker, templates: &[ParticleTemplate], base: &Path) {
    for (k, t) in templates.iter().enumerate() {
        let key = |field: &str| format!("particles.templates[{k}].{field}");
        let spheres = match (&t.file, t.spheres.is_empty()) {
            (Some(_), false) => {
                c.push(key("file"), "give spheres or a file, not both");
                continue;
            }
            (None, true) => {
                c.push(
                    key("spheres"),
                    "a template needs at least one sphere (or a file)",
                );
                continue;
            }
            _ => match t.resolved_spheres(base) {
                Ok(s) => s,
                Err(e) => {
                    c.push(key("file"), e);
                    continue;
                }
            },
        };
        let where_ = if t.file.is_some() { "file" } else { "spheres" };
        if spheres.is_empty() {
            c.push(key(where_), "a template needs at least one sphere");
            continue;
        }
        if spheres.len() > MAX_TEMPLATE_SPHERES {
            c.push(
                key(where_),
                format!(
                    "has {} spheres, at most {MAX_TEMPLATE_SPHERES} are allowed",
                    spheres.len()
                ),
            );
        }
        for (i, s) in spheres.iter().enumerate() {
            if !s.iter().all(|x| x.is_finite()) {
                c.push(format!("{}[{i}]", key(where_)), "must be finite numbers");
            } else if s[3] <= 0.0 {
                c.push(
                    format!("{}[{i}]", key(where_)),
                    format!("radius must be positive, got {}", s[3]),
                );
            }
        }
        let (lo, hi) = spheres
            .iter()
            .map(|s| s[3])
            .fold((f64::INFINITY, 0.0f64), |(a, b), r| (a.min(r), b.max(r)));
        if lo > 0.0 && hi / lo > MAX_TEMPLATE_RADIUS_RATIO {
            c.push(
                key(where_),
                format!(
                    "its largest sphere is {:.3} times its smallest; at most {MAX_TEMPLATE_RADIUS_RATIO} \
                     (the neighbour grid's cells are sized by the largest sphere)",
                    hi / lo
                ),
            );
        }
    }
    check_fractions(c, templates);
}

fn check_fractions(c: &mut Checker, templates: &[ParticleTemplate]) {
    if templates.is_empty() {
        return;
    }
    if templates.len() == 1 {
        if let Some(f) = templates[0].fraction {
            if f != 1.0 {
                c.push(
                    "particles.templates[0].fraction",
                    format!("a single template has fraction 1, got {f}"),
                );
            }
        }
        return;
    }
    let mut sum = 0.0;
    for (k, t) in templates.iter().enumerate() {
        match t.fraction {
            None => c.push(
                format!("particles.templates[{k}].fraction"),
                "needed when there are several templates",
            ),
            Some(f) => {
                c.non_negative(&format!("particles.templates[{k}].fraction"), f);
                sum += f;
            }
        }
    }
    if templates.iter().all(|t| t.fraction.is_some()) && (sum - 1.0).abs() > 1e-6 {
        c.push(
            "particles.templates",
            format!("the fractions must sum to 1, got {sum}"),
        );
    }
}
