//! `cosim-fmu`: a multibody server over an FMI 2.0 or FMI 3.0 co-simulation
//! FMU.
//!
//! The adapter unpacks the FMU, loads its shared library, ties each scene
//! body to the FMU's variables ([`mapping`]), and serves the protocol's
//! multibody role with [`cosim_protocol::server::serve`]: one `fmi2DoStep`
//! (or `fmi3DoStep`) per coupling interval, the DEM wrench as the inputs,
//! the outputs as the published poses. The FMI version is the one the
//! FMU's `modelDescription.xml` declares. Checkpoints work when the FMU can
//! serialize its state. `docs/SOLVERS.md` is the user's manual.

mod archive;
mod co_simulation;
mod error;
mod fmi2;
mod fmi3;
mod instance;
mod instance3;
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
    about = "Runs an FMI 2.0 or 3.0 co-simulation FMU as the multibody server of a cosim run"
)]
pub struct Cli {
    /// The FMU (.fmu archive, FMI 2.0 or 3.0 co-simulation).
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

/// The environment variable naming a folder private to the server that the
/// process which started it (`cosim run`, `cosim conformance`) removes after
/// the server's exit, however it ended: the FMU is unpacked there, so a
/// killed adapter leaves nothing behind. Without it, the FMU is unpacked in
/// the run folder (`--out`).
pub const SCRATCH_DIR_ENV: &str = "COSIM_SCRATCH_DIR";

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
        let scratch = std::env::var_os(SCRATCH_DIR_ENV)
            .map(PathBuf::from)
            .unwrap_or_else(|| cli.server.out.clone());
        FmuSolver::open(&cli.fmu, &scratch, &scene, &mapping, &params)
    })
    .map_err(|e| e.to_string())
}
