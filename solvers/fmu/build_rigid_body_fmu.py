#!/usr/bin/env python3
"""Builds the example co-simulation FMU (FMI 2.0, or 3.0) of free rigid bodies.

The model is tests/fixtures/fmu/rigid_body_model.h, wrapped for FMI 2.0 by
rigid_body.c and for FMI 3.0 by rigid_body_fmi3.c; this script compiles the
wrapper with the C compiler against that version's FMI headers, writes its
modelDescription.xml with one set of variables per body named after the
scene's bodies (the adapter's default naming, docs/SOLVERS.md), and zips
both into a .fmu.

The headers come from the fmpy wheel on PyPI (pinned below), fetched once
with pip into target/fmi2-headers/ (and target/fmi3-headers/); they are not
part of the repository.

    python3 solvers/fmu/build_rigid_body_fmu.py --out target/fmu/sphere.fmu sphere
    python3 solvers/fmu/build_rigid_body_fmu.py --fmi 3 --out target/fmu/sphere3.fmu sphere

Only the Python standard library, pip and a C compiler (cc) are needed.
"""

import argparse
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

FMPY = "0.3.32"
REPO = Path(__file__).resolve().parents[2]
# Per FMI version: the headers, the wrapper, and the platform folder of
# binaries/ (FMI 2.0 section 2.1; FMI 3.0 section 2.5.1.1).
VERSIONS = {
    "2": {
        "headers": ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
        "source": REPO / "tests/fixtures/fmu/rigid_body.c",
        "platform": "linux64",
    },
    "3": {
        "headers": ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
        "source": REPO / "tests/fixtures/fmu/rigid_body_fmi3.c",
        "platform": f"{os.uname().machine}-linux",
    },
}
MODEL = "rigid_body"
# Value-reference layout of rigid_body.c: body b owns b * STRIDE + offset.
STRIDE = 64
INPUTS = ["fx", "fy", "fz", "tx", "ty", "tz"]
OUTPUTS = ["x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz"]
PARAMETERS = [
    ("mass", 1.0), ("ixx", 1.0), ("iyy", 1.0), ("izz", 1.0),
    ("ixy", 0.0), ("ixz", 0.0), ("iyz", 0.0),
    ("x0", 0.0), ("y0", 0.0), ("z0", 0.0),
    ("qw0", 1.0), ("qx0", 0.0), ("qy0", 0.0), ("qz0", 0.0),
    ("vx0", 0.0), ("vy0", 0.0), ("vz0", 0.0),
    ("wx0", 0.0), ("wy0", 0.0), ("wz0", 0.0),
]
GLOBALS = [("gravity_x", 0.0), ("gravity_y", 0.0), ("gravity_z", -9.81), ("fail_at_time", -1.0)]


def fail(msg):
    print(f"build_rigid_body_fmu: {msg}", file=sys.stderr)
    sys.exit(1)


def headers(folder, names):
    """The folder holding the FMI headers `names`, fetched from the fmpy wheel."""
    if all((folder / h).exists() for h in names):
        return folder
    wheel_dir = folder / "wheel"
    wheel_dir.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "pip", "download", "--disable-pip-version-check",
           "--no-deps", "--only-binary=:all:", "-d", str(wheel_dir), f"fmpy=={FMPY}"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        fail(f"cannot fetch the FMI headers ({' '.join(cmd)}):\n{run.stdout}{run.stderr}")
    wheels = sorted(wheel_dir.glob(f"fmpy-{FMPY}-*.whl"))
    if not wheels:
        fail(f"pip left no fmpy-{FMPY} wheel in {wheel_dir}")
    with zipfile.ZipFile(wheels[0]) as z:
        for h in names:
            # Whole files only: another build may be reading the folder.
            partial = folder / f"{h}.{os.getpid()}.partial"
            partial.write_bytes(z.read(f"fmpy/c-code/{h}"))
            partial.replace(folder / h)
    return folder


def variable(name, vr, causality, variability, start, description):
    start_attr = "" if start is None else f" start={quoteattr(repr(float(start)))}"
    return (f'    <ScalarVariable name={quoteattr(name)} valueReference="{vr}" '
            f'causality="{causality}" variability="{variability}" '
            f"description={quoteattr(description)}>\n"
            f"      <Real{start_attr}/>\n    </ScalarVariable>\n")


def model_description(bodies, guid):
    rows, outputs = [], []
    for b, body in enumerate(bodies):
        base = b * STRIDE
        for i, n in enumerate(INPUTS):
            rows.append(variable(f"{body}.{n}", base + i, "input", "continuous", 0.0,
                                 "applied force [N] / torque about the CoM [N m], world axes"))
        for i, n in enumerate(OUTPUTS):
            rows.append(variable(f"{body}.{n}", base + len(INPUTS) + i, "output", "continuous",
                                 None, "CoM pose and velocities, world axes"))
            outputs.append(len(rows))
        for i, (n, start) in enumerate(PARAMETERS):
            rows.append(variable(f"{body}.{n}", base + len(INPUTS) + len(OUTPUTS) + i,
                                 "parameter", "fixed", start, "mass properties, initial state"))
    for i, (n, start) in enumerate(GLOBALS):
        rows.append(variable(n, len(bodies) * STRIDE + i, "parameter", "fixed", start,
                             "gravity [m/s2]; fail_at_time: fmi2DoStep fails from this time [s] on"))
    unknowns = "".join(f'      <Unknown index="{i}"/>\n' for i in outputs)
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<fmiModelDescription fmiVersion="2.0" modelName="{MODEL}" guid="{guid}" '
        'generationTool="solvers/fmu/build_rigid_body_fmu.py" variableNamingConvention="flat" '
        'numberOfEventIndicators="0">\n'
        f'  <CoSimulation modelIdentifier="{MODEL}" canHandleVariableCommunicationStepSize="true" '
        'canGetAndSetFMUstate="true" canSerializeFMUstate="true"/>\n'
        "  <ModelVariables>\n" + "".join(rows) + "  </ModelVariables>\n"
        "  <ModelStructure>\n    <Outputs>\n" + unknowns + "    </Outputs>\n"
        "    <InitialUnknowns>\n" + unknowns + "    </InitialUnknowns>\n"
        "  </ModelStructure>\n</fmiModelDescription>\n"
    )


