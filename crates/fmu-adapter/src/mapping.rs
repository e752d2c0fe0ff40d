//! Which FMU variable carries which quantity of which scene body: the
//! default naming `<body>.<quantity>`, the optional mapping file, and the
//! check of each variable's existence, type and causality.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use cosim_scene::Scene;
use nalgebra::{UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::model_description::{Causality, ModelDescription};

/// Inputs per body, in this order: force \[N\] and torque about the
/// reference point [N·m].
pub const INPUTS: [&str; 6] = ["fx", "fy", "fz", "tx", "ty", "tz"];
/// Outputs per body, in this order: reference point \[m\], quaternion
/// (w, x, y, z) body → world, reference-point velocity [m/s], angular
/// velocity [rad/s].
pub const OUTPUTS: [&str; 13] = [
    "x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz",
];
/// Parameters per body that the adapter sets from the scene when the FMU
/// has them: mass \[kg\], inertia about the CoM in body axes [kg·m²], CoM
/// relative to the reference point in body axes \[m\], and the initial state
/// (as the outputs, with a `0` appended).
pub const BODY_PARAMETERS: [&str; 23] = [
    "mass", "ixx", "iyy", "izz", "ixy", "ixz", "iyz", "com_x", "com_y", "com_z", "x0", "y0", "z0",
    "qw0", "qx0", "qy0", "qz0", "vx0", "vy0", "vz0", "wx0", "wy0", "wz0",
];
/// Global parameters set from the scene when the FMU has them: gravity
/// [m/s²], world axes.
pub const GLOBAL_PARAMETERS: [&str; 3] = ["gravity_x", "gravity_y", "gravity_z"];

/// Axes a vector quantity of the FMU is expressed in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Axes {
    /// World axes (the protocol's).
    #[default]
    World,
    /// The body's own axes (rotated by the body's orientation).
    Body,
}

/// The mapping file (TOML), all keys optional.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MappingFile {
    /// Axes of the FMU's angular velocity outputs (and the `w*0`
    /// parameters).
    #[serde(default)]
    pub angular_velocity_axes: Axes,
    /// Axes of the FMU's torque inputs.
    #[serde(default)]
    pub torque_axes: Axes,
    /// Per scene body: the variable-name prefix and single variables.
    #[serde(default)]
    pub bodies: BTreeMap<String, BodyMapping>,
    /// FMU parameters to set before initialisation, by FMU name.
    #[serde(default)]
    pub parameters: BTreeMap<String, f64>,
}

/// How one scene body's variables are named.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyMapping {
    /// Prepended to each quantity's name (default: `"<scene body name>."`).
    pub prefix: Option<String>,
    /// Quantity (as in [`INPUTS`], [`OUTPUTS`], [`BODY_PARAMETERS`]) → the
    /// FMU variable's full name.
    #[serde(default)]
    pub variables: BTreeMap<String, String>,
}

/// Why the FMU's variables cannot carry the scene's bodies.
#[derive(Debug, thiserror::Error)]
pub enum MappingError {
    #[error("mapping file {path}: cannot read it: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("mapping file {path}: {source}")]
    Parse {
        path: PathBuf,
        source: toml::de::Error,
    },
    #[error("mapping file: bodies.{body} is not a body of the scene (its bodies: {known})")]
    UnknownBody { body: String, known: String },
    #[error(
        "mapping file: bodies.{body}.variables.{quantity} is not a quantity (they are: {known})"
    )]
    UnknownQuantity {
        body: String,
        quantity: String,
        known: String,
    },
    #[error("the FMU has no variable {variable:?} ({role}{by})")]
    Missing {
        variable: String,
        role: String,
        by: &'static str,
    },
    #[error("FMU variable {variable:?} ({role}) has causality {found}; it must be {expected}")]
    Causality {
        variable: String,
        role: String,
        found: &'static str,
        expected: &'static str,
    },
    #[error("FMU variable {variable:?} ({role}) is not a Real")]
    NotReal { variable: String, role: String },
    #[error("--param {text:?}: expected NAME=VALUE with a finite number")]
    BadParam { text: String },
}

