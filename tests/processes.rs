//! Server processes: nothing a server started outlives the run, and a run
//! does not depend on the binary's file staying in place.

mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use common::{cosim, describe, out_dir, COSIM};

/// Pids of live processes whose command line is exactly `argv`.
fn processes_with(argv: &[&str]) -> Vec<u32> {
    let want: Vec<u8> = argv
        .iter()
        .flat_map(|a| [a.as_bytes(), b"\0"].concat())
        .collect();
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        if std::fs::read(entry.path().join("cmdline")).is_ok_and(|c| c == want)
            && common::alive(pid)
        {
            found.push(pid);
        }
    }
    found
}

#[test]
fn a_solver_wrapper_that_does_not_exec_leaves_no_process_behind() {
    // The wrapper's own child never speaks the protocol: the run stops at
    // attach, and killing the wrapper alone would leave the child running.
    let marker = format!("313.{}", std::process::id());
    let dir = out_dir("wrapper");
    let command = format!(r#"multibody.command=["bash","-c","sleep {marker} & exec sleep 100"]"#);
    let out = cosim(&[
        "run",
        "configs/pendulum.toml",
        "-o",
        dir.to_str().unwrap(),
        "--set",
        &command,
        "--set",
        "coupling.startup_deadline_s=2.0",
    ])
    .output()
    .unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", describe("run", &out));
    let until = Instant::now() + Duration::from_secs(2);
    let mut left = processes_with(&["sleep", &marker]);
    while !left.is_empty() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
        left = processes_with(&["sleep", &marker]);
    }
    assert!(
        left.is_empty(),
        "the wrapper's child outlived the run: pids {left:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_run_survives_its_binary_being_deleted_before_the_servers_start() {
    // A rebuild replaces the binary's file while a run prepares its bed;
    // the servers are then spawned from the running image, not the path.
    let dir = out_dir("deleted-binary");
    let copy = dir.with_extension("cosim");
    std::fs::copy(COSIM, &copy).unwrap();
    let cache = dir.with_extension("beds");
    let cache_key = format!("bed.cache_dir=\"{}\"", cache.display());
    let child = std::process::Command::new(&copy)
        .args(["run", "configs/sphere_drop_small.toml", "-o"])
        .arg(&dir)
        .args(["--set", &cache_key, "--set", "bed.count=1500"])
        .args(["--set", "bodies[0].position[2]=0.25"])
        .current_dir(common::repo())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Bed preparation of 1500 particles takes seconds; the servers are
    // spawned after it.
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        !Path::new(&dir).join("run.log").exists()
            || !std::fs::read_to_string(dir.join("run.log"))
                .unwrap_or_default()
                .contains("spawned server"),
        "the servers started before the binary could be deleted; the test proves nothing"
    );
    std::fs::remove_file(&copy).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", describe("run", &out));
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&cache);
}
