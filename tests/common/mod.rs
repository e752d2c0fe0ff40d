//! Helpers shared by the integration tests that run the real `cosim` binary.
//! Each test binary uses some of them.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicU32, Ordering};

use cosim_protocol::cleanup::remaining_files;
use cosim_protocol::RunNames;

pub const COSIM: &str = env!("CARGO_BIN_EXE_cosim");

/// The repository root (where `cosim` is run from).
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("repository root")
}

/// `cosim ARGS...`, run from the repository root.
pub fn cosim(args: &[&str]) -> Command {
    let mut c = Command::new(COSIM);
    c.args(args).current_dir(repo());
    c
}

/// A finished command's status and output, for assertion messages.
pub fn describe(what: &str, out: &Output) -> String {
    format!(
        "{what}: {}\n--- stdout\n{}\n--- stderr\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

static N: AtomicU32 = AtomicU32::new(0);

/// A fresh output folder per run: process id plus a counter.
pub fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "cosim-test-{}-{}-{tag}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Runs `cosim ARGS...` and asserts it succeeded; returns its output.
pub fn run_ok(args: &[&str]) -> Output {
    let out = cosim(args).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        describe(&format!("cosim {args:?}"), &out)
    );
    out
}

/// Runs `cosim run SCENE -o DIR` on a bed cache of its own, emptied first
/// (`DIR.beds`), and asserts it succeeded; returns its output.
pub fn run_with_fresh_bed(scene: &str, dir: &Path) -> Output {
    let cache = dir.with_extension("beds");
    let _ = std::fs::remove_dir_all(&cache);
    let cache_key = format!("bed.cache_dir=\"{}\"", cache.display());
    run_ok(&[
        "run",
        scene,
        "-o",
        dir.to_str().unwrap(),
        "--set",
        &cache_key,
    ])
}

/// Columns of a run's CSV file by header name, one Vec per column.
pub fn csv_columns(path: &Path, names: &[&str]) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let idx: Vec<usize> = names
        .iter()
        .map(|n| {
            header
                .iter()
                .position(|h| h == n)
                .unwrap_or_else(|| panic!("no {n} in {}", path.display()))
        })
        .collect();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    idx.iter()
        .map(|&i| rows.iter().map(|r| r[i]).collect())
        .collect()
}

/// A run's summary.json.
pub fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// No iceoryx2 file of the run that wrote `dir` is left.
pub fn no_run_files(dir: &Path) {
    let id = summary(dir)["run_id"].as_str().unwrap().to_string();
    let names = RunNames::from_run_id(&id).unwrap();
    assert_eq!(
        remaining_files(&names),
        Vec::<PathBuf>::new(),
        "iceoryx2 files of run {id} remain"
    );
}

/// Whether a process is running; zombies count as gone.
pub fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| !s.contains(") Z "))
}

