//! Taking an output folder for a command's whole life: an advisory lock, so
//! no two runs (or a run and `cosim resume`) write into one folder, and the
//! rule that a new run starts in an empty folder unless told to clear it.
//!
//! The lock is `flock(LOCK_EX | LOCK_NB)` on [`LOCK_FILE`] in the folder,
//! which holds the owner's pid. The kernel releases a flock when the last
//! descriptor of the open file goes, so a process that ends in any way
//! (SIGKILL included) leaves no stale lock, and the file itself stays (a
//! folder that holds only it counts as empty). Deleting it at exit would let
//! a process that had opened the old file lock that while a third locks a
//! new one; the only deletion here (of a lock file this process created for
//! a folder it then refuses) is safe because [`take`] checks, after
//! locking, that the path still names the file it locked. The descriptor is
//! close-on-exec: the servers a run spawns do not hold it.

use std::collections::HashSet;
use std::fs::{File, OpenOptions};
use std::io::{ErrorKind, Read, Write};
use std::os::fd::AsFd;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

use rustix::fs::{flock, FlockOperation};

/// The lock file in every output folder.
pub const LOCK_FILE: &str = ".cosim.lock";

/// A file a run wrote, by which `--overwrite` knows a folder is an output
/// folder (folders of runs from before the lock hold no [`LOCK_FILE`]).
const RUN_MARKER: &str = "scene.resolved.json";

/// What a command needs of the folder's contents.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Contents {
    /// A new run: the folder must be empty.
    Empty,
    /// A new run with `--overwrite`: an earlier output folder is cleared
    /// once the lock is held.
    Overwrite,
    /// `cosim resume`, or a sweep or study that reuses its folder: kept.
    Keep,
}

