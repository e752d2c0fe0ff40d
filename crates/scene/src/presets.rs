//! Presets: named sets of overrides kept in the scene file, so the settings
//! a speed–accuracy study recommends travel with the scene:
//!
//! ```toml
//! [presets.fast]
//! "dem.dt" = 4e-5
//! "coupling.interval" = 4e-4
//! ```
//!
//! `cosim run SCENE --preset fast` applies a preset's keys (each as one
//! [`crate::overrides`] edit, in alphabetical order of the keys, so a preset
//! should not set one thing twice) before any `--set`, so an explicit `--set`
//! wins. A preset's keys are checked like `--set` keys when
//! it is applied; `cosim validate` applies every preset of a scene.

use std::path::Path;

use toml::{Table, Value};

use crate::load::LoadError;

fn presets_table(path: &Path) -> Result<Table, LoadError> {
    let mut table = crate::load::read_table(path)?;
    match table.remove("presets") {
        None => Ok(Table::new()),
        Some(Value::Table(t)) => Ok(t),
        Some(other) => Err(LoadError::Schema {
            path: path.to_owned(),
            key: "presets".into(),
            message: format!("must be a table of named presets, got {}", other.type_str()),
        }),
    }
}

/// The names of a scene file's presets, in file order.
pub fn preset_names(path: &Path) -> Result<Vec<String>, LoadError> {
    Ok(presets_table(path)?.keys().cloned().collect())
}

/// The overrides (key path, value text) of preset `name` of a scene file.
pub fn preset_overrides(path: &Path, name: &str) -> Result<Vec<(String, String)>, LoadError> {
    let mut presets = presets_table(path)?;
    let names: Vec<String> = presets.keys().cloned().collect();
    match presets.remove(name) {
        Some(Value::Table(t)) => Ok(t.into_iter().map(|(k, v)| (k, v.to_string())).collect()),
        Some(other) => Err(LoadError::Schema {
            path: path.to_owned(),
            key: format!("presets.{name}"),
            message: format!(
                "must be a table of overrides (\"key.path\" = value), got {}",
                other.type_str()
            ),
        }),
        None => Err(LoadError::Schema {
            path: path.to_owned(),
            key: "--preset".into(),
            message: if names.is_empty() {
                format!("no preset {name:?}: the scene defines no presets")
            } else {
                format!(
                    "no preset {name:?}; the scene defines: {}",
                    names.join(", ")
                )
            },
        }),
    }
}

/// The overrides a command line asks for: those of `preset` (if any), then
/// the `--set` ones.
pub fn command_overrides(
    path: &Path,
    preset: Option<&str>,
    set: &[(String, String)],
) -> Result<Vec<(String, String)>, LoadError> {
    let mut out = match preset {
        Some(name) => preset_overrides(path, name)?,
        None => Vec::new(),
    };
    out.extend(set.iter().cloned());
    Ok(out)
}
