//! The DEM server as several MPI ranks (`dem.ranks`, `cosim run
//! --dem-ranks N`), started through `mpirun`: the small scene gives bitwise
//! the bodies' time series, summary and particle snapshot of one DEM
//! process on 2 and 4 ranks
//! (oversubscribed on a small machine), and a rank that dies stops the run
//! with an error that names it, leaving no process and no shared memory of
//! the run behind. Built with the `mpi` feature only (see README).

mod common;

use common::{cosim, describe, out_dir, summary};
use cosim_protocol::cleanup::remaining_files;
use cosim_protocol::names::RunNames;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// 200 DEM steps (2e-5 s each) with the sphere starting 3 mm above the bed,
/// so it is in contact for most of them; a ParaView snapshot of the
/// particles every 100 steps.
const SHORT: [&str; 6] = [
    "--set",
    "duration=0.004",
    "--set",
    "bodies[0].position[2]=0.105",
    "--set",
    "dem.snapshot_interval=0.002",
];

/// The last snapshot of the particles (every particle's centre, velocity,
/// angular velocity and force).
const LAST_SNAPSHOT: &str = "particles/particles_000040.vtp";

/// `cosim run` of the small scene on `ranks` DEM ranks; OpenMPI refuses to
/// start as root unless told (CI runs as root).
fn small_run(dir: &Path, ranks: usize, extra: &[&str]) -> Command {
    let n = ranks.to_string();
    let mut c = cosim(&[
        "run",
        "configs/sphere_drop_small.toml",
        "-o",
        dir.to_str().unwrap(),
        "--dem-ranks",
        &n,
    ]);
    // Waiting ranks yield the core: the machine runs more ranks (and other
    // work) than it has cores.
    c.args(extra)
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .env("OMPI_MCA_mpi_yield_when_idle", "1");
    c
}

fn run_short(ranks: usize) -> PathBuf {
    let dir = out_dir(&format!("dem-ranks-{ranks}"));
    let out = small_run(&dir, ranks, &SHORT).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        describe(&format!("{ranks} DEM ranks"), &out)
    );
    dir
}

/// The summary without what differs between identical runs.
fn comparable_summary(dir: &Path) -> serde_json::Value {
    let mut v = summary(dir);
    let map = v.as_object_mut().unwrap();
    map.remove("wall_time_s");
    map.remove("run_id");
    v
}

#[test]
fn two_and_four_ranks_give_the_single_process_results_bitwise() {
    let one = run_short(1);
    let csv = std::fs::read_to_string(one.join("bodies.csv")).unwrap();
    let particles = std::fs::read_to_string(one.join(LAST_SNAPSHOT)).unwrap();
    let impulse = common::metric(&summary(&one), "impulse_n_s");
    assert!(impulse != 0.0, "the sphere must load the bed");
    for ranks in [2, 4] {
        let dir = run_short(ranks);
        assert!(
            std::fs::read_to_string(dir.join("bodies.csv")).unwrap() == csv,
            "{ranks} ranks: bodies.csv differs from one DEM process"
        );
        assert!(
            std::fs::read_to_string(dir.join(LAST_SNAPSHOT)).unwrap() == particles,
            "{ranks} ranks: {LAST_SNAPSHOT} differs from one DEM process"
        );
        assert_eq!(
            comparable_summary(&dir),
            comparable_summary(&one),
            "{ranks} ranks: summary"
        );
        let log = std::fs::read_to_string(dir.join("dem.log")).unwrap();
        assert!(log.contains("600 particles"), "{ranks} ranks: {log}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
    std::fs::remove_dir_all(&one).unwrap();
}

/// Processes whose command line holds `dir` (the run's servers and
/// launcher), with the MPI rank of each where it has one.
fn processes_of(dir: &Path) -> Vec<(u32, Option<u32>)> {
    let key = dir.to_str().unwrap().as_bytes();
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
            continue;
        };
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        if !cmd.windows(key.len()).any(|w| w == key) || !common::alive(pid) {
            continue;
        }
        let rank = std::fs::read(e.path().join("environ"))
            .ok()
            .and_then(|env| {
                env.split(|&b| b == 0)
                    .filter_map(|v| std::str::from_utf8(v).ok())
                    .find_map(|v| v.strip_prefix("OMPI_COMM_WORLD_RANK=")?.parse().ok())
            });
        out.push((pid, rank));
    }
    out
}

#[test]
fn a_dead_rank_stops_the_run_naming_it_and_leaves_nothing_behind() {
    let dir = out_dir("dem-rank-killed");
    let mut child = small_run(&dir, 2, &[])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let until = Instant::now() + Duration::from_secs(120);
    // Once rows are recorded, every rank is stepping.
    let rows = || {
        std::fs::read_to_string(dir.join("bodies.csv"))
            .map(|t| t.lines().count())
            .unwrap_or(0)
    };
    while rows() < 20 {
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        assert!(Instant::now() < until, "the run did not start");
        std::thread::sleep(Duration::from_millis(5));
    }
    let log = std::fs::read_to_string(dir.join("run.log")).unwrap();
    let run_id = log
        .split("run_id=")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .unwrap()
        .to_string();
    let names = RunNames::from_run_id(&run_id).unwrap();
    let procs = processes_of(&dir);
    let (victim, _) = *procs
        .iter()
        .find(|(_, r)| *r == Some(1))
        .unwrap_or_else(|| panic!("no DEM rank 1 among {procs:?}"));
    assert!(Command::new("kill")
        .args(["-9", &victim.to_string()])
        .status()
        .unwrap()
        .success());
    let killed = Instant::now();
    while child.try_wait().unwrap().is_none() {
        assert!(
            killed.elapsed() < Duration::from_secs(30),
            "the run goes on 30 s after DEM rank 1 died"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let out = child.wait_with_output().unwrap();
    assert!(!out.status.success(), "{}", describe("killed rank", &out));
    let err = String::from_utf8_lossy(&out.stderr).to_lowercase();
    assert!(err.contains("dem"), "{}", describe("killed rank", &out));
    let dem_log = std::fs::read_to_string(dir.join("dem.log")).unwrap();
    assert!(
        dem_log.contains("rank 1"),
        "the DEM log must name the dead rank:\n{dem_log}"
    );
    let deadline = Instant::now() + Duration::from_secs(10);
    while !processes_of(&dir).is_empty() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(processes_of(&dir), vec![], "processes of the run are left");
    assert_eq!(
        remaining_files(&names),
        Vec::<PathBuf>::new(),
        "shared memory of the run is left"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
