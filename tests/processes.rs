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

/// Scratch folders of servers in `temp`.
fn scratch_folders(temp: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(temp)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("cosim-") && n.contains("-scratch-"))
        .collect();
    names.sort();
    names
}

#[test]
fn a_sigkilled_cosim_leaves_scratch_folders_the_next_run_removes() {
    // SIGKILL gives `cosim` no chance to remove its servers' scratch
    // folders; the servers exit on their parent's death. The temporary
    // folder is private to this test.
    let dir = out_dir("sigkill-scratch");
    let temp = dir.with_extension("tmp");
    std::fs::create_dir_all(&temp).unwrap();
    let mut child = cosim(&["run", "configs/pendulum.toml", "-o", dir.to_str().unwrap()])
        .env("TMPDIR", &temp)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let until = Instant::now() + Duration::from_secs(60);
    while !dir.join("bodies.csv").exists() {
        assert!(child.try_wait().unwrap().is_none(), "the run ended first");
        assert!(Instant::now() < until, "no bodies.csv within 60 s");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let left = scratch_folders(&temp);
    assert!(!left.is_empty(), "the killed run left no scratch folder");
    let next = out_dir("sigkill-scratch-next");
    let out = cosim(&["run", "configs/pendulum.toml", "-o", next.to_str().unwrap()])
        .env("TMPDIR", &temp)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe("next run", &out));
    assert_eq!(
        scratch_folders(&temp),
        Vec::<String>::new(),
        "left by the killed run: {left:?}"
    );
    for d in [&dir, &next, &temp] {
        let _ = std::fs::remove_dir_all(d);
    }
}