/// Why an output folder cannot be taken. Every variant names the folder.
#[derive(Debug, thiserror::Error)]
pub enum FolderError {
    #[error("output folder {} is in use by {}, which holds its lock {}; wait for that run to end or choose another folder", dir.display(), holder(*pid), dir.join(LOCK_FILE).display())]
    Busy { dir: PathBuf, pid: Option<u32> },
    #[error("output folder {} is not empty (it holds {first}{}); pass --overwrite to clear it first, or choose another folder", dir.display(), more(*others))]
    NotEmpty {
        dir: PathBuf,
        first: String,
        others: usize,
    },
    #[error("output folder {} holds {first}{} but no {} or {}, so it is not a cosim output folder: --overwrite clears only those; choose another folder", dir.display(), more(*others), LOCK_FILE, RUN_MARKER)]
    NotAnOutputFolder {
        dir: PathBuf,
        first: String,
        others: usize,
    },
    #[error("cannot lock output folder {}: {source}", path.display())]
    Lock {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot clear output folder {}: {source}", path.display())]
    Clear {
        path: PathBuf,
        source: std::io::Error,
    },
}

fn holder(pid: Option<u32>) -> String {
    match pid {
        Some(pid) => format!("cosim process {pid}"),
        None => "another cosim process".into(),
    }
}

fn more(others: usize) -> String {
    match others {
        0 => String::new(),
        n => format!(" and {n} more"),
    }
}

/// The held lock of an output folder; released when dropped or when the
/// process ends.
#[derive(Debug)]
pub struct FolderLock {
    _file: File,
}

/// Checks, changing nothing, that `dir` could be taken for `contents` now:
/// a run is refused at once, before it prepares anything, rather than after.
/// [`take`] checks again while holding the lock.
pub fn check(dir: &Path, contents: Contents) -> Result<(), FolderError> {
    let lock = dir.join(LOCK_FILE);
    let had_lock_file = match File::open(&lock) {
        Ok(mut file) => {
            if !try_lock(&file, &lock)? {
                return Err(FolderError::Busy {
                    dir: dir.to_path_buf(),
                    pid: recorded_pid(&mut file),
                });
            }
            true
        }
        Err(e) if e.kind() == ErrorKind::NotFound => false,
        Err(source) => return Err(FolderError::Lock { path: lock, source }),
    };
    match std::fs::read_dir(dir) {
        Ok(_) => check_contents(dir, contents, had_lock_file),
        Err(e) if e.kind() == ErrorKind::NotFound => Ok(()),
        Err(source) => Err(FolderError::Lock {
            path: dir.to_path_buf(),
            source,
        }),
    }
}

/// Creates `dir` if needed and locks it for this process's life, then
/// checks its contents (and clears it for [`Contents::Overwrite`]). Refused,
/// with nothing in the folder changed, when another process holds the lock.
pub fn take(dir: &Path, contents: Contents) -> Result<FolderLock, FolderError> {
    let lock_path = dir.join(LOCK_FILE);
    let io = |source| FolderError::Lock {
        path: lock_path.clone(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(|source| FolderError::Lock {
        path: dir.to_path_buf(),
        source,
    })?;
    let (mut file, created) = loop {
        let (mut file, created) = open_or_create(&lock_path).map_err(io)?;
        if !try_lock(&file, &lock_path)? {
            return Err(FolderError::Busy {
                dir: dir.to_path_buf(),
                pid: recorded_pid(&mut file),
            });
        }
        // A process refused this folder may have removed the file between
        // our open and our lock: then lock the file the path names now.
        if same_file(&file, &lock_path).map_err(io)? {
            break (file, created);
        }
    };
    if let Err(e) = check_contents(dir, contents, !created) {
        if created {
            let _ = std::fs::remove_file(&lock_path);
        }
        return Err(e);
    }
    file.set_len(0).map_err(io)?;
    file.write_all(format!("{}\n", std::process::id()).as_bytes())
        .map_err(io)?;
    if contents == Contents::Overwrite {
        clear(dir)?;
    }
    Ok(FolderLock { _file: file })
}

fn open_or_create(path: &Path) -> std::io::Result<(File, bool)> {
    match OpenOptions::new()
        .read(true)
        .write(true)
        .create_new(true)
        .open(path)
    {
        Ok(f) => Ok((f, true)),
        Err(e) if e.kind() == ErrorKind::AlreadyExists => {
            Ok((OpenOptions::new().read(true).write(true).open(path)?, false))
        }
        Err(e) => Err(e),
    }
}

/// `Ok(true)` when this process now holds the lock, `Ok(false)` when
/// another does.
fn try_lock(file: &File, path: &Path) -> Result<bool, FolderError> {
    match flock(file, FlockOperation::NonBlockingLockExclusive) {
        Ok(()) => Ok(true),
        Err(rustix::io::Errno::WOULDBLOCK) => Ok(false),
        Err(e) => Err(FolderError::Lock {
            path: path.to_path_buf(),
            source: e.into(),
        }),
    }
}

/// The pid the holder wrote into the lock file (none while it is writing it).
fn recorded_pid(file: &mut File) -> Option<u32> {
    let mut text = String::new();
    file.read_to_string(&mut text).ok()?;
    text.trim().parse().ok()
}

fn same_file(file: &File, path: &Path) -> std::io::Result<bool> {
    let open = file.metadata()?;
    match std::fs::metadata(path) {
        Ok(now) => Ok(now.dev() == open.dev() && now.ino() == open.ino()),
        Err(e) if e.kind() == ErrorKind::NotFound => Ok(false),
        Err(e) => Err(e),
    }
}

/// The variable that names the file a run's console goes to when it is
/// not its stdout or stderr (a sweep pipes each variant's console through
/// a capped log, `DIR/console.log`).
pub const CONSOLE_LOG_ENV: &str = "COSIM_CONSOLE_LOG";

/// The folder of a command that runs child runs (a sweep, a study, an
/// ensemble): the one `-o` named, else a new `runs/<name>-…/`, locked for
/// the command's life; the children's folders in it are the command's to
/// replace. Err holds the message to print and the exit code.
pub fn take_for_children(
    output: Option<PathBuf>,
    name: &str,
) -> Result<(PathBuf, FolderLock), std::process::ExitCode> {
    let dir = crate::output::chosen_or_new(output, name).map_err(|e| {
        eprintln!("error: cannot create an output folder under runs/: {e}");
        std::process::ExitCode::from(2)
    })?;
    let lock = take(&dir, Contents::Keep).map_err(|e| {
        eprintln!("error: {e}");
        std::process::ExitCode::from(2)
    })?;
    Ok((dir, lock))
}

/// Device and inode of this process's console files: its stdout and stderr
/// where they are files, and the file [`CONSOLE_LOG_ENV`] names. A run's
/// console written into its own folder (`cosim run ... -o out 2>
/// out/console.log`, or a sweep's capped `console.log`) is neither counted
/// as content nor cleared.
fn console_files() -> HashSet<(u64, u64)> {
    let id = |fd: std::os::fd::BorrowedFd<'_>| {
        let m = File::from(fd.try_clone_to_owned().ok()?).metadata().ok()?;
        m.is_file().then(|| (m.dev(), m.ino()))
    };
    let named = std::env::var_os(CONSOLE_LOG_ENV)
        .and_then(|p| std::fs::metadata(p).ok())
        .filter(|m| m.is_file())
        .map(|m| (m.dev(), m.ino()));
    [
        id(std::io::stdout().as_fd()),
        id(std::io::stderr().as_fd()),
        named,
    ]
    .into_iter()
    .flatten()
    .collect()
}

/// The folder's entries other than the lock file and the console files.
fn contents_of(dir: &Path) -> std::io::Result<Vec<std::fs::DirEntry>> {
    let console = console_files();
    let mut entries = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        if entry.file_name() == LOCK_FILE {
            continue;
        }
        let m = entry.metadata()?;
        if m.is_file() && console.contains(&(m.dev(), m.ino())) {
            continue;
        }
        entries.push(entry);
    }
    entries.sort_by_key(|e| e.file_name());
    Ok(entries)
}

/// `had_lock_file`: the folder held a [`LOCK_FILE`] before this process
/// looked, so a run wrote it.
fn check_contents(dir: &Path, contents: Contents, had_lock_file: bool) -> Result<(), FolderError> {
    if contents == Contents::Keep {
        return Ok(());
    }
    let entries = contents_of(dir).map_err(|source| FolderError::Lock {
        path: dir.to_path_buf(),
        source,
    })?;
    let Some(first) = entries.first() else {
        return Ok(());
    };
    let first = first.file_name().to_string_lossy().into_owned();
    let others = entries.len() - 1;
    let dir = dir.to_path_buf();
    match contents {
        Contents::Empty => Err(FolderError::NotEmpty { dir, first, others }),
        Contents::Overwrite if !had_lock_file && !dir.join(RUN_MARKER).is_file() => {
            Err(FolderError::NotAnOutputFolder { dir, first, others })
        }
        _ => Ok(()),
    }
}

/// Removes every entry of a locked folder but the lock and console files;
/// links are removed, never followed.
fn clear(dir: &Path) -> Result<(), FolderError> {
    let entries = contents_of(dir).map_err(|source| FolderError::Clear {
        path: dir.to_path_buf(),
        source,
    })?;
    for entry in entries {
        let path = entry.path();
        let removed = match entry.file_type() {
            Ok(t) if t.is_dir() => std::fs::remove_dir_all(&path),
            Ok(_) => std::fs::remove_file(&path),
            Err(e) => Err(e),
        };
        removed.map_err(|source| FolderError::Clear { path, source })?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fresh(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("cosim-folder-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_held_folder_is_refused_naming_the_holder_and_left_as_it_was() {
        let dir = fresh("held");
        let _held = take(&dir, Contents::Empty).unwrap();
        let lock = std::fs::read(dir.join(LOCK_FILE)).unwrap();
        // A second open file description of the same lock file conflicts
        // with the first even within one process.
        for contents in [Contents::Empty, Contents::Overwrite, Contents::Keep] {
            let err = take(&dir, contents).unwrap_err().to_string();
            let pid = format!("cosim process {}", std::process::id());
            assert!(
                err.contains(&pid) && err.contains(dir.to_str().unwrap()),
                "{err}"
            );
            let err = check(&dir, contents).unwrap_err().to_string();
            assert!(err.contains(&pid), "{err}");
        }
        assert_eq!(std::fs::read(dir.join(LOCK_FILE)).unwrap(), lock);
        drop(_held);
        take(&dir, Contents::Keep).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_new_run_needs_an_empty_folder_and_overwrite_clears_an_output_folder() {
        let dir = fresh("contents");
        drop(take(&dir, Contents::Empty).unwrap());
        // Only the lock file of an earlier run: empty.
        drop(take(&dir, Contents::Empty).unwrap());
        std::fs::write(dir.join("stray.txt"), "old").unwrap();
        std::fs::create_dir_all(dir.join("checkpoints/step-1")).unwrap();
        let err = check(&dir, Contents::Empty).unwrap_err().to_string();
        assert!(
            err.contains("checkpoints and 1 more") && err.contains("--overwrite"),
            "{err}"
        );
        let err = take(&dir, Contents::Empty).unwrap_err().to_string();
        assert!(err.contains("not empty"), "{err}");
        assert!(dir.join("stray.txt").is_file());
        drop(take(&dir, Contents::Keep).unwrap());
        drop(take(&dir, Contents::Overwrite).unwrap());
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(left, vec![std::ffi::OsString::from(LOCK_FILE)]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn overwrite_refuses_a_folder_no_run_wrote_and_a_refusal_leaves_no_lock_file() {
        let dir = fresh("foreign");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("thesis.tex"), "keep me").unwrap();
        let err = take(&dir, Contents::Overwrite).unwrap_err().to_string();
        assert!(err.contains("not a cosim output folder"), "{err}");
        let err = take(&dir, Contents::Empty).unwrap_err().to_string();
        assert!(err.contains("thesis.tex"), "{err}");
        assert!(!dir.join(LOCK_FILE).exists());
        assert_eq!(
            std::fs::read_to_string(dir.join("thesis.tex")).unwrap(),
            "keep me"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