/// The pid of the server of `role` a run logged as spawned.
pub fn spawned_pid(dir: &Path, role: &str) -> Option<u32> {
    let log = std::fs::read_to_string(dir.join("run.log")).ok()?;
    let line = log
        .lines()
        .find(|l| l.contains("spawned server") && l.contains(&format!("role={role}")))?;
    line.split("pid=")
        .nth(1)?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// A PNG file: the 8-byte signature and more than a blank image's bytes.
pub fn assert_png(p: &Path) {
    let b = std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    assert!(
        b.starts_with(&[0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A]),
        "{} is not a PNG",
        p.display()
    );
    assert!(b.len() > 5000, "{} is only {} bytes", p.display(), b.len());
}

/// |a − b| / |b|.
pub fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// How far another solver's lander struts may be from ours, relative.
pub struct StrutBounds {
    pub impulse: f64,
    pub peak_force: f64,
    pub stroke: f64,
}

/// The four struts of `configs/lander_legs*.toml` in run `theirs` (solver
/// `solver`) agree with run `ours` (our multibody server) within `bounds`:
/// impulse and peak force from `multibody_values.csv` (ours:
/// `spring:strut_<leg>`, positive in compression; theirs: the column
/// `their_force(leg)`, multiplied by `sign` to match), and the stroke, how
/// far the footpad rose towards the body, from `bodies.csv` \[m\].
pub fn lander_struts_agree(
    ours: &Path,
    theirs: &Path,
    solver: &str,
    their_force: impl Fn(&str) -> String,
    sign: f64,
    bounds: &StrutBounds,
) {
    const DT: f64 = 2e-4;
    let column = |dir: &Path, file: &str, names: &[&str]| csv_columns(&dir.join(file), names);
    let impulse = |f: &[f64], s: f64| f.iter().sum::<f64>() * DT * s;
    let peak = |f: &[f64], s: f64| f.iter().map(|x| x * s).fold(f64::MIN, f64::max);
    for leg in ["ne", "nw", "sw", "se"] {
        let mine = column(
            ours,
            "multibody_values.csv",
            &[&format!("spring:strut_{leg}")],
        );
        let other = column(theirs, "multibody_values.csv", &[&their_force(leg)]);
        let (ir, io) = (impulse(&mine[0], 1.0), impulse(&other[0], sign));
        let (pr, po) = (peak(&mine[0], 1.0), peak(&other[0], sign));
        let stroke = |dir: &Path| {
            let c = column(dir, "bodies.csv", &[&format!("leg_{leg}_z"), "lander_z"]);
            c[0].iter()
                .zip(&c[1])
                .map(|(leg, body)| leg - body + 0.30)
                .fold(f64::MIN, f64::max)
        };
        let (sr, so) = (stroke(ours), stroke(theirs));
        eprintln!(
            "strut {leg}: impulse {solver} {io:.4} N s, ours {ir:.4}; peak {po:.2} N, {pr:.2}; \
             stroke {so:.5} m, {sr:.5}"
        );
        assert!(
            relative(io, ir) < bounds.impulse,
            "strut {leg} impulse {io} vs {ir}"
        );
        assert!(
            relative(po, pr) < bounds.peak_force,
            "strut {leg} peak force {po} vs {pr}"
        );
        assert!(
            relative(so, sr) < bounds.stroke,
            "strut {leg} stroke {so} vs {sr}"
        );
    }
}

/// A number of a summary, by key.
pub fn metric(s: &serde_json::Value, key: &str) -> f64 {
    s[key]
        .as_f64()
        .unwrap_or_else(|| panic!("summary lacks {key}: {s}"))
}

/// Every pose and velocity column of a sphere's rows in bodies.csv.
pub const SPHERE_STATE: [&str; 13] = [
    "sphere_x",
    "sphere_y",
    "sphere_z",
    "sphere_qw",
    "sphere_qx",
    "sphere_qy",
    "sphere_qz",
    "sphere_vx",
    "sphere_vy",
    "sphere_vz",
    "sphere_wx",
    "sphere_wy",
    "sphere_wz",
];

/// Runs `configs/lander_legs.toml` (our multibody server), then
/// `theirs_scene` (an adapter's lander, run folder tagged `tag`), one after
/// the other so the second reuses the bed the first cached; both must
/// complete their 1500 steps and leave no run files. Returns the folders
/// (ours, theirs).
pub fn run_lander_pair(theirs_scene: &str, tag: &str, solver: &str) -> (PathBuf, PathBuf) {
    let ours = out_dir("lander-rust");
    let out = cosim_run_with("configs/lander_legs.toml", &ours, &[]);
    assert!(out.status.success(), "{}", describe("Rust lander", &out));
    let theirs = out_dir(tag);
    let out = cosim_run_with(theirs_scene, &theirs, &[]);
    assert!(
        out.status.success(),
        "{}",
        describe(&format!("{solver} lander"), &out)
    );
    for dir in [&theirs, &ours] {
        assert_eq!(summary(dir)["steps_completed"], 1500);
        no_run_files(dir);
    }
    (ours, theirs)
}

/// `cosim run SCENE -o DIR --set S...`, from the repository root.
pub fn cosim_run_with(scene: &str, dir: &Path, sets: &[String]) -> Output {
    let mut c = Command::new(COSIM);
    c.args(["run", scene, "-o"]).arg(dir);
    for s in sets {
        c.args(["--set", s]);
    }
    c.current_dir(repo()).output().expect("start cosim")
}

/// Runs `solvers/ADAPTER/setup.sh` and returns the Python of
/// `target/venv-ADAPTER`, or why it could not.
pub fn adapter_env(adapter: &str) -> Result<PathBuf, String> {
    let setup = format!("solvers/{adapter}/setup.sh");
    let out = Command::new(repo().join(&setup))
        .output()
        .map_err(|e| format!("cannot start {setup}: {e}"))?;
    if out.status.success() {
        Ok(repo().join(format!("target/venv-{adapter}/bin/python")))
    } else {
        Err(describe(&setup, &out))
    }
}

/// `--set multibody.command=[...]`: the Python adapter `script` with this
/// Python, leading Python arguments and `--model model`.
pub fn adapter_command(python: &str, python_args: &[&str], script: &str, model: &str) -> String {
    let mut argv = vec![python.to_string()];
    argv.extend(python_args.iter().map(|a| a.to_string()));
    argv.extend([script.to_string(), "--model".to_string(), model.to_string()]);
    format!("multibody.command={argv:?}")
}
