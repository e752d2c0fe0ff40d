//! Whole-file outputs (`summary.json`, `impact.csv`, plots, tables) written
//! so that a reader, or a full disk, sees the old file or the new one and
//! never part of one: a temporary file in the same folder, fsync, rename
//! over the target, fsync of the folder.

use std::fs::File;
use std::path::{Path, PathBuf};

use crate::output::WriteError;

/// The temporary file that becomes `path`: hidden, in the same folder (a
/// rename is atomic only within one file system), and with the same
/// extension (plot backends choose the image format by it).
fn temporary(path: &Path) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match path.extension() {
        Some(ext) => format!(".{stem}.partial.{}", ext.to_string_lossy()),
        None => format!(".{stem}.partial"),
    };
    path.with_file_name(name)
}

/// Writes `bytes` as the whole of `path`.
pub fn write(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    write_with(path, |tmp| std::fs::write(tmp, bytes))
}

/// Replaces `path` by the file `fill` writes at the path it is given. When
/// `fill` or any step after it fails, `path` is left as it was and the
/// temporary file is removed.
pub fn write_with<E: std::fmt::Display>(
    path: &Path,
    fill: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), WriteError> {
    let tmp = temporary(path);
    let result = fill(&tmp)
        .map_err(|e| std::io::Error::other(e.to_string()))
        .and_then(|()| File::open(&tmp)?.sync_all())
        .and_then(|()| std::fs::rename(&tmp, path));
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(WriteError::new(path, e));
    }
    let folder = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    File::open(folder)
        .and_then(|d| d.sync_all())
        .map_err(|e| WriteError::new(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn folder(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("cosim-atomic-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_file_is_replaced_whole_and_no_temporary_file_is_left() {
        let dir = folder("replace");
        let p = dir.join("summary.json");
        write(&p, b"{\"old\": 1}\n").unwrap();
        write(&p, b"{\"new\": 2}\n").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "{\"new\": 2}\n");
        assert_eq!(names(&dir), ["summary.json"]);
        assert_eq!(
            temporary(&dir.join("curves.png")),
            dir.join(".curves.partial.png")
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_write_that_fails_part_way_leaves_the_old_file_and_names_the_target() {
        let dir = folder("fail");
        let p = dir.join("summary.json");
        write(&p, b"{\"status\": \"completed\"}\n").unwrap();
        // A writer that gets half of the file out before the disk is full.
        let err = write_with(&p, |tmp| {
            let mut f = File::create(tmp)?;
            f.write_all(b"{\"stat")?;
            Err(std::io::Error::from_raw_os_error(28))
        })
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("summary.json") && err.contains("os error 28"),
            "{err}"
        );
        assert_eq!(
            std::fs::read_to_string(&p).unwrap(),
            "{\"status\": \"completed\"}\n"
        );
        assert_eq!(names(&dir), ["summary.json"]);
        // A file that did not exist stays absent.
        let q = dir.join("impact.csv");
        assert!(write_with(&q, |_| Err("no room")).is_err());
        assert!(!q.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
