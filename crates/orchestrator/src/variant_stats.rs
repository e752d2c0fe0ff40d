//! A sweep's or study's variants run as ensembles (`--seeds`): each row
//! gives a metric's mean over the bed seeds with its sample standard
//! deviation and 95 % Student-t interval (those of the variant's ensemble
//! `summary.json`, see [`crate::ensemble`]), and names the metrics whose
//! difference from another row is resolved: their intervals do not overlap.

use std::path::Path;

use cosim_scene::Scene;
use serde_json::{json, Map, Value};

use crate::sweep::{csv_number, VariantResult};

/// A metric's spread over a variant's seeds: (sd, 95 % low, 95 % high).
pub fn spread(r: &VariantResult, name: &str) -> [Option<f64>; 3] {
    let e = r.estimate(name);
    let get = |k: &str| e.and_then(|e| e[k].as_f64());
    [get("sd"), get("ci95_low"), get("ci95_high")]
}

/// The CSV header cells that follow metric `name`'s mean.
pub fn header(name: &str) -> [String; 3] {
    ["sd", "ci95_low", "ci95_high"].map(|s| format!("{name}_{s}"))
}

/// The CSV cells of [`spread`].
pub fn cells(r: &VariantResult, name: &str) -> [String; 3] {
    spread(r, name).map(csv_number)
}

/// Whether two variants' 95 % intervals of a metric do not overlap; false
/// where either has no interval (one seed, or no completed seed).
pub fn resolved(a: &VariantResult, b: &VariantResult, name: &str) -> bool {
    match (spread(a, name), spread(b, name)) {
        ([_, Some(al), Some(ah)], [_, Some(bl), Some(bh)]) => ah < bl || bh < al,
        _ => false,
    }
}

/// The metrics of `names` resolved between `a` and `b`, space-separated.
pub fn resolved_list(a: &VariantResult, b: &VariantResult, names: &[&str]) -> String {
    names
        .iter()
        .filter(|m| resolved(a, b, m))
        .copied()
        .collect::<Vec<_>>()
        .join(" ")
}

/// Seeds of the variant's ensemble that completed.
pub fn seeds_completed(r: &VariantResult) -> Option<usize> {
    r.summary.as_ref()?["seeds_completed"]
        .as_array()
        .map(Vec::len)
}

/// Per metric of `names`: the ensemble's n, mean, sd and interval, for a
/// row of the JSON table; none for one run.
pub fn statistics_json(r: &VariantResult, names: &[&str]) -> Option<Map<String, Value>> {
    r.summary.as_ref()?.get("seeds_completed")?;
    Some(
        names
            .iter()
            .map(|m| {
                let e = r.estimate(m);
                let get = |k: &str| e.map_or(Value::Null, |e| e[k].clone());
                (
                    m.to_string(),
                    json!({ "n": get("n"), "mean": get("mean"), "sd": get("sd"),
                        "ci95_low": get("ci95_low"), "ci95_high": get("ci95_high") }),
                )
            })
            .collect(),
    )
}

/// A variant's deceleration curve (t \[s\], g): its run's, or the mean of its
/// completed seeds' curves with `seeds`.
pub fn curve(scene: &Scene, r: &VariantResult, seeds: bool) -> Option<Vec<(f64, f64)>> {
    r.summary.as_ref()?;
    if !seeds {
        return crate::plot::deceleration_curve(scene, &r.dir)
            .ok()
            .flatten();
    }
    let completed = r.summary.as_ref()?["seeds_completed"].as_array()?;
    let curves: Vec<Vec<(f64, f64)>> = completed
        .iter()
        .filter_map(Value::as_u64)
        .filter_map(|s| {
            let dir = crate::ensemble::seed_dir(&r.dir, s);
            crate::plot::deceleration_curve(scene, Path::new(&dir))
                .ok()
                .flatten()
        })
        .collect();
    let slices: Vec<&[(f64, f64)]> = curves.iter().map(Vec::as_slice).collect();
    let mean: Vec<(f64, f64)> = crate::ensemble::mean_curve(&slices)
        .into_iter()
        .map(|(t, m, _)| (t, m))
        .filter(|p| p.1.is_finite())
        .collect();
    (!mean.is_empty()).then_some(mean)
}
