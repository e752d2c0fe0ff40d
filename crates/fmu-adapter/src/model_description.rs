//! What the adapter reads from an FMU's `modelDescription.xml` (FMI 2.0,
//! section 2.2; FMI 3.0, section 2.4): identity, the co-simulation
//! capabilities and the Real (FMI 3.0: Float64) scalar variables.

use std::collections::HashMap;

/// `causality` of a scalar variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    CalculatedParameter,
    Input,
    Output,
    Local,
    Independent,
}

impl Causality {
    fn parse(text: &str) -> Option<Self> {
        Some(match text {
            "parameter" => Self::Parameter,
            "calculatedParameter" => Self::CalculatedParameter,
            "input" => Self::Input,
            "output" => Self::Output,
            "local" => Self::Local,
            "independent" => Self::Independent,
            _ => return None,
        })
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Parameter => "parameter",
            Self::CalculatedParameter => "calculatedParameter",
            Self::Input => "input",
            Self::Output => "output",
            Self::Local => "local",
            Self::Independent => "independent",
        }
    }
}

/// The FMI version an FMU implements.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FmiVersion {
    V2,
    V3,
}

/// One scalar variable.
#[derive(Clone, Debug, PartialEq)]
pub struct Variable {
    pub value_reference: u32,
    pub causality: Causality,
    /// Whether its type element is `<Real>` (FMI 3.0: a scalar `<Float64>`),
    /// the only type the adapter sets or reads.
    pub is_real: bool,
}

/// The parts of a model description the adapter uses.
#[derive(Clone, Debug)]
pub struct ModelDescription {
    pub fmi_version: String,
    pub version: FmiVersion,
    pub model_name: String,
    /// The GUID (FMI 2.0) or instantiation token (FMI 3.0).
    pub guid: String,
    pub generation_tool: Option<String>,
    /// `CoSimulation/@modelIdentifier`: the shared library's file name.
    pub model_identifier: String,
    /// `canGetAndSetFMUstate` and `canSerializeFMUstate` both true (FMI 3.0:
    /// `canGetAndSetFMUState`, `canSerializeFMUState`).
    pub can_serialize_state: bool,
    pub variables: HashMap<String, Variable>,
}

/// Why a model description is refused.
#[derive(Debug, thiserror::Error)]
pub enum DescriptionError {
    #[error("not well-formed XML: {0}")]
    Xml(#[from] roxmltree::Error),
    #[error("the root element is <{0}>, not <fmiModelDescription>")]
    Root(String),
    #[error("<{element}> lacks the attribute {attribute}")]
    Missing {
        element: &'static str,
        attribute: &'static str,
    },
    #[error("FMI version {0} is not supported: only FMI 2.0 and 3.0 co-simulation FMUs are")]
    Version(String),
    #[error(
        "no <CoSimulation> element: a model-exchange-only FMU cannot be stepped by the adapter"
    )]
    NoCoSimulation,
    #[error("variable {name:?}: {reason}")]
    Variable { name: String, reason: String },
}

fn attribute<'a>(
    node: roxmltree::Node<'a, '_>,
    element: &'static str,
    name: &'static str,
) -> Result<&'a str, DescriptionError> {
    node.attribute(name).ok_or(DescriptionError::Missing {
        element,
        attribute: name,
    })
}

fn flag(node: roxmltree::Node<'_, '_>, name: &str) -> bool {
    node.attribute(name) == Some("true")
}

