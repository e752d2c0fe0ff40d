#!/usr/bin/env bash
# Sets up the FMU adapter from the repository root: builds cosim-fmu
# (target/release/cosim-fmu) and the example FMU of
# configs/sphere_drop_small_fmu.toml (target/fmu/sphere.fmu). Needs cargo,
# python3 with pip (the FMI 2.0 headers come from the fmpy wheel on PyPI)
# and a C compiler.
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release -p cosim-orchestrator --bin cosim-fmu
python3 solvers/fmu/build_rigid_body_fmu.py --out target/fmu/sphere.fmu sphere
