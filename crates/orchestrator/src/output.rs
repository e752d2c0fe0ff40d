//! The run's output folder: time histories written line by line in whole
//! lines, so a run that dies keeps every completed step readable.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// A CSV file written one whole line per `write`.
pub struct CsvWriter {
    file: File,
    line: Vec<u8>,
}

impl CsvWriter {
    pub fn create(path: &Path, header: &[String]) -> std::io::Result<Self> {
        let mut file = File::create(path)?;
        file.write_all(format!("{}\n", header.join(",")).as_bytes())?;
        Ok(Self {
            file,
            line: Vec::with_capacity(4096),
        })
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
        self.file.write_all(&self.line)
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
}
