#!/usr/bin/env bash
# Creates the MuJoCo adapter's environment, target/venv-mujoco, with the pinned
# packages of requirements.txt; does nothing when it is there already.
# Run from anywhere (solvers/python/venv.sh does the work).
exec "$(dirname "$0")/../python/venv.sh" mujoco mujoco
