//! Removal of a run's iceoryx2 resources, and keeping them owner-only.
//!
//! A process killed with SIGKILL leaves its node and port files behind. The
//! orchestrator removes the resources of dead nodes of its run through
//! iceoryx2, then, once every process of the run is gone, deletes any file
//! still carrying the run's prefix (the prefix is unique to the run, so
//! nothing of another run is touched) and the run's node directories.
//!
//! iceoryx2 0.10 names every file of a run with the run's prefix, except the
//! directory of each node (`<root>/nodes/<node id>/`, named by the node id
//! alone). A node directory belongs to the run when it holds a file with the
//! run's prefix or when the run's monitor file of that node
//! (`<root>/nodes/<prefix><node id>.node_monitor…`) exists.

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

use iceoryx2::prelude::*;

use crate::names::{RunNames, PREFIX_STEM};

/// Folders where iceoryx2 keeps resource files on Linux.
fn roots(names: &RunNames) -> Vec<PathBuf> {
    let config = names.config();
    vec![
        PathBuf::from(String::from_utf8_lossy(config.global.root_path().as_bytes()).into_owned()),
        PathBuf::from("/dev/shm"),
    ]
}

/// The folder holding the node monitors and one directory per node.
fn node_dir(names: &RunNames) -> PathBuf {
    let config = names.config();
    PathBuf::from(String::from_utf8_lossy(config.global.node_dir().as_bytes()).into_owned())
}

/// Removes the stale resources of every dead node of the run; returns how many
/// nodes were cleaned.
pub fn remove_dead_nodes(names: &RunNames) -> usize {
    let config = names.config();
    let mut cleaned = 0;
    let _ = Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}

fn visit(dir: &Path, prefix: &str, out: &mut Vec<PathBuf>, depth: usize) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if name.starts_with(prefix) {
            out.push(path);
        } else if depth < 4 && entry.file_type().is_ok_and(|t| t.is_dir()) {
            visit(&path, prefix, out, depth + 1);
        }
    }
}

/// The node directories of the run (named by node id, without the prefix).
pub fn node_directories(names: &RunNames) -> Vec<PathBuf> {
    let prefix = names.prefix();
    let nodes = node_dir(names);
    let entries_of = |dir: &Path| -> Vec<String> {
        std::fs::read_dir(dir)
            .map(|it| {
                it.flatten()
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default()
    };
    let entries = entries_of(&nodes);
    // Node ids with a monitor file of this run: `<prefix><id>.node_monitor…`.
    let monitored: Vec<&str> = entries
        .iter()
        .filter_map(|n| n.strip_prefix(prefix.as_str())?.split('.').next())
        .collect();
    let mut out: Vec<PathBuf> = entries
        .iter()
        .filter(|n| !n.starts_with(&prefix))
        .map(|n| (n, nodes.join(n)))
        .filter(|(_, p)| p.is_dir())
        .filter(|(n, p)| {
            monitored.contains(&n.as_str()) || entries_of(p).iter().any(|f| f.starts_with(&prefix))
        })
        .map(|(_, p)| p)
        .collect();
    out.sort();
    out
}

/// Every file of the run still present, and the run's node directories.
pub fn remaining_files(names: &RunNames) -> Vec<PathBuf> {
    let prefix = names.prefix();
    let mut out = node_directories(names);
    for root in roots(names) {
        visit(&root, &prefix, &mut out, 0);
    }
    out.sort();
    out.dedup();
    out
}

/// Deletes every remaining file of the run, then its emptied node
/// directories. Call only when no process of the run is alive.
pub fn remove_all(names: &RunNames) -> usize {
    let prefix = names.prefix();
    // iceoryx2's own clean-up of a dead node may take the monitor file that
    // ties a node directory to the run, so the directories are listed first.
    let mut paths = node_directories(names);
    remove_dead_nodes(names);
    paths.extend(remaining_files(names));
    paths.sort();
    paths.dedup();
    // Reverse order: a directory's files before the directory itself.
    paths
        .iter()
        .rev()
        .filter(|p| {
            let own = p
                .file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(&prefix));
            if own {
                std::fs::remove_file(p).is_ok() || std::fs::remove_dir_all(p).is_ok()
            } else {
                std::fs::remove_dir(p).is_ok()
            }
        })
        .count()
}

/// Removes group and other permission bits from every resource of the run
/// (files and node directories); returns how many were changed.
///
/// iceoryx2 0.10 creates its files owner-only (0600, 0400) but gives the
/// global management segment `/dev/shm/<prefix>…global_mgmt` mode 0666 and
/// node directories 0750, and sets those modes explicitly after creation, so a
/// umask does not change them: each party calls this once its node exists.
pub fn restrict_to_owner(names: &RunNames) -> std::io::Result<usize> {
    let mut changed = 0;
    for path in remaining_files(names) {
        let meta = match std::fs::symlink_metadata(&path) {
            Ok(m) => m,
            // Removed meanwhile (a port or node went away): nothing to protect.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => return Err(e),
        };
        let mode = meta.permissions().mode() & 0o7777;
        if mode & 0o077 != 0 {
            match std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode & 0o700)) {
                Ok(()) => changed += 1,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => {
                    return Err(std::io::Error::new(
                        e.kind(),
                        format!("cannot make {} owner-only: {e}", path.display()),
                    ))
                }
            }
        }
    }
    Ok(changed)
}

