//! `cosim-fmu --fmu MODEL.fmu [--map MAPPING.toml] [--param NAME=VALUE]...`,
//! started by `cosim run` as a scene's `[multibody] command`.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    match cosim_fmu_adapter::main(cosim_fmu_adapter::Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
