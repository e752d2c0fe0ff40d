//! The conformance kit run against our own servers (every check must pass)
//! and against solvers that are wrong on purpose (the kit must fail, naming
//! the check).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicU32, Ordering};

use cosim_protocol::conformance::{self, CheckSpec};

const COSIM: &str = env!("CARGO_BIN_EXE_cosim");

static N: AtomicU32 = AtomicU32::new(0);

/// A fresh temporary folder per test (process id plus a counter); the kit
/// puts its run folder under it through `TMPDIR`.
fn temp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "cosim-conformance-test-{}-{}-{tag}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn kit(role: &str, solver: &[&str], tmp: &Path) -> Output {
    Command::new(COSIM)
        .args(["conformance", role, "--"])
        .args(solver)
        .env("TMPDIR", tmp)
        .current_dir(repo())
        .output()
        .unwrap()
}

/// The result word printed for `check`, if its row is there.
fn result_of(stdout: &str, check: &str) -> Option<String> {
    stdout.lines().find_map(|l| {
        let mut w = l.split_whitespace();
        (w.next() == Some(check)).then(|| w.next().unwrap_or("").to_string())
    })
}

/// Every check of the catalogue in `cosim_protocol::conformance` passes;
/// returns the kit's table.
fn all_pass(role: &str, checks: &[CheckSpec]) -> String {
    let tmp = temp(role);
    let server = format!("{role}-server");
    let out = kit(role, &[COSIM, &server], &tmp);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "kit failed\nstdout:\n{stdout}\nstderr:\n{stderr}"
    );
    let n = checks.len();
    assert!(
        stdout.contains(&format!("{n} checks, {n} passed, 0 failed")),
        "the kit's table is not the catalogue's {n} checks\n{stdout}"
    );
    for check in checks.iter().map(|c| c.name) {
        assert_eq!(
            result_of(&stdout, check).as_deref(),
            Some("PASS"),
            "check {check}\n{stdout}"
        );
    }
    let _ = std::fs::remove_dir_all(&tmp);
    stdout.into_owned()
}

#[test]
fn our_multibody_server_passes_every_check() {
    all_pass("multibody", &conformance::MULTIBODY);
}

#[test]
fn our_dem_server_passes_every_check() {
    let table = all_pass("dem", &conformance::DEM);
    // Ours sends the interface Jacobian: the check measured it.
    let row = table
        .lines()
        .find(|l| l.starts_with("interface_stiffness"))
        .expect("an interface_stiffness row");
    assert!(row.contains("K_zz"), "{row}");
}

fn fails_naming(role: &str, solver: &[&str], check: &str) {
    let tmp = temp("bad");
    let out = kit(role, solver, &tmp);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    assert_eq!(
        result_of(&stdout, check).as_deref(),
        Some("FAIL"),
        "check {check}\n{stdout}"
    );
    assert_eq!(
        result_of(&stdout, "no_leftover_files").as_deref(),
        Some("PASS"),
        "{stdout}"
    );
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn a_solver_that_exits_at_once_fails_the_handshake() {
    fails_naming("multibody", &["/bin/false"], "handshake");
}

#[test]
fn a_solver_of_the_other_role_fails_the_handshake() {
    // The DEM server waits on the DEM command service and never attaches to
    // the multibody one.
    fails_naming("multibody", &[COSIM, "bogus-subcommand"], "handshake");
}
