//! `cosim-fmu`: a multibody server over an FMI 2.0 co-simulation FMU.
//!
//! The adapter unpacks the FMU, loads its shared library, ties each scene
//! body to the FMU's variables ([`mapping`]), and serves the protocol's
//! multibody role with [`cosim_protocol::server::serve`]: one `fmi2DoStep`
//! per coupling interval, the DEM wrench as the inputs, the outputs as the
//! published poses. Checkpoints work when the FMU can serialize its state.
//! `docs/SOLVERS.md` is the user's manual.

mod archive;
mod error;
mod fmi2;
mod instance;
pub mod mapping;
mod model_description;
mod solver;

pub use error::{CallError, LoadError};
pub use solver::FmuSolver;

use std::path::PathBuf;

use cosim_protocol::server::{load_scene, serve, ServerArgs, ServerSetup, SolverError};
use cosim_protocol::Role;

/// The command line of `cosim-fmu`.
#[derive(Debug, clap::Parser)]
#[command(
    name = "cosim-fmu",
    version,
    about = "Runs an FMI 2.0 co-simulation FMU as the multibody server of a cosim run"
)]
pub struct Cli {
    /// The FMU (.fmu archive, FMI 2.0 co-simulation).
    #[arg(long)]
    pub fmu: PathBuf,
    /// Mapping file (TOML) naming the FMU's variables of each scene body;
    /// without one, `<body>.<quantity>` (docs/SOLVERS.md).
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Sets the FMU parameter NAME to VALUE before initialisation
    /// (repeatable; after the scene's values).
    #[arg(long = "param", value_name = "NAME=VALUE")]
    pub params: Vec<String>,
    #[command(flatten)]
    pub server: ServerArgs,
}

/// Runs the server until Shutdown or an error.
pub fn main(cli: Cli) -> Result<(), String> {
    let (scene, digest, names) = load_scene(&cli.server)?;
    let setup = ServerSetup::for_scene(Role::Multibody, names, &scene, digest);
    serve(setup, || {
        let mapping = match &cli.map {
            Some(path) => mapping::read_mapping(path),
            None => Ok(mapping::MappingFile::default()),
        }
        .map_err(|e| SolverError::Build(e.into()))?;
        let params = cli
            .params
            .iter()
            .map(|p| mapping::parse_param(p))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| SolverError::Build(e.into()))?;
        FmuSolver::open(&cli.fmu, &cli.server.out, &scene, &mapping, &params)
    })
    .map_err(|e| e.to_string())
}
