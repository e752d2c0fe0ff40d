//! Scratch folders of servers whose `cosim` died without removing them.
//!
//! Each server gets a private scratch folder in the system temporary folder
//! (`cosim-{role}-scratch-{pid}-XXXXXX`, `pid` the orchestrator's process id),
//! removed when the server has exited. A `cosim` killed by SIGKILL removes
//! nothing; the next run removes the folders whose orchestrator is gone and
//! that belong to this user.

use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

/// Prefix of a server's scratch folder name for `role`, made by this process.
pub fn prefix(role: impl std::fmt::Display) -> String {
    format!("cosim-{role}-scratch-{}-", std::process::id())
}

/// The orchestrator process id in a scratch folder's name, if it is one.
fn owner_pid(name: &str) -> Option<u32> {
    let rest = name.strip_prefix("cosim-")?;
    let (_, after) = rest.split_once("-scratch-")?;
    let (pid, suffix) = after.split_once('-')?;
    (!suffix.is_empty()).then_some(())?;
    pid.parse().ok()
}

/// Removes the scratch folders in `temp` whose orchestrator no longer runs
/// and that this user owns; returns the folders removed.
pub fn remove_stale_scratch(temp: &Path) -> Vec<PathBuf> {
    let uid = rustix::process::getuid().as_raw();
    let Ok(entries) = std::fs::read_dir(temp) else {
        return Vec::new();
    };
    let mut removed = Vec::new();
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = name.to_str().and_then(owner_pid) else {
            continue;
        };
        let path = entry.path();
        let Ok(meta) = std::fs::symlink_metadata(&path) else {
            continue;
        };
        if !meta.is_dir() || meta.uid() != uid || Path::new(&format!("/proc/{pid}")).exists() {
            continue;
        }
        if std::fs::remove_dir_all(&path).is_ok() {
            removed.push(path);
        }
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_with_a_pid_are_recognised_and_others_are_not() {
        assert_eq!(owner_pid("cosim-dem-scratch-4242-a1B2c3"), Some(4242));
        assert_eq!(owner_pid("cosim-multibody-scratch-7-x"), Some(7));
        assert_eq!(owner_pid("cosim-dem-scratch-a1B2c3"), None);
        assert_eq!(owner_pid("cosim-dem-scratch-4242-"), None);
        assert_eq!(owner_pid("other-dem-scratch-4242-x"), None);
    }

    #[test]
    fn folders_of_dead_orchestrators_go_and_live_ones_stay() {
        let temp = tempfile::tempdir().unwrap();
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let stale = temp.path().join(format!("cosim-dem-scratch-{dead}-abc123"));
        let live = temp.path().join(format!("{}abc123", prefix("dem")));
        let unrelated = temp.path().join("cosim-dem-scratch-notes");
        for d in [&stale, &live, &unrelated] {
            std::fs::create_dir(d).unwrap();
        }
        std::fs::write(stale.join("fmu.so"), b"x").unwrap();
        assert_eq!(remove_stale_scratch(temp.path()), vec![stale.clone()]);
        assert!(!stale.exists() && live.exists() && unrelated.exists());
    }
}
