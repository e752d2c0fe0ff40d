//! Scene overrides: `key.path[0].leaf=value` edits applied to the parsed TOML
//! before it is deserialised, so a sweep or study can vary one knob of a scene
//! file without copying it.
//!
//! A key path is dot-separated table keys, each optionally followed by array
//! indices (`interactions[1].friction`, `bodies[0].velocity[2]`). Every table
//! and array on the way must exist in the file; the last key may be new (an
//! optional field left at its default), and a misspelt one is then refused by
//! the schema with its key path. The value is parsed as a TOML value (number,
//! string, boolean, array, inline table); text that is not valid TOML is taken
//! as a bare string, so `dem.contact_model=linear` works unquoted.
//!
//! Friendly aliases name the paper's sensitivity knobs:
//!
//! | alias | meaning |
//! |---|---|
//! | `particles.radius` | `particles.size.radius` (a mono size distribution only); `bed.count` is scaled by (r_old/r_new)³ so the bed keeps its volume and depth |
//! | `restitution` | `restitution` of the particle–particle interaction (both materials = `particles.material`) |
//! | `friction` | static friction μs of that interaction |
//! | `rolling_friction` | rolling friction μr of that interaction |
//! | `surface_energy` | JKR surface energy γ [J/m²] of that interaction |
//!
//! The full path (`particles.size.radius`) sets the radius alone, keeping the
//! particle count.

use std::path::Path;

use toml::{Table, Value};

use crate::load::LoadError;
use crate::schema::Scene;

/// The aliases for the particle–particle interaction's properties.
pub const INTERACTION_ALIASES: [&str; 4] = [
    "restitution",
    "friction",
    "rolling_friction",
    "surface_energy",
];

/// Alias for the radius of a mono particle size distribution.
pub const RADIUS_ALIAS: &str = "particles.radius";

/// One segment of a key path: a table key followed by zero or more indices.
#[derive(Clone, Debug, PartialEq)]
struct Segment {
    key: String,
    indices: Vec<usize>,
}

/// Loads a scene file, applies `overrides` (key path, value text) in order,
/// then deserialises and validates it like [`crate::load()`].
pub fn load_with_overrides<K: AsRef<str>, V: AsRef<str>>(
    path: &Path,
    overrides: &[(K, V)],
) -> Result<Scene, LoadError> {
    if overrides.is_empty() {
        return crate::load::load(path);
    }
    let mut table = crate::load::read_table(path)?;
    for (key, value) in overrides {
        apply_override(&mut table, key.as_ref(), value.as_ref()).map_err(|message| {
            LoadError::Schema {
                path: path.to_owned(),
                key: key.as_ref().to_string(),
                message,
            }
        })?;
    }
    let scene: Scene = serde_path_to_error::deserialize(Value::Table(table)).map_err(|e| {
        let key = e.path().to_string();
        let message = crate::load::explain_length(e.into_inner().message());
        LoadError::Schema {
            path: path.to_owned(),
            key: if key.is_empty() { ".".into() } else { key },
            message: format!(
                "{message} (after overrides {})",
                overrides
                    .iter()
                    .map(|(k, v)| format!("{}={}", k.as_ref(), v.as_ref()))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        }
    })?;
    crate::load::check(path, scene)
}

/// Splits `key=value` at the first `=`.
pub fn split_assignment(text: &str) -> Result<(String, String), String> {
    match text.split_once('=') {
        Some((k, v)) if !k.trim().is_empty() => Ok((k.trim().to_string(), v.trim().to_string())),
        _ => Err(format!("expected KEY=VALUE, got {text:?}")),
    }
}

/// Parses override value text as a TOML value; text that is not TOML is a
/// bare string.
pub fn parse_value(text: &str) -> Value {
    let wrapped = format!("v = {text}");
    match wrapped.parse::<Table>() {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| Value::String(text.to_string())),
        Err(_) => Value::String(text.to_string()),
    }
}

/// Applies one override to a parsed scene table (aliases resolved first).
pub fn apply_override(table: &mut Table, key: &str, value_text: &str) -> Result<(), String> {
    let value = parse_value(value_text);
    let concrete = resolve_alias(table, key)?;
    if key == RADIUS_ALIAS {
        rescale_count(table, &value)?;
    }
    let segments = parse_key(&concrete)?;
    set_path(table, &segments, value).map_err(|e| {
        if concrete == key {
            e
        } else {
            format!("{e} (alias for {concrete})")
        }
    })
}