/// Reads a mapping file.
pub fn read_mapping(path: &Path) -> Result<MappingFile, MappingError> {
    let text = std::fs::read_to_string(path).map_err(|source| MappingError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    toml::from_str(&text).map_err(|source| MappingError::Parse {
        path: path.to_path_buf(),
        source,
    })
}

/// Parses a `--param NAME=VALUE`.
pub fn parse_param(text: &str) -> Result<(String, f64), MappingError> {
    let bad = || MappingError::BadParam {
        text: text.to_string(),
    };
    let (name, value) = text.split_once('=').ok_or_else(bad)?;
    let value: f64 = value.trim().parse().map_err(|_| bad())?;
    if name.trim().is_empty() || !value.is_finite() {
        return Err(bad());
    }
    Ok((name.trim().to_string(), value))
}

/// The variables of the run, checked against the model description.
#[derive(Debug)]
pub struct Resolved {
    /// [`INPUTS`] of every scene body, scene order.
    pub inputs: Vec<u32>,
    /// [`OUTPUTS`] of every scene body, scene order.
    pub outputs: Vec<u32>,
    /// The FMU names of `outputs`, for messages.
    pub output_names: Vec<String>,
    /// Value reference and value of each parameter to set.
    pub parameters: Vec<(u32, f64)>,
    /// Scene quantities the FMU has no parameter for (it keeps its own).
    pub not_passed: Vec<String>,
    pub angular_velocity_axes: Axes,
    pub torque_axes: Axes,
}

/// How a variable name was arrived at, for the message of a missing one.
const BY_DEFAULT: &str = "; default naming <body>.<quantity>, or name it in a mapping file, --map";
const BY_MAPPING: &str = "; named in the mapping file";
const BY_PARAM: &str = "; named by --param or the mapping file's [parameters]";

struct Lookup<'a> {
    description: &'a ModelDescription,
}

impl Lookup<'_> {
    /// The value reference of `name`, which must be a Real of `causality`;
    /// `Ok(None)` when it is absent and `optional`.
    fn find(
        &self,
        name: &str,
        role: &str,
        causality: Causality,
        by: &'static str,
        optional: bool,
    ) -> Result<Option<u32>, MappingError> {
        let Some(v) = self.description.variables.get(name) else {
            if optional {
                return Ok(None);
            }
            return Err(MappingError::Missing {
                variable: name.to_string(),
                role: role.to_string(),
                by,
            });
        };
        if v.causality != causality {
            return Err(MappingError::Causality {
                variable: name.to_string(),
                role: role.to_string(),
                found: v.causality.as_str(),
                expected: causality.as_str(),
            });
        }
        if !v.is_real {
            return Err(MappingError::NotReal {
                variable: name.to_string(),
                role: role.to_string(),
            });
        }
        Ok(Some(v.value_reference))
    }
}

/// The scene's value of a body parameter ([`BODY_PARAMETERS`] order), the
/// angular velocity in `w_axes`.
fn body_parameter_values(body: &cosim_scene::Body, w_axes: Axes) -> [f64; 23] {
    let [qw, qx, qy, qz] = body.orientation;
    let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qw, qx, qy, qz));
    let w = Vector3::from(body.angular_velocity);
    let w = match w_axes {
        Axes::World => w,
        Axes::Body => q.inverse_transform_vector(&w),
    };
    let (i, p, c, x, v) = (
        body.inertia,
        body.inertia_products,
        body.com_offset,
        body.position,
        body.velocity,
    );
    [
        body.mass, i[0], i[1], i[2], p[0], p[1], p[2], c[0], c[1], c[2], x[0], x[1], x[2], q.w,
        q.i, q.j, q.k, v[0], v[1], v[2], w[0], w[1], w[2],
    ]
}

