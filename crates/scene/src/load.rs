//! Reading scene files, with errors that name the key path.

use std::path::{Path, PathBuf};

use crate::schema::Scene;
use crate::validate::{validate, Issue};

/// Why a scene could not be loaded. Each variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("cannot read scene file {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Syntax { path: PathBuf, message: String },
    #[error("{path}: {key}: {message}")]
    Schema {
        path: PathBuf,
        key: String,
        message: String,
    },
    #[error("{path}: {} problem(s):\n{}", issues.len(), issues.iter().map(|i| format!("  {i}")).collect::<Vec<_>>().join("\n"))]
    Invalid { path: PathBuf, issues: Vec<Issue> },
}

/// Loads and validates a scene TOML file.
pub fn load(path: &Path) -> Result<Scene, LoadError> {
    let text = std::fs::read_to_string(path).map_err(|source| LoadError::Read {
        path: path.to_owned(),
        source,
    })?;
    let scene = parse_toml(path, &text)?;
    check(path, scene)
}

/// Reads a scene file as a TOML table (for edits before deserialising).
pub fn read_table(path: &Path) -> Result<toml::Table, LoadError> {
    let text = std::fs::read_to_string(path).map_err(|source| LoadError::Read {
        path: path.to_owned(),
        source,
    })?;
    text.parse()
        .map_err(|e: toml::de::Error| LoadError::Syntax {
            path: path.to_owned(),
            message: e.to_string(),
        })
}

/// Parses scene TOML text without validating it. The text is read as a TOML
/// table first: deserialising from the table (unlike from the text) refuses
/// an array longer than its fixed-size field, e.g. a 4-element `gravity`.
pub fn parse_toml(path: &Path, text: &str) -> Result<Scene, LoadError> {
    let table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| LoadError::Syntax {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
    serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
        let key = e.path().to_string();
        let inner = e.into_inner();
        let message = explain_length(inner.message());
        if key.is_empty() || key == "." {
            LoadError::Syntax {
                path: path.to_owned(),
                message,
            }
        } else {
            LoadError::Schema {
                path: path.to_owned(),
                key,
                message,
            }
        }
    })
}

/// serde's words for an array longer than its fixed-size field, said plainly.
pub(crate) fn explain_length(message: &str) -> String {
    match message.strip_suffix(", expected fewer elements in array") {
        Some(got) => format!("{got}: too many elements for a fixed-size array"),
        None => message.to_string(),
    }
}

/// Loads the resolved JSON copy a server is handed; returns it with its raw bytes
/// (for the digest).
pub fn load_resolved_json(path: &Path) -> Result<(Scene, Vec<u8>), LoadError> {
    let bytes = std::fs::read(path).map_err(|source| LoadError::Read {
        path: path.to_owned(),
        source,
    })?;
    let mut de = serde_json::Deserializer::from_slice(&bytes);
    let scene: Scene =
        serde_path_to_error::deserialize(&mut de).map_err(|e| LoadError::Schema {
            path: path.to_owned(),
            key: e.path().to_string(),
            message: e.into_inner().to_string(),
        })?;
    let scene = check(path, scene)?;
    Ok((scene, bytes))
}

/// Sets the motion a `[wheel]` section prescribes, then validates.
pub(crate) fn check(path: &Path, scene: Scene) -> Result<Scene, LoadError> {
    let (scene, mut issues) = crate::wheel::resolve(scene);
    issues.extend(validate(&scene, path.parent().unwrap_or(Path::new("."))));
    if issues.is_empty() {
        Ok(scene)
    } else {
        Err(LoadError::Invalid {
            path: path.to_owned(),
            issues,
        })
    }
}