/// The concrete key path an alias stands for; other keys are returned as is.
fn resolve_alias(table: &Table, key: &str) -> Result<String, String> {
    if key == RADIUS_ALIAS {
        let size = table
            .get("particles")
            .and_then(|p| p.get("size"))
            .ok_or("alias for particles.size.radius, but the scene has no particles.size")?;
        let kind = size.get("kind").and_then(Value::as_str).unwrap_or("");
        if kind != "mono" {
            return Err(format!(
                "alias for particles.size.radius needs a mono size distribution, the scene's is {kind:?}"
            ));
        }
        return Ok("particles.size.radius".into());
    }
    if INTERACTION_ALIASES.contains(&key) {
        let material = table
            .get("particles")
            .and_then(|p| p.get("material"))
            .and_then(Value::as_str)
            .ok_or_else(|| {
                format!("alias for the particle–particle {key}, but the scene has no particles.material")
            })?;
        let list = table
            .get("interactions")
            .and_then(Value::as_array)
            .map(Vec::as_slice)
            .unwrap_or(&[]);
        let i = list
            .iter()
            .position(|it| {
                it.get("materials")
                    .and_then(Value::as_array)
                    .is_some_and(|m| m.len() == 2 && m.iter().all(|x| x.as_str() == Some(material)))
            })
            .ok_or_else(|| {
                format!(
                    "alias for the particle–particle {key}, but no interactions entry has materials = [{material:?}, {material:?}]"
                )
            })?;
        return Ok(format!("interactions[{i}].{key}"));
    }
    Ok(key.to_string())
}

/// Scales `bed.count` by (r_old/r_new)³ for the radius alias.
fn rescale_count(table: &mut Table, value: &Value) -> Result<(), String> {
    let new = value
        .as_float()
        .or_else(|| value.as_integer().map(|i| i as f64))
        .filter(|r| r.is_finite() && *r > 0.0)
        .ok_or_else(|| format!("must be a positive number of metres, got {value}"))?;
    let old = table
        .get("particles")
        .and_then(|p| p.get("size"))
        .and_then(|s| s.get("radius"))
        .and_then(|r| r.as_float().or_else(|| r.as_integer().map(|i| i as f64)));
    let Some(old) = old else { return Ok(()) };
    if let Some(count) = table
        .get_mut("bed")
        .and_then(|b| b.get_mut("count"))
        .filter(|c| c.is_integer())
    {
        let n = count.as_integer().unwrap_or(0) as f64;
        *count = Value::Integer((n * (old / new).powi(3)).round().max(1.0) as i64);
    }
    Ok(())
}

/// Parses `a.b[0].c` into segments.
fn parse_key(key: &str) -> Result<Vec<Segment>, String> {
    if key.trim().is_empty() {
        return Err("empty key".into());
    }
    key.split('.')
        .map(|part| {
            let (name, mut rest) = match part.find('[') {
                Some(i) => (&part[..i], &part[i..]),
                None => (part, ""),
            };
            if name.is_empty() {
                return Err(format!("empty key segment in {key:?}"));
            }
            let mut indices = Vec::new();
            while !rest.is_empty() {
                let close = rest
                    .find(']')
                    .filter(|_| rest.starts_with('['))
                    .ok_or_else(|| format!("malformed index in {part:?}"))?;
                let i = rest[1..close].trim().parse::<usize>().map_err(|_| {
                    format!(
                        "index {:?} in {part:?} is not a whole number",
                        &rest[1..close]
                    )
                })?;
                indices.push(i);
                rest = &rest[close + 1..];
            }
            Ok(Segment {
                key: name.to_string(),
                indices,
            })
        })
        .collect()
}

/// Describes the keys a table holds, for error messages.
fn known_keys(t: &Table) -> String {
    let keys: Vec<&str> = t.keys().map(String::as_str).collect();
    if keys.is_empty() {
        "it is empty".into()
    } else {
        format!("it has {}", keys.join(", "))
    }
}

