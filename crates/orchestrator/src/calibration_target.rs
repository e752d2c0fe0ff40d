//! The target of `cosim calibrate`: measured impact metrics with their
//! 1σ uncertainties, in a TOML or JSON file (`.json` is read as JSON, any
//! other name as TOML), one entry per metric under the name `summary.json`
//! gives it:
//!
//! ```toml
//! peak_deceleration_g = { value = 1195.0, sigma = 30.0 }
//! impact_duration_s = { value = 7.0e-3, sigma = 0.3e-3 }
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::metrics::IMPACT_METRICS;

/// One measured metric: its value and 1σ uncertainty, in the metric's unit.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TargetMetric {
    pub value: f64,
    pub sigma: f64,
}

/// The target: metric name → measurement, in name order.
pub type Target = BTreeMap<String, TargetMetric>;

/// Why a target file is refused. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum TargetError {
    #[error("--target {}: cannot read: {source}", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("--target {}: {message} (expected `metric = {{ value = V, sigma = S }}` entries)", path.display())]
    Parse { path: PathBuf, message: String },
    #[error("--target {}: no metrics", path.display())]
    Empty { path: PathBuf },
    #[error("--target {}: unknown metric {name:?}: a run's summary.json has {}", path.display(), known_metrics())]
    UnknownMetric { path: PathBuf, name: String },
    #[error("--target {}: {name}.value = {value} is not a finite number", path.display())]
    BadValue {
        path: PathBuf,
        name: String,
        value: f64,
    },
    #[error("--target {}: {name}.sigma = {sigma} must be a finite number above 0 (the measurement's 1σ uncertainty)", path.display())]
    BadSigma {
        path: PathBuf,
        name: String,
        sigma: f64,
    },
}

fn known_metrics() -> String {
    IMPACT_METRICS
        .iter()
        .map(|(m, _)| *m)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Reads and checks a target file.
pub fn read_target(path: &Path) -> Result<Target, TargetError> {
    let text = std::fs::read_to_string(path).map_err(|source| TargetError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let is_json = path.extension().is_some_and(|e| e == "json");
    parse_target(path, &text, is_json)
}

/// Parses and checks a target's text (`is_json`: JSON, else TOML); `path`
/// names it in errors.
pub fn parse_target(path: &Path, text: &str, is_json: bool) -> Result<Target, TargetError> {
    let parse = |message: String| TargetError::Parse {
        path: path.to_path_buf(),
        message,
    };
    let target: Target = if is_json {
        serde_json::from_str(text).map_err(|e| parse(e.to_string()))?
    } else {
        toml::from_str(text).map_err(|e| parse(e.to_string()))?
    };
    if target.is_empty() {
        return Err(TargetError::Empty {
            path: path.to_path_buf(),
        });
    }
    for (name, m) in &target {
        let name = name.clone();
        let path = path.to_path_buf();
        if !IMPACT_METRICS.iter().any(|(known, _)| *known == name) {
            return Err(TargetError::UnknownMetric { path, name });
        }
        if !m.value.is_finite() {
            return Err(TargetError::BadValue {
                path,
                name,
                value: m.value,
            });
        }
        if !(m.sigma.is_finite() && m.sigma > 0.0) {
            return Err(TargetError::BadSigma {
                path,
                name,
                sigma: m.sigma,
            });
        }
    }
    Ok(target)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toml_target(text: &str) -> Result<Target, TargetError> {
        parse_target(Path::new("t.toml"), text, false)
    }

    #[test]
    fn metrics_with_sigmas_are_read() {
        let t = toml_target(
            "peak_deceleration_g = { value = 1195.0, sigma = 30.0 }\nimpact_duration_s = { value = 7e-3, sigma = 3e-4 }\n",
        )
        .unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!(t["peak_deceleration_g"].sigma, 30.0);
        let j = parse_target(
            Path::new("t.json"),
            r#"{"rebound_velocity_m_s": {"value": 0.5, "sigma": 0.01}}"#,
            true,
        )
        .unwrap();
        assert_eq!(j["rebound_velocity_m_s"].value, 0.5);
    }

    #[test]
    fn bad_targets_are_named() {
        let e = toml_target("peak_g = { value = 1.0, sigma = 1.0 }").unwrap_err();
        assert!(e.to_string().contains("\"peak_g\""), "{e}");
        let e = toml_target("peak_deceleration_g = { value = 1.0, sigma = 0.0 }").unwrap_err();
        assert!(e.to_string().contains("peak_deceleration_g.sigma"), "{e}");
        let e = toml_target("peak_deceleration_g = { value = 1.0 }").unwrap_err();
        assert!(e.to_string().contains("sigma"), "{e}");
        assert!(matches!(toml_target(""), Err(TargetError::Empty { .. })));
    }
}
