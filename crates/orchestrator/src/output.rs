//! The run's output folder: time histories written line by line in whole
//! lines, so a run that dies keeps every completed step readable, and cut
//! back to a checkpoint's length when a run resumes.

use std::fs::File;
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Why an output file could not be written; names the file and the OS error.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("cannot write {}: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {}: {source}; cutting it back to its last whole line ({len} bytes) failed too: {cut}", path.display())]
    Cut {
        path: PathBuf,
        source: std::io::Error,
        len: u64,
        cut: std::io::Error,
    },
}

impl WriteError {
    pub fn new(path: &Path, source: std::io::Error) -> Self {
        Self::Write {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Where a [`CsvWriter`] writes: a file (or, in tests, a writer that fails).
pub trait Sink: Write {
    /// Cuts the sink to its first `len` bytes and goes on writing there.
    fn cut_to(&mut self, len: u64) -> std::io::Result<()>;
}

impl Sink for File {
    fn cut_to(&mut self, len: u64) -> std::io::Result<()> {
        self.set_len(len)?;
        self.seek(SeekFrom::Start(len))?;
        Ok(())
    }
}

/// A CSV file written one whole line per `write`. A line that cannot be
/// written whole (a full disk) is cut off again, so the file always ends
/// with a whole line.
pub struct CsvWriter<S: Sink = File> {
    sink: S,
    /// The file, for messages.
    path: PathBuf,
    line: Vec<u8>,
    /// Bytes in the file.
    written: u64,
}

impl CsvWriter {
    /// A new file holding the header; removed again if the header cannot
    /// be written.
    pub fn create(path: &Path, header: &[String]) -> Result<Self, WriteError> {
        let file = File::create(path).map_err(|e| WriteError::new(path, e))?;
        let w = Self::start(file, path, header);
        if w.is_err() {
            let _ = std::fs::remove_file(path);
        }
        w
    }

    /// Reopens a file written up to a checkpoint: cuts it to its first
    /// `bytes` bytes (rows written after the checkpoint go) and appends
    /// from there.
    pub fn resume(path: &Path, bytes: u64) -> Result<Self, WriteError> {
        let io = |e| WriteError::new(path, e);
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(io)?;
        let len = file.metadata().map_err(io)?.len();
        if len < bytes {
            return Err(io(std::io::Error::other(format!(
                "it holds {len} bytes, fewer than the {bytes} it had at the checkpoint"
            ))));
        }
        file.cut_to(bytes).map_err(io)?;
        Ok(Self {
            sink: file,
            path: path.to_path_buf(),
            line: Vec::with_capacity(4096),
            written: bytes,
        })
    }
}

impl<S: Sink> CsvWriter<S> {
    /// Writes the header line into an empty `sink`; `path` names it in errors.
    pub fn start(sink: S, path: &Path, header: &[String]) -> Result<Self, WriteError> {
        let mut w = Self {
            sink,
            path: path.to_path_buf(),
            line: Vec::with_capacity(4096),
            written: 0,
        };
        w.line.extend_from_slice(header.join(",").as_bytes());
        w.line.push(b'\n');
        w.append_line()?;
        Ok(w)
    }

    /// Bytes in the file.
    pub fn bytes_written(&self) -> u64 {
        self.written
    }

    /// Appends one row of numbers. The line reaches the file (the kernel's
    /// page cache) before this returns, so even a SIGKILL of the orchestrator
    /// loses no recorded step. One `write` per row costs microseconds against
    /// coupling steps of a millisecond or more.
    pub fn row(&mut self, values: &[f64]) -> Result<(), WriteError> {
        self.line.clear();
        for (i, v) in values.iter().enumerate() {
            if i > 0 {
                self.line.push(b',');
            }
            write!(self.line, "{v}").expect("writing into a Vec cannot fail");
        }
        self.line.push(b'\n');
        self.append_line()
    }

    /// Writes `self.line`; on an error, whatever part of it reached the
    /// file is cut off again.
    fn append_line(&mut self) -> Result<(), WriteError> {
        if let Err(source) = self.sink.write_all(&self.line) {
            let len = self.written;
            return Err(match self.sink.cut_to(len) {
                Ok(()) => WriteError::new(&self.path, source),
                Err(cut) => WriteError::Cut {
                    path: self.path.clone(),
                    source,
                    len,
                    cut,
                },
            });
        }
        self.written += self.line.len() as u64;
        Ok(())
    }

    /// Every row is already in the file; kept for callers that mark a point
    /// (a checkpoint) after which the file's length must be final.
    pub fn flush(&mut self) -> Result<(), WriteError> {
        self.sink
            .flush()
            .map_err(|e| WriteError::new(&self.path, e))
    }
}

/// Default output folder: `runs/<scene>-<UTC timestamp>`.
pub fn default_dir(scene_name: &str) -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (d, s) = (secs / 86400, secs % 86400);
    let (y, m, day) = civil_from_days(d as i64);
    PathBuf::from("runs").join(format!(
        "{scene_name}-{y:04}{m:02}{day:02}-{:02}{:02}{:02}",
        s / 3600,
        (s / 60) % 60,
        s % 60
    ))
}

/// The folder `-o` named, else a new default one for `name` ([`default_dir`],
/// [`new_folder`]).
pub fn chosen_or_new(output: Option<PathBuf>, name: &str) -> std::io::Result<PathBuf> {
    match output {
        Some(dir) => Ok(dir),
        None => new_folder(&default_dir(name)),
    }
}

/// Creates a folder that did not exist: `base`, else `base-2`, `base-3`, ...
/// (two runs of one scene started within the same second get their own).
pub fn new_folder(base: &Path) -> std::io::Result<PathBuf> {
    if let Some(parent) = base.parent() {
        std::fs::create_dir_all(parent)?;
    }
    let mut n = 1u32;
    loop {
        let dir = if n == 1 {
            base.to_path_buf()
        } else {
            let mut name = base.as_os_str().to_owned();
            name.push(format!("-{n}"));
            PathBuf::from(name)
        };
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && n < 10_000 => n += 1,
            Err(e) => return Err(e),
        }
    }
}

/// Gregorian date of a day count since 1970-01-01 (Howard Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (if m <= 2 { y + 1 } else { y }, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_follow_the_gregorian_calendar() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(20_801), (2026, 12, 14));
        assert_eq!(civil_from_days(11_016), (2000, 2, 29));
    }

    #[test]
    fn a_new_folder_never_reuses_an_existing_one() {
        let base = std::env::temp_dir().join(format!("cosim-new-{}/run", std::process::id()));
        let _ = std::fs::remove_dir_all(base.parent().unwrap());
        assert_eq!(new_folder(&base).unwrap(), base);
        let second = new_folder(&base).unwrap();
        assert_eq!(second.file_name().unwrap(), "run-2");
        std::fs::remove_dir_all(base.parent().unwrap()).unwrap();
    }

    #[test]
    fn rows_reach_the_file_as_whole_lines() {
        let dir = std::env::temp_dir().join(format!("cosim-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.csv");
        {
            let mut w = CsvWriter::create(&p, &["t".into(), "x".into()]).unwrap();
            w.row(&[0.0, 1.5]).unwrap();
            w.row(&[0.1, -2.0]).unwrap();
        }
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "t,x\n0,1.5\n0.1,-2\n");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_resumed_file_is_cut_to_the_checkpoint_and_appended_to() {
        let dir = std::env::temp_dir().join(format!("cosim-csv-resume-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.csv");
        let mark = {
            let mut w = CsvWriter::create(&p, &["t".into()]).unwrap();
            w.row(&[1.0]).unwrap();
            w.flush().unwrap();
            let mark = w.bytes_written();
            w.row(&[2.0]).unwrap();
            mark
        };
        assert_eq!(mark, 4);
        {
            let mut w = CsvWriter::resume(&p, mark).unwrap();
            w.row(&[3.0]).unwrap();
            w.flush().unwrap();
            assert_eq!(w.bytes_written(), 6);
        }
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "t\n1\n3\n");
        let err = CsvWriter::resume(&p, 7).err().unwrap().to_string();
        assert!(err.contains("6 bytes") && err.contains("7"), "{err}");
        assert!(err.contains("a.csv"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A disk that fills after `room` bytes: writes what fits, then fails
    /// with ENOSPC, as `write(2)` does.
    struct FillingDisk {
        bytes: Vec<u8>,
        room: usize,
    }

    impl Write for FillingDisk {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            let n = buf.len().min(self.room - self.bytes.len());
            if n == 0 {
                return Err(std::io::Error::from_raw_os_error(28));
            }
            self.bytes.extend_from_slice(&buf[..n]);
            Ok(n)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl Sink for FillingDisk {
        fn cut_to(&mut self, len: u64) -> std::io::Result<()> {
            self.bytes.truncate(len as usize);
            Ok(())
        }
    }

    impl Sink for &mut FillingDisk {
        fn cut_to(&mut self, len: u64) -> std::io::Result<()> {
            (**self).cut_to(len)
        }
    }

    #[test]
    fn a_row_that_does_not_fit_is_cut_off_and_named_with_the_os_error() {
        // Room for the header, one row and half of the next.
        let disk = FillingDisk {
            bytes: Vec::new(),
            room: "t,x\n0,1.5\n0.1,".len(),
        };
        let path = Path::new("/run/out/bodies.csv");
        let mut w = CsvWriter::start(disk, path, &["t".into(), "x".into()]).unwrap();
        w.row(&[0.0, 1.5]).unwrap();
        let err = w.row(&[0.1, -2.0]).unwrap_err().to_string();
        assert!(err.contains("/run/out/bodies.csv"), "{err}");
        assert!(err.contains("os error 28"), "{err}");
        assert_eq!(w.bytes_written(), 10);
        assert_eq!(String::from_utf8_lossy(&w.sink.bytes), "t,x\n0,1.5\n");
        // A header that does not fit leaves nothing.
        let mut disk = FillingDisk {
            bytes: Vec::new(),
            room: 2,
        };
        let Err(err) = CsvWriter::start(&mut disk, path, &["t".into(), "x".into()]) else {
            panic!("a header that does not fit was accepted");
        };
        assert!(err.to_string().contains("bodies.csv"), "{err}");
        assert!(disk.bytes.is_empty());
    }
}
