//! The clean-up of stale runs at the start of every run removes only runs
//! that are dead (bug: it took a starting run of another process for a dead
//! one, removed the static files of services that run had just opened, and
//! that run's orchestrator panicked inside iceoryx2 with "service … was
//! already registered" on its next open of such a service).

use cosim_protocol::cleanup::{remaining_files, remove_all, remove_stale_runs};
use cosim_protocol::node_counter::create_owner_only;
use cosim_protocol::RunNames;

/// A run that has made its first file (the node counter, made before its
/// first node) but whose node iceoryx2 does not list yet.
fn starting_run(names: &RunNames) {
    create_owner_only(&names.config()).expect("node counter");
    assert!(
        !remaining_files(names).is_empty(),
        "the node counter of {} exists",
        names.run_id
    );
}

#[test]
fn already_registered_panic_a_starting_run_is_not_removed_as_stale() {
    let names = RunNames::unique();
    starting_run(&names);
    let cleaned = remove_stale_runs();
    let left = remaining_files(&names);
    remove_all(&names);
    assert!(
        !cleaned.contains(&names.run_id),
        "the starting run {} was removed as stale",
        names.run_id
    );
    assert!(!left.is_empty(), "the starting run's files were removed");
}

#[test]
fn a_run_whose_creator_is_gone_and_has_no_node_is_removed() {
    let mut child = std::process::Command::new("true").spawn().expect("true");
    let pid = child.id();
    child.wait().expect("wait");
    let names = RunNames::from_run_id(&format!("{pid}x0x1")).unwrap();
    assert_eq!(names.creator_pid(), Some(pid));
    starting_run(&names);
    // Another run on the machine may clean it first: what counts is that
    // nothing of it is left.
    remove_stale_runs();
    let left = remaining_files(&names);
    remove_all(&names);
    assert_eq!(
        left,
        Vec::<std::path::PathBuf>::new(),
        "the dead run {} was kept",
        names.run_id
    );
}