impl ModelDescription {
    pub fn parse(xml: &str) -> Result<Self, DescriptionError> {
        let doc = roxmltree::Document::parse(xml)?;
        let root = doc.root_element();
        if root.tag_name().name() != "fmiModelDescription" {
            return Err(DescriptionError::Root(root.tag_name().name().to_string()));
        }
        let fmi_version = attribute(root, "fmiModelDescription", "fmiVersion")?.to_string();
        let version = match fmi_version.as_str() {
            "2.0" => FmiVersion::V2,
            v if v == "3.0" || v.starts_with("3.0.") => FmiVersion::V3,
            _ => return Err(DescriptionError::Version(fmi_version)),
        };
        if version == FmiVersion::V3 {
            return Self::parse3(root, fmi_version);
        }
        let cs = root
            .children()
            .find(|n| n.has_tag_name("CoSimulation"))
            .ok_or(DescriptionError::NoCoSimulation)?;
        let mut variables = HashMap::new();
        let scalars = root
            .children()
            .filter(|n| n.has_tag_name("ModelVariables"))
            .flat_map(|n| n.children())
            .filter(|n| n.has_tag_name("ScalarVariable"));
        for v in scalars {
            let name = attribute(v, "ScalarVariable", "name")?.to_string();
            let bad = |reason: String| DescriptionError::Variable {
                name: name.clone(),
                reason,
            };
            let vr = attribute(v, "ScalarVariable", "valueReference")?;
            let value_reference = vr
                .parse::<u32>()
                .map_err(|_| bad(format!("valueReference {vr:?} is not an unsigned integer")))?;
            // FMI 2.0 default causality: local.
            let causality_text = v.attribute("causality").unwrap_or("local");
            let causality = Causality::parse(causality_text)
                .ok_or_else(|| bad(format!("unknown causality {causality_text:?}")))?;
            let is_real = v.children().any(|c| c.has_tag_name("Real"));
            let variable = Variable {
                value_reference,
                causality,
                is_real,
            };
            if variables.insert(name.clone(), variable).is_some() {
                return Err(bad("declared twice".to_string()));
            }
        }
        Ok(Self {
            fmi_version,
            version,
            model_name: attribute(root, "fmiModelDescription", "modelName")?.to_string(),
            guid: attribute(root, "fmiModelDescription", "guid")?.to_string(),
            generation_tool: root.attribute("generationTool").map(str::to_string),
            model_identifier: attribute(cs, "CoSimulation", "modelIdentifier")?.to_string(),
            can_serialize_state: flag(cs, "canGetAndSetFMUstate")
                && flag(cs, "canSerializeFMUstate"),
            variables,
        })
    }
}