fn set_path(table: &mut Table, segments: &[Segment], value: Value) -> Result<(), String> {
    let mut here = String::new();
    let mut current = table;
    for (n, seg) in segments.iter().enumerate() {
        let last = n + 1 == segments.len();
        let path_so_far = if here.is_empty() {
            seg.key.clone()
        } else {
            format!("{here}.{}", seg.key)
        };
        if last && seg.indices.is_empty() {
            current.insert(seg.key.clone(), value);
            return Ok(());
        }
        let where_ = if here.is_empty() {
            "the scene".to_string()
        } else {
            format!("`{here}`")
        };
        let hint = known_keys(current);
        let mut slot = current
            .get_mut(&seg.key)
            .ok_or_else(|| format!("no such key: {where_} has no `{}` ({hint})", seg.key))?;
        let mut label = path_so_far.clone();
        for (j, &i) in seg.indices.iter().enumerate() {
            let arr = slot
                .as_array_mut()
                .ok_or_else(|| format!("`{label}` is not an array"))?;
            let len = arr.len();
            slot = arr
                .get_mut(i)
                .ok_or_else(|| format!("`{label}` has {len} entries, no index {i}"))?;
            label = format!("{label}[{i}]");
            if last && j + 1 == seg.indices.len() {
                *slot = value;
                return Ok(());
            }
        }
        current = slot
            .as_table_mut()
            .ok_or_else(|| format!("`{label}` is not a table"))?;
        here = label;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn repo_config(name: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../configs")
            .join(name)
    }

    fn small(overrides: &[(&str, &str)]) -> Result<Scene, LoadError> {
        load_with_overrides(&repo_config("sphere_drop_small.toml"), overrides)
    }

    #[test]
    fn values_parse_as_toml_or_bare_strings() {
        assert_eq!(parse_value("0.3"), Value::Float(0.3));
        assert_eq!(parse_value("3"), Value::Integer(3));
        assert_eq!(parse_value("true"), Value::Boolean(true));
        assert_eq!(parse_value("\"x y\""), Value::String("x y".into()));
        assert_eq!(parse_value("linear"), Value::String("linear".into()));
        let t = parse_value("{ kn = 1e5, kt = 8e4 }");
        assert_eq!(t.get("kt").and_then(Value::as_float), Some(8e4));
    }

    #[test]
    fn key_paths_with_indices_parse() {
        let s = parse_key("bodies[0].velocity[2]").unwrap();
        assert_eq!(s[0].key, "bodies");
        assert_eq!(s[0].indices, vec![0]);
        assert_eq!(s[1].indices, vec![2]);
        assert!(parse_key("a..b").is_err());
        assert!(parse_key("a[x]").is_err());
        assert!(parse_key("a[1").is_err());
    }

    #[test]
    fn plain_paths_set_nested_values() {
        let s = small(&[
            ("coupling.interval", "2e-4"),
            ("bodies[0].velocity[2]", "-3"),
            ("coupling.scheme", "parallel"),
            ("dem.contact_model", "linear"),
            ("dem.linear", "{ kn = 1e5, kt = 8e4 }"),
        ])
        .unwrap();
        assert_eq!(s.coupling.interval, 2e-4);
        assert_eq!(s.bodies[0].velocity[2], -3.0);
        assert_eq!(s.coupling.scheme, crate::Scheme::Parallel);
        assert_eq!(s.dem.unwrap().linear.unwrap().kt, 8e4);
    }

    #[test]
    fn aliases_reach_the_particle_particle_interaction() {
        let base = small(&[]).unwrap();
        let s = small(&[
            ("restitution", "0.9"),
            ("friction", "0.4"),
            ("rolling_friction", "0.1"),
            ("surface_energy", "0.8"),
        ])
        .unwrap();
        let pp = s.interaction("soil", "soil").unwrap();
        assert_eq!(
            (
                pp.restitution,
                pp.friction,
                pp.rolling_friction,
                pp.surface_energy
            ),
            (0.9, 0.4, 0.1, 0.8)
        );
        assert_eq!(
            s.interaction("soil", "steel"),
            base.interaction("soil", "steel")
        );
    }

    #[test]
    fn radius_alias_keeps_the_bed_volume() {
        let s = small(&[("particles.radius", "0.01")]).unwrap();
        assert_eq!(
            s.particles.unwrap().size,
            crate::SizeDistribution::Mono { radius: 0.01 }
        );
        assert_eq!(s.bed.unwrap().count, 75);
        let plain = small(&[("particles.size.radius", "0.004")]).unwrap();
        assert_eq!(plain.bed.unwrap().count, 600);
    }

    #[test]
    fn a_missing_path_is_refused_naming_the_key() {
        let e = small(&[("particle.radius", "0.01")])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("particle.radius") && e.contains("no such key"),
            "{e}"
        );
        let e = small(&[("interactions[7].friction", "0.1")])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("interactions[7].friction") && e.contains("no index 7"),
            "{e}"
        );
        let e = small(&[("coupling.interval.x", "1")])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("coupling.interval.x") && e.contains("not a table"),
            "{e}"
        );
    }

    #[test]
    fn a_misspelt_leaf_or_bad_value_is_refused_by_the_schema() {
        let e = small(&[("coupling.intervall", "1e-4")])
            .unwrap_err()
            .to_string();
        assert!(e.contains("intervall"), "{e}");
        let e = small(&[("restitution", "1.5")]).unwrap_err().to_string();
        assert!(e.contains("restitution"), "{e}");
        let e = small(&[("coupling.interval", "fast")])
            .unwrap_err()
            .to_string();
        assert!(e.contains("coupling.interval"), "{e}");
    }

    #[test]
    fn assignments_split_at_the_first_equals_sign() {
        assert_eq!(
            split_assignment("dem.linear={kn=1,kt=2}").unwrap(),
            ("dem.linear".into(), "{kn=1,kt=2}".into())
        );
        assert!(split_assignment("novalue").is_err());
        assert!(split_assignment("=3").is_err());
    }
}
