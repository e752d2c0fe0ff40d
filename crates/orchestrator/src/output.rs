//! The run's output folder: time histories written line by line in whole
//! lines, so a run that dies keeps every completed step readable, and cut
//! back to a checkpoint's length when a run resumes.

use std::fs::File;
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// A CSV file written one whole line per `write`.
pub struct CsvWriter {
    file: File,
    line: Vec<u8>,
    /// Bytes in the file.
    written: u64,
}

impl CsvWriter {
    pub fn create(path: &Path, header: &[String]) -> std::io::Result<Self> {
        let mut file = File::create(path)?;
        let line = format!("{}\n", header.join(","));
        file.write_all(line.as_bytes())?;
        Ok(Self {
            file,
            line: Vec::with_capacity(4096),
            written: line.len() as u64,
        })
    }

    /// Reopens a file written up to a checkpoint: cuts it to its first
    /// `bytes` bytes (rows written after the checkpoint go) and appends
    /// from there.
    pub fn resume(path: &Path, bytes: u64) -> std::io::Result<Self> {
        let mut file = std::fs::OpenOptions::new().write(true).open(path)?;
        let len = file.metadata()?.len();
        if len < bytes {
            return Err(std::io::Error::other(format!(
                "{} holds {len} bytes, fewer than the {bytes} it had at the checkpoint",
                path.display()
            )));
        }
        file.set_len(bytes)?;
        file.seek(SeekFrom::End(0))?;
        Ok(Self {
            file,
            line: Vec::with_capacity(4096),
            written: bytes,
        })
    }

    /// Bytes in the file.
    pub fn bytes_written(&self) -> u64 {
        self.written
    }

    /// Appends one row of numbers. The line reaches the file (the kernel's
    /// page cache) before this returns, so even a SIGKILL of the orchestrator
    /// loses no recorded step. One `write` per row costs microseconds against
    /// coupling steps of a millisecond or more.
    pub fn row(&mut self, values: &[f64]) -> std::io::Result<()> {
        self.line.clear();
        for (i, v) in values.iter().enumerate() {
            if i > 0 {
                self.line.push(b',');
            }
            write!(self.line, "{v}")?;
        }
        self.line.push(b'\n');
        self.file.write_all(&self.line)?;
        self.written += self.line.len() as u64;
        Ok(())
    }

    /// Every row is already in the file; kept for callers that mark a point
    /// (a checkpoint) after which the file's length must be final.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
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
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