/// Ties the scene's bodies to the FMU's variables.
pub fn resolve(
    description: &ModelDescription,
    scene: &Scene,
    mapping: &MappingFile,
    params: &[(String, f64)],
) -> Result<Resolved, MappingError> {
    let names: Vec<&str> = scene.bodies.iter().map(|b| b.name.as_str()).collect();
    for (body, m) in &mapping.bodies {
        if !names.contains(&body.as_str()) {
            return Err(MappingError::UnknownBody {
                body: body.clone(),
                known: names.join(", "),
            });
        }
        for quantity in m.variables.keys() {
            let known = INPUTS
                .iter()
                .chain(&OUTPUTS)
                .chain(&BODY_PARAMETERS)
                .any(|q| q == quantity);
            if !known {
                return Err(MappingError::UnknownQuantity {
                    body: body.clone(),
                    quantity: quantity.clone(),
                    known: [&INPUTS[..], &OUTPUTS[..], &BODY_PARAMETERS[..]]
                        .concat()
                        .join(", "),
                });
            }
        }
    }
    let lookup = Lookup { description };
    let mut resolved = Resolved {
        inputs: Vec::new(),
        outputs: Vec::new(),
        output_names: Vec::new(),
        parameters: Vec::new(),
        not_passed: Vec::new(),
        angular_velocity_axes: mapping.angular_velocity_axes,
        torque_axes: mapping.torque_axes,
    };
    for body in &scene.bodies {
        let m = mapping.bodies.get(&body.name);
        let prefix = m
            .and_then(|m| m.prefix.clone())
            .unwrap_or_else(|| format!("{}.", body.name));
        let name_of = |quantity: &str| match m.and_then(|m| m.variables.get(quantity)) {
            Some(name) => (name.clone(), BY_MAPPING),
            None => (format!("{prefix}{quantity}"), BY_DEFAULT),
        };
        let role = |quantity: &str| format!("{quantity} of scene body {:?}", body.name);
        for q in INPUTS {
            let (name, by) = name_of(q);
            let vr = lookup.find(&name, &role(q), Causality::Input, by, false)?;
            resolved.inputs.extend(vr);
        }
        for q in OUTPUTS {
            let (name, by) = name_of(q);
            let vr = lookup.find(&name, &role(q), Causality::Output, by, false)?;
            resolved.outputs.extend(vr);
            resolved.output_names.push(name);
        }
        let values = body_parameter_values(body, mapping.angular_velocity_axes);
        for (q, value) in BODY_PARAMETERS.iter().zip(values) {
            let (name, by) = name_of(q);
            let optional = by == BY_DEFAULT;
            match lookup.find(&name, &role(q), Causality::Parameter, by, optional)? {
                Some(vr) => resolved.parameters.push((vr, value)),
                None => resolved.not_passed.push(name),
            }
        }
    }
    for (q, value) in GLOBAL_PARAMETERS.iter().zip(scene.gravity) {
        match lookup.find(q, "gravity", Causality::Parameter, BY_DEFAULT, true)? {
            Some(vr) => resolved.parameters.push((vr, value)),
            None => resolved.not_passed.push(q.to_string()),
        }
    }
    // Explicit parameters last: they override the scene's values.
    for (name, value) in mapping
        .parameters
        .iter()
        .map(|(n, v)| (n, *v))
        .chain(params.iter().map(|(n, v)| (n, *v)))
    {
        let vr = lookup
            .find(name, "a parameter", Causality::Parameter, BY_PARAM, false)?
            .expect("required");
        resolved.parameters.push((vr, value));
    }
    Ok(resolved)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model_description::Variable;
    use std::collections::HashMap;

    /// A model description with the default variables of body `fmu_body`.
    fn description(fmu_body: &str) -> ModelDescription {
        let mut variables = HashMap::new();
        let mut add = |name: String, causality| {
            let value_reference = variables.len() as u32;
            variables.insert(
                name,
                Variable {
                    value_reference,
                    causality,
                    is_real: true,
                },
            );
        };
        for q in INPUTS {
            add(format!("{fmu_body}.{q}"), Causality::Input);
        }
        for q in OUTPUTS {
            add(format!("{fmu_body}.{q}"), Causality::Output);
        }
        add(format!("{fmu_body}.mass"), Causality::Parameter);
        add("gravity_z".to_string(), Causality::Parameter);
        add("k".to_string(), Causality::Parameter);
        ModelDescription {
            fmi_version: "2.0".into(),
            version: crate::model_description::FmiVersion::V2,
            model_name: "m".into(),
            guid: "{g}".into(),
            generation_tool: None,
            model_identifier: "m".into(),
            can_serialize_state: false,
            variables,
        }
    }

    fn scene() -> Scene {
        let text = r#"
            name = "s"
            duration = 0.1
            gravity = [0.0, 0.0, -9.81]
            [coupling]
            interval = 1e-3
            [[bodies]]
            name = "sphere"
            mass = 2.0
            inertia = [1.0, 1.0, 1.0]
            position = [0.0, 0.0, 1.0]
            "#;
        cosim_scene::load::parse_toml(Path::new("s.toml"), text).expect("scene")
    }

    fn vr(md: &ModelDescription, name: &str) -> u32 {
        md.variables[name].value_reference
    }

    #[test]
    fn default_names_resolve_in_order_and_pass_what_the_fmu_has() {
        let md = description("sphere");
        let r = resolve(&md, &scene(), &MappingFile::default(), &[]).unwrap();
        assert_eq!(r.inputs, (0..6).collect::<Vec<u32>>());
        assert_eq!(r.outputs, (6..19).collect::<Vec<u32>>());
        assert_eq!(r.output_names[3], "sphere.qw");
        assert!(r.parameters.contains(&(vr(&md, "sphere.mass"), 2.0)));
        assert!(r.parameters.contains(&(vr(&md, "gravity_z"), -9.81)));
        assert!(r.not_passed.contains(&"sphere.ixx".to_string()));
        assert!(r.not_passed.contains(&"gravity_x".to_string()));
    }

    #[test]
    fn a_missing_variable_is_named_with_how_it_was_named() {
        let md = description("ball");
        let e = resolve(&md, &scene(), &MappingFile::default(), &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("the FMU has no variable \"sphere.fx\" (fx of scene body \"sphere\"; default naming"),
            "{e}"
        );
        let mapping: MappingFile = toml::from_str(
            "[bodies.sphere]\nprefix = \"ball.\"\nvariables = { vz = \"ball.v[3]\" }\n",
        )
        .unwrap();
        let e = resolve(&md, &scene(), &mapping, &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("no variable \"ball.v[3]\" (vz of scene body \"sphere\"; named in the mapping file)"),
            "{e}"
        );
    }

    #[test]
    fn a_prefix_and_single_names_map_another_fmu() {
        let md = description("ball");
        let mapping: MappingFile = toml::from_str(
            "torque_axes = \"body\"\n[bodies.sphere]\nprefix = \"ball.\"\nvariables = { mass = \"k\" }\n[parameters]\ngravity_z = -1.0\n",
        )
        .unwrap();
        let r = resolve(&md, &scene(), &mapping, &[("k".into(), 5.0)]).unwrap();
        assert_eq!(r.inputs[0], vr(&md, "ball.fx"));
        assert_eq!(r.torque_axes, Axes::Body);
        assert_eq!(r.angular_velocity_axes, Axes::World);
        // The scene's mass through the mapped name, then the explicit values,
        // which come last and so win.
        let k = vr(&md, "k");
        let g = vr(&md, "gravity_z");
        let set: Vec<_> = r
            .parameters
            .iter()
            .filter(|(v, _)| *v == k || *v == g)
            .collect();
        assert_eq!(set, [&(k, 2.0), &(g, -9.81), &(g, -1.0), &(k, 5.0)]);
    }

    #[test]
    fn wrong_causality_unknown_bodies_and_quantities_are_refused() {
        let md = description("sphere");
        let swap: MappingFile =
            toml::from_str("[bodies.sphere]\nvariables = { fz = \"sphere.z\" }\n").unwrap();
        let e = resolve(&md, &scene(), &swap, &[]).unwrap_err().to_string();
        assert_eq!(
            e,
            "FMU variable \"sphere.z\" (fz of scene body \"sphere\") has causality output; it must be input"
        );
        let body: MappingFile = toml::from_str("[bodies.ball]\n").unwrap();
        let e = resolve(&md, &scene(), &body, &[]).unwrap_err().to_string();
        assert!(
            e.contains("bodies.ball is not a body of the scene (its bodies: sphere)"),
            "{e}"
        );
        let quantity: MappingFile =
            toml::from_str("[bodies.sphere]\nvariables = { f = \"x\" }\n").unwrap();
        let e = resolve(&md, &scene(), &quantity, &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bodies.sphere.variables.f is not a quantity"),
            "{e}"
        );
        let e = resolve(
            &md,
            &scene(),
            &MappingFile::default(),
            &[("sphere.fx".into(), 1.0)],
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("has causality input; it must be parameter"),
            "{e}"
        );
    }

    #[test]
    fn params_need_a_name_and_a_finite_number() {
        assert_eq!(parse_param("k = 2.5").unwrap(), ("k".to_string(), 2.5));
        for bad in ["k", "=1", "k=x", "k=inf"] {
            assert!(parse_param(bad).is_err(), "{bad}");
        }
        let e = toml::from_str::<MappingFile>("torque_frame = \"body\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown field"), "{e}");
    }
}
