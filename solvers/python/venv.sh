#!/usr/bin/env bash
# venv.sh ADAPTER MODULE: creates the environment of the Python adapter
# solvers/ADAPTER, target/venv-ADAPTER, with the pinned packages of
# solvers/ADAPTER/requirements.txt, and checks that MODULE imports; does
# nothing when it is there already. Each adapter's setup.sh calls this.
# Run from anywhere; needs python3 (3.9 or newer) and PyPI (or pip's own
# PIP_FIND_LINKS / PIP_NO_INDEX for local wheels).
set -euo pipefail
adapter="$1"
module="$2"
root="$(cd "$(dirname "$0")/../.." && pwd)"
venv="$root/target/venv-$adapter"
requirements="$root/solvers/$adapter/requirements.txt"
check='
import importlib.metadata as m, sys
want = dict(l.split("==") for l in open(sys.argv[1]).read().split() if "==" in l)
sys.exit(any(m.version(p) != v for p, v in want.items()))'
if [ -x "$venv/bin/python" ] && "$venv/bin/python" -c "$check" "$requirements" 2>/dev/null; then
    echo "$venv is ready"
    exit 0
fi
command -v python3 >/dev/null || { echo "setup.sh: python3 is required" >&2; exit 1; }
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/pip" install --disable-pip-version-check --quiet -r "$requirements"
"$venv/bin/python" -c "$check" "$requirements" || { echo "setup.sh: $venv lacks the pinned versions after pip install" >&2; exit 1; }
"$venv/bin/python" -c "import $module, iceoryx2, numpy; print('$venv is ready: $module', $module.__version__)"