impl ModelDescription {
    /// The rest of an FMI 3.0 description: typed variable elements
    /// (`<Float64>`, `<Int32>`, ...; an array has `<Dimension>` children),
    /// the instantiation token, and the capabilities spelled `FMUState`.
    fn parse3(
        root: roxmltree::Node<'_, '_>,
        fmi_version: String,
    ) -> Result<Self, DescriptionError> {
        let cs = root
            .children()
            .find(|n| n.has_tag_name("CoSimulation"))
            .ok_or(DescriptionError::NoCoSimulation)?;
        let mut variables = HashMap::new();
        let elements = root
            .children()
            .filter(|n| n.has_tag_name("ModelVariables"))
            .flat_map(|n| n.children())
            .filter(|n| n.is_element());
        for v in elements {
            let element = "a variable of <ModelVariables>";
            let name = attribute(v, element, "name")?.to_string();
            let bad = |reason: String| DescriptionError::Variable {
                name: name.clone(),
                reason,
            };
            let vr = attribute(v, element, "valueReference")?;
            let value_reference = vr
                .parse::<u32>()
                .map_err(|_| bad(format!("valueReference {vr:?} is not an unsigned integer")))?;
            // FMI 3.0 default causality: local.
            let causality_text = v.attribute("causality").unwrap_or("local");
            let causality = Causality::parse(causality_text)
                .ok_or_else(|| bad(format!("unknown causality {causality_text:?}")))?;
            let is_real =
                v.has_tag_name("Float64") && !v.children().any(|c| c.has_tag_name("Dimension"));
            let variable = Variable {
                value_reference,
                causality,
                is_real,
            };
            if variables.insert(name.clone(), variable).is_some() {
                return Err(bad("declared twice".to_string()));
            }
        }
        Ok(Self {
            fmi_version,
            version: FmiVersion::V3,
            model_name: attribute(root, "fmiModelDescription", "modelName")?.to_string(),
            guid: attribute(root, "fmiModelDescription", "instantiationToken")?.to_string(),
            generation_tool: root.attribute("generationTool").map(str::to_string),
            model_identifier: attribute(cs, "CoSimulation", "modelIdentifier")?.to_string(),
            can_serialize_state: flag(cs, "canGetAndSetFMUState")
                && flag(cs, "canSerializeFMUState"),
            variables,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn description(version: &str, body: &str) -> String {
        format!(
            r#"<?xml version="1.0"?>
<fmiModelDescription fmiVersion="{version}" modelName="m" guid="{{g}}">
  {body}
  <ModelVariables>
    <ScalarVariable name="a.fx" valueReference="3" causality="input"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="a.x" valueReference="7" causality="output"><Real/></ScalarVariable>
    <ScalarVariable name="n" valueReference="9"><Integer/></ScalarVariable>
  </ModelVariables>
</fmiModelDescription>"#
        )
    }

    #[test]
    fn reads_identity_capabilities_and_variables() {
        let xml = description(
            "2.0",
            r#"<CoSimulation modelIdentifier="lib" canGetAndSetFMUstate="true" canSerializeFMUstate="true"/>"#,
        );
        let md = ModelDescription::parse(&xml).unwrap();
        assert_eq!(md.model_identifier, "lib");
        assert_eq!(md.guid, "{g}");
        assert!(md.can_serialize_state);
        assert_eq!(
            md.variables["a.fx"],
            Variable {
                value_reference: 3,
                causality: Causality::Input,
                is_real: true
            }
        );
        assert_eq!(md.variables["n"].causality, Causality::Local);
        assert!(!md.variables["n"].is_real);
    }

    #[test]
    fn state_saving_needs_both_flags() {
        let xml = description(
            "2.0",
            r#"<CoSimulation modelIdentifier="lib" canGetAndSetFMUstate="true"/>"#,
        );
        assert!(!ModelDescription::parse(&xml).unwrap().can_serialize_state);
    }

    #[test]
    fn reads_an_fmi3_description() {
        let xml = r#"<?xml version="1.0"?>
<fmiModelDescription fmiVersion="3.0" modelName="m" instantiationToken="{t}">
  <CoSimulation modelIdentifier="lib" canGetAndSetFMUState="true" canSerializeFMUState="true"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent"/>
    <Float64 name="a.fx" valueReference="3" causality="input" start="0"/>
    <Float32 name="a.x" valueReference="7" causality="output"/>
    <Float64 name="a.v" valueReference="8" causality="output"><Dimension start="3"/></Float64>
  </ModelVariables>
</fmiModelDescription>"#;
        let md = ModelDescription::parse(xml).unwrap();
        assert_eq!(md.version, FmiVersion::V3);
        assert_eq!(md.guid, "{t}");
        assert!(md.can_serialize_state);
        assert_eq!(
            md.variables["a.fx"],
            Variable {
                value_reference: 3,
                causality: Causality::Input,
                is_real: true
            }
        );
        assert_eq!(md.variables["time"].causality, Causality::Independent);
        // Float32 and arrays are not the Float64 scalars the adapter sets.
        assert!(!md.variables["a.x"].is_real);
        assert!(!md.variables["a.v"].is_real);
        // The FMI 2.0 spelling of the capability is not FMI 3.0's.
        let old = xml.replace("canGetAndSetFMUState", "canGetAndSetFMUstate");
        assert!(!ModelDescription::parse(&old).unwrap().can_serialize_state);
    }

    #[test]
    fn refuses_other_versions_and_model_exchange_naming_why() {
        let fmi1 = description("1.0", r#"<CoSimulation modelIdentifier="lib"/>"#);
        let e = ModelDescription::parse(&fmi1).unwrap_err().to_string();
        assert!(
            e.contains("FMI version 1.0 is not supported: only FMI 2.0 and 3.0"),
            "{e}"
        );
        let me = description("2.0", r#"<ModelExchange modelIdentifier="lib"/>"#);
        let e = ModelDescription::parse(&me).unwrap_err().to_string();
        assert!(e.contains("no <CoSimulation> element"), "{e}");
        let e = ModelDescription::parse("<a>").unwrap_err().to_string();
        assert!(e.contains("not well-formed XML"), "{e}");
    }
}
