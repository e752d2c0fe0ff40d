//! Helpers shared by the scene crate's test suites.

use std::path::Path;

/// Parses and validates a scene text; the issues, one a line, if refused.
pub fn load(path: &Path, text: &str) -> Result<(), String> {
    let scene = cosim_scene::load::parse_toml(path, text).map_err(|e| e.to_string())?;
    let issues = cosim_scene::validate(&scene, path.parent().unwrap());
    if issues.is_empty() {
        Ok(())
    } else {
        Err(issues.iter().map(|i| format!("{i}\n")).collect())
    }
}