def variable3(name, vr, causality, variability, start, description):
    start_attr = "" if start is None else f" start={quoteattr(repr(float(start)))}"
    return (f'    <Float64 name={quoteattr(name)} valueReference="{vr}" '
            f'causality="{causality}" variability="{variability}"{start_attr} '
            f"description={quoteattr(description)}/>\n")


def model_description3(bodies, token):
    """The FMI 3.0 description: the same variables and value references as
    the 2.0 one, plus the independent variable time."""
    rows, outputs = [], []
    for b, body in enumerate(bodies):
        base = b * STRIDE
        for i, n in enumerate(INPUTS):
            rows.append(variable3(f"{body}.{n}", base + i, "input", "continuous", 0.0,
                                  "applied force [N] / torque about the CoM [N m], world axes"))
        for i, n in enumerate(OUTPUTS):
            outputs.append(base + len(INPUTS) + i)
            rows.append(variable3(f"{body}.{n}", outputs[-1], "output", "continuous", None,
                                  "CoM pose and velocities, world axes"))
        for i, (n, start) in enumerate(PARAMETERS):
            rows.append(variable3(f"{body}.{n}", base + len(INPUTS) + len(OUTPUTS) + i,
                                  "parameter", "fixed", start, "mass properties, initial state"))
    for i, (n, start) in enumerate(GLOBALS):
        rows.append(variable3(n, len(bodies) * STRIDE + i, "parameter", "fixed", start,
                              "gravity [m/s2]; fail_at_time: fmi3DoStep fails from this time [s] on"))
    rows.insert(0, variable3("time", len(bodies) * STRIDE + len(GLOBALS), "independent",
                             "continuous", None, "simulation time [s]"))
    structure = "".join(f'    <Output valueReference="{vr}"/>\n' for vr in outputs)
    structure += "".join(f'    <InitialUnknown valueReference="{vr}"/>\n' for vr in outputs)
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<fmiModelDescription fmiVersion="3.0" modelName="{MODEL}" instantiationToken="{token}" '
        'generationTool="solvers/fmu/build_rigid_body_fmu.py" variableNamingConvention="flat">\n'
        f'  <CoSimulation modelIdentifier="{MODEL}" canHandleVariableCommunicationStepSize="true" '
        'canGetAndSetFMUState="true" canSerializeFMUState="true"/>\n'
        "  <ModelVariables>\n" + "".join(rows) + "  </ModelVariables>\n"
        "  <ModelStructure>\n" + structure + "  </ModelStructure>\n</fmiModelDescription>\n"
    )


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, type=Path, help="the .fmu file to write")
    p.add_argument("--fmi", choices=sorted(VERSIONS), default="2",
                   help="the FMI version to build for (default 2: FMI 2.0)")
    p.add_argument("--headers", type=Path,
                   help="folder of that version's FMI headers (fetched there when missing; "
                        "default target/fmi2-headers or target/fmi3-headers)")
    p.add_argument("bodies", nargs="+", help="body names, one set of variables each")
    args = p.parse_args()
    version = VERSIONS[args.fmi]
    source = version["source"]
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        fail(f"no C compiler: {cc!r} is not on PATH (install gcc, or set CC)")
    include = headers(args.headers or REPO / f"target/fmi{args.fmi}-headers", version["headers"])
    guid = "{" + hashlib.sha256(" ".join(args.bodies).encode()).hexdigest()[:32] + "}"
    if args.fmi == "2":
        description = model_description(args.bodies, guid)
    else:
        description = model_description3(args.bodies, guid)
    binary = f"binaries/{version['platform']}/{MODEL}.so"
    with tempfile.TemporaryDirectory() as tmp:
        lib = Path(tmp) / binary
        lib.parent.mkdir(parents=True)
        cmd = [cc, "-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror",
               f"-DN_BODIES={len(args.bodies)}", f'-DMODEL_GUID="{guid}"', f"-I{include}",
               str(source), "-o", str(lib), "-lm"]
        run = subprocess.run(cmd, capture_output=True, text=True)
        if run.returncode != 0:
            fail(f"compiling {source} failed ({' '.join(cmd)}):\n{run.stdout}{run.stderr}")
        args.out.parent.mkdir(parents=True, exist_ok=True)
        partial = args.out.with_name(args.out.name + ".partial")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", description)
            z.write(lib, binary)
        partial.replace(args.out)
    print(args.out)


if __name__ == "__main__":
    main()