/// Run ids of every cosim run with resource files on this machine.
pub fn runs_with_resources() -> Vec<String> {
    let mut out = Vec::new();
    let probe = RunNames { run_id: "0".into() };
    for root in roots(&probe) {
        visit(&root, PREFIX_STEM, &mut out, 0);
    }
    let mut ids: Vec<String> = out
        .iter()
        .filter_map(|p| {
            let name = p.file_name()?.to_string_lossy().into_owned();
            let rest = name.strip_prefix(PREFIX_STEM)?;
            Some(rest.split('_').next()?.to_string())
        })
        .collect();
    ids.sort();
    ids.dedup();
    ids
}

/// Whether the process that made the run id (see [`RunNames::creator_pid`])
/// still exists; a recycled process id only delays a clean-up.
fn creator_alive(names: &RunNames) -> bool {
    names
        .creator_pid()
        .is_some_and(|pid| Path::new(&format!("/proc/{pid}")).exists())
}

/// Whether a node of the run is alive, or cannot be told dead: one that
/// is still starting is listed as absent, so this alone does not make a
/// run stale.
fn any_node_alive(names: &RunNames) -> bool {
    let mut alive = false;
    let listed = Node::<ipc::Service>::list(&names.config(), |state| {
        if matches!(
            state,
            NodeState::Alive(_) | NodeState::Inaccessible(_) | NodeState::Undefined(_)
        ) {
            alive = true;
        }
        CallbackProgression::Continue
    });
    alive || listed.is_err()
}

/// Removes the resources of earlier runs whose nodes are all dead and whose
/// creating process is gone (a killed run's leftovers); live runs are left
/// alone. Returns the run ids cleaned.
///
/// A run that is starting has files (its node counter, its first node's
/// monitor) before iceoryx2 lists any of its nodes as alive; removing them
/// then took the static files of services its node had opened meanwhile,
/// and the node's next `open_or_create` of such a service created it anew
/// and panicked inside iceoryx2 ("service … was already registered"). The
/// creator's process id, part of every run id, tells such a run from a
/// dead one.
pub fn remove_stale_runs() -> Vec<String> {
    let mut cleaned = Vec::new();
    for id in runs_with_resources() {
        let Ok(names) = RunNames::from_run_id(&id) else {
            continue;
        };
        if !creator_alive(&names) && !any_node_alive(&names) {
            remove_all(&names);
            cleaned.push(id);
        }
    }
    cleaned
}
