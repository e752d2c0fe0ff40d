//! What the adapter reads from an FMU's `modelDescription.xml` (FMI 2.0,
//! section 2.2): identity, the co-simulation capabilities and the Real
//! scalar variables.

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

/// One scalar variable.
#[derive(Clone, Debug, PartialEq)]
pub struct Variable {
    pub value_reference: u32,
    pub causality: Causality,
    /// Whether its type element is `<Real>` (the only type the adapter sets
    /// or reads).
    pub is_real: bool,
}

/// The parts of a model description the adapter uses.
#[derive(Clone, Debug)]
pub struct ModelDescription {
    pub fmi_version: String,
    pub model_name: String,
    pub guid: String,
    pub generation_tool: Option<String>,
    /// `CoSimulation/@modelIdentifier`: the shared library's file name.
    pub model_identifier: String,
    /// `canGetAndSetFMUstate` and `canSerializeFMUstate` both true.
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
    #[error("FMI version {0} is not supported: only FMI 2.0 co-simulation FMUs are")]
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
        if fmi_version != "2.0" {
            return Err(DescriptionError::Version(fmi_version));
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
    fn refuses_fmi3_and_model_exchange_naming_why() {
        let fmi3 = description("3.0", r#"<CoSimulation modelIdentifier="lib"/>"#);
        let e = ModelDescription::parse(&fmi3).unwrap_err().to_string();
        assert!(e.contains("FMI version 3.0 is not supported"), "{e}");
        let me = description("2.0", r#"<ModelExchange modelIdentifier="lib"/>"#);
        let e = ModelDescription::parse(&me).unwrap_err().to_string();
        assert!(e.contains("no <CoSimulation> element"), "{e}");
        let e = ModelDescription::parse("<a>").unwrap_err().to_string();
        assert!(e.contains("not well-formed XML"), "{e}");
    }
}
