//! Another local user racing a run's creation of its shared memory never
//! opens a file of the run (issue: the node-counter segment was 0666 for a
//! moment, long enough for a polling user to keep a descriptor to it).
//!
//! Needs root, to act as the second user (`nobody`) on one thread; without
//! root the test says so and passes without racing.

use std::fs::OpenOptions;
use std::os::unix::fs::PermissionsExt;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use cosim_protocol::cleanup::{remaining_files, remove_all};
use cosim_protocol::names::Party;
use cosim_protocol::transport::{Endpoint, Wait};
use cosim_protocol::*;
use rustix::process::{Gid, Uid};

/// `nobody` on Debian.
const NOBODY: u32 = 65534;

/// Opens (read–write, then read-only) every file of the run it can list,
/// retrying each known file in a tight loop between listings, until `stop`;
/// returns what it opened.
fn race(names: RunNames, stop: Arc<AtomicBool>, ready: Arc<AtomicBool>) -> Vec<PathBuf> {
    // Per-thread credentials (the raw system calls): the other threads of
    // the test process stay root.
    rustix::thread::set_thread_res_gid(
        Gid::from_raw(NOBODY),
        Gid::from_raw(NOBODY),
        Gid::from_raw(NOBODY),
    )
    .expect("setresgid");
    rustix::thread::set_thread_res_uid(
        Uid::from_raw(NOBODY),
        Uid::from_raw(NOBODY),
        Uid::from_raw(NOBODY),
    )
    .expect("setresuid");
    ready.store(true, Ordering::SeqCst);
    let mut opened = Vec::new();
    while !stop.load(Ordering::SeqCst) {
        let files = remaining_files(&names);
        for _ in 0..200 {
            for f in &files {
                let rw = OpenOptions::new().read(true).write(true).open(f);
                let ro = OpenOptions::new().read(true).open(f);
                if rw.is_ok() || ro.is_ok() {
                    opened.push(f.clone());
                }
            }
        }
    }
    opened
}

#[test]
fn another_user_never_opens_a_file_of_the_run() {
    if !rustix::process::geteuid().is_root() {
        eprintln!("skipped: acting as a second user needs root");
        return;
    }
    let mut raced = 0;
    for _ in 0..10 {
        let names = RunNames::unique();
        let stop = Arc::new(AtomicBool::new(false));
        let ready = Arc::new(AtomicBool::new(false));
        let attacker = {
            let (names, stop, ready) = (names.clone(), stop.clone(), ready.clone());
            std::thread::spawn(move || race(names, stop, ready))
        };
        let deadline = Instant::now() + Duration::from_secs(5);
        while !ready.load(Ordering::SeqCst) {
            assert!(Instant::now() < deadline, "the racing thread did not start");
            std::thread::yield_now();
        }
        {
            let orch = Endpoint::open(&names, Party::Orchestrator).unwrap();
            let dem = Endpoint::open(&names, Party::Server(Role::Dem)).unwrap();
            let _orch_inbox = orch.inbox(Party::Orchestrator, Wait::Block).unwrap();
            let _dem_inbox = dem.inbox(Party::Server(Role::Dem), Wait::Block).unwrap();
            let _cmd_in = dem.control_in(&names.command(Role::Dem)).unwrap();
            let _cmd_out = orch
                .control_out(&names.command(Role::Dem), Party::Server(Role::Dem))
                .unwrap();
            let _poses_in = dem.data_in::<BodyPose>(&names.poses(), 2).unwrap();
            let _poses_out = orch
                .data_out::<BodyPose>(&names.poses(), 2, &[Party::Server(Role::Dem)])
                .unwrap();
            let files = remaining_files(&names);
            // One node-counter segment: the one made owner-only, which
            // iceoryx2 then opened (a second would mean another name).
            let counters = files
                .iter()
                .filter(|f| f.to_string_lossy().ends_with(".global_mgmt"))
                .count();
            assert_eq!(counters, 1, "{files:?}");
            for f in &files {
                let mode = std::fs::metadata(f).unwrap().permissions().mode();
                assert_eq!(mode & 0o077, 0, "{} has mode {:o}", f.display(), mode);
            }
            raced += files.len();
            std::thread::sleep(Duration::from_millis(20));
        }
        stop.store(true, Ordering::SeqCst);
        let opened = attacker.join().unwrap();
        remove_all(&names);
        assert!(
            opened.is_empty(),
            "another user opened files of the run: {opened:?}"
        );
    }
    assert!(raced > 0);
}
