//! What can go wrong, one enum per operation: opening an FMU
//! ([`LoadError`]), calling one of its functions ([`CallError`]) and tying
//! its variables to the scene's bodies ([`crate::mapping::MappingError`]).

use std::path::PathBuf;

use crate::fmi2::Status;
use crate::fmi3;
use crate::model_description::DescriptionError;

/// Why an FMU could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error(
        "FMU {path}: no such file (the example FMU of configs/sphere_drop_small_fmu.toml \
         is built by solvers/fmu/setup.sh)"
    )]
    NotFound { path: PathBuf },
    #[error("FMU {path}: cannot read it: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("FMU {path}: not a zip archive (an .fmu is one): {source}")]
    NotZip {
        path: PathBuf,
        source: zip::result::ZipError,
    },
    #[error("FMU {path}: cannot unpack it into {into}: {source}")]
    Unpack {
        path: PathBuf,
        into: PathBuf,
        source: zip::result::ZipError,
    },
    #[error("FMU {path}: cannot create the folder to unpack it into, in {parent}: {source}")]
    TempDir {
        path: PathBuf,
        parent: PathBuf,
        source: std::io::Error,
    },
    #[error("FMU {path}: the archive has no modelDescription.xml")]
    NoModelDescription { path: PathBuf },
    #[error("FMU {path}: modelDescription.xml: {source}")]
    Description {
        path: PathBuf,
        source: DescriptionError,
    },
    #[error("FMU {path}: no binary for this platform: the archive lacks {expected}")]
    NoBinary { path: PathBuf, expected: String },
    #[error("{library}: cannot load the FMU's library: {source}")]
    Library {
        library: PathBuf,
        source: libloading::Error,
    },
    #[error("{library}: lacks the FMI {version} function {function}: {source}")]
    Symbol {
        library: PathBuf,
        /// "2.0" or "3.0".
        version: &'static str,
        function: &'static str,
        source: libloading::Error,
    },
}

/// An FMI function that did not succeed: its name, the status it returned
/// (or why it could not be called) and the last message the FMU logged.
#[derive(Debug, thiserror::Error)]
#[error("{function} {outcome}{}", last_message.as_ref().map(|m| format!(" (the FMU logged: {m})")).unwrap_or_default())]
pub struct CallError {
    pub function: &'static str,
    pub outcome: CallOutcome,
    pub last_message: Option<String>,
}

/// How an FMI call failed.
#[derive(Debug)]
pub enum CallOutcome {
    /// It returned this status.
    Status(Status),
    /// It returned this FMI 3.0 status.
    Status3(fmi3::Status),
    /// `fmi2Instantiate` returned no instance.
    NoInstance,
    /// The host refused before calling (the reason).
    Refused(String),
    /// It succeeded but ended the simulation (how).
    Ended(String),
}

impl std::fmt::Display for CallOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Status(s) => write!(f, "returned {s}"),
            Self::Status3(s) => write!(f, "returned {s}"),
            Self::NoInstance => f.write_str("returned no instance (NULL)"),
            Self::Refused(why) => write!(f, "not called: {why}"),
            Self::Ended(how) => f.write_str(how),
        }
    }
}
