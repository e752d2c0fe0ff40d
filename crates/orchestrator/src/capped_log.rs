//! A child process's console output in a log file of bounded size.
//!
//! The child (a solver server, or a sweep's `cosim run`) writes its stdout
//! and stderr into one pipe. A pump process, `cosim log-pump`, reads that
//! pipe continuously and writes the log: the first [`HEAD_BYTES`] of the
//! output as they come, then only the last [`TAIL_BYTES`], held in memory
//! and written behind the head (every [`TAIL_FLUSH`] while the output goes
//! on, and once more at its end). When bytes between the two had to be
//! dropped, one line between them says how many. So a log grows by at most
//! `HEAD_BYTES + TAIL_BYTES` plus that line per session (a resumed run
//! appends its own session).
//!
//! The pump never stops reading, whatever the file does (a full disk drops
//! the rest with a warning on the console), so it never holds the child
//! up. It is a process of its own, in its own process group, rather than a
//! thread of the orchestrator: a server whose orchestrator died (SIGKILL)
//! still gets its last words, and the tail, into its log. It ends when
//! every process holding the pipe's write end has exited.

use std::collections::VecDeque;
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::os::fd::AsFd;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

/// Bytes of a session's output kept from its start \[bytes\].
pub const HEAD_BYTES: usize = 1 << 20;
/// Bytes of a session's output kept from its end \[bytes\].
pub const TAIL_BYTES: usize = 1 << 20;
/// How often the kept tail is rewritten into the file while the output
/// goes on past the head.
pub const TAIL_FLUSH: Duration = Duration::from_secs(1);
/// How long [`LogPump::finish`] waits for the pump to write the end of the
/// output and exit before it kills it.
pub const PUMP_GRACE: Duration = Duration::from_secs(2);
/// The hidden subcommand that runs the pump.
pub const SUBCOMMAND: &str = "log-pump";

/// How much of a session's output a log keeps.
#[derive(Clone, Copy, Debug)]
pub struct Cap {
    /// Bytes kept from the start.
    pub head: usize,
    /// Bytes kept from the end.
    pub tail: usize,
}

impl Cap {
    /// [`HEAD_BYTES`] and [`TAIL_BYTES`].
    pub const DEFAULT: Cap = Cap {
        head: HEAD_BYTES,
        tail: TAIL_BYTES,
    };
}

/// A log file that keeps the head and the tail of what is written to it.
struct CappedFile {
    file: File,
    cap: Cap,
    /// Where the head written so far ends in the file \[bytes\].
    head_end: u64,
    /// Bytes the head may still take.
    head_left: usize,
    /// Whether the head ends with a newline (or is empty).
    head_ends_line: bool,
    /// The last bytes after the head, at most `cap.tail`.
    tail: VecDeque<u8>,
    /// Bytes after the head that are no longer kept.
    dropped: u64,
    /// Whether `tail` changed since it was last written.
    dirty: bool,
}

impl CappedFile {
    /// A session appended to `file` (its content so far is kept).
    fn new(mut file: File, cap: Cap) -> std::io::Result<Self> {
        let start = file.seek(SeekFrom::End(0))?;
        Ok(Self {
            file,
            cap,
            head_end: start,
            head_left: cap.head,
            head_ends_line: true,
            tail: VecDeque::with_capacity(cap.tail.min(64 << 10)),
            dropped: 0,
            dirty: false,
        })
    }

    /// Takes the next bytes of the output: into the file while the head
    /// has room, else into the tail (dropping its oldest bytes).
    fn take(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        let h = bytes.len().min(self.head_left);
        if h > 0 {
            self.file.write_all(&bytes[..h])?;
            self.head_left -= h;
            self.head_end += h as u64;
            self.head_ends_line = bytes[h - 1] == b'\n';
        }
        let rest = &bytes[h..];
        if rest.is_empty() {
            return Ok(());
        }
        let keep = rest.len().min(self.cap.tail);
        let over = (self.tail.len() + keep).saturating_sub(self.cap.tail);
        self.tail.drain(..over);
        self.dropped += (over + rest.len() - keep) as u64;
        self.tail.extend(&rest[rest.len() - keep..]);
        self.dirty = true;
        Ok(())
    }

    /// The line between head and tail once bytes were dropped.
    fn marker(&self) -> String {
        format!(
            "{}[cosim log-pump: {} bytes of output dropped here; this log keeps the first {} and the last {} bytes of each session]\n",
            if self.head_ends_line { "" } else { "\n" },
            self.dropped,
            self.cap.head,
            self.cap.tail
        )
    }

    /// Writes the tail (after the marker, when bytes were dropped) behind
    /// the head, replacing what an earlier call wrote there.
    fn write_tail(&mut self) -> std::io::Result<()> {
        if !self.dirty {
            return Ok(());
        }
        self.file.set_len(self.head_end)?;
        self.file.seek(SeekFrom::Start(self.head_end))?;
        if self.dropped > 0 {
            let marker = self.marker();
            self.file.write_all(marker.as_bytes())?;
        }
        let (a, b) = self.tail.as_slices();
        self.file.write_all(a)?;
        self.file.write_all(b)?;
        self.dirty = false;
        Ok(())
    }
}

/// Copies everything `input` yields into `log` within `cap`, until its end.
/// A write error stops the writing, not the reading (so the writer is never
/// held up), and is returned once the input ended.
fn pump(mut input: impl Read, log: File, cap: Cap) -> std::io::Result<()> {
    let mut log = Some(CappedFile::new(log, cap)?);
    let mut failure = None;
    let mut buf = vec![0u8; 64 << 10];
    let mut last_flush = Instant::now();
    loop {
        let n = match input.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => {
                failure = failure.or(Some(e));
                break;
            }
        };
        let Some(file) = log.as_mut() else { continue };
        let written = file.take(&buf[..n]).and_then(|()| {
            if last_flush.elapsed() >= TAIL_FLUSH {
                last_flush = Instant::now();
                file.write_tail()
            } else {
                Ok(())
            }
        });
        if let Err(e) = written {
            failure = Some(e);
            log = None;
        }
    }
    if let Some(file) = log.as_mut() {
        file.write_tail()?;
    }
    failure.map_or(Ok(()), Err)
}

/// `cosim log-pump NAME`: the pump itself. Reads stdin to its end and
/// writes the capped log to stdout (the log file, opened by whoever started
/// it); `name` only names the file in a warning.
pub fn pump_command(name: &Path) -> ExitCode {
    let log = match std::io::stdout().as_fd().try_clone_to_owned() {
        Ok(fd) => File::from(fd),
        Err(e) => {
            eprintln!("warning: log pump of {}: {e}", name.display());
            return ExitCode::FAILURE;
        }
    };
    match pump(std::io::stdin().lock(), log, Cap::DEFAULT) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("warning: the log {} is incomplete: {e}", name.display());
            ExitCode::FAILURE
        }
    }
}

/// The pump process of one child's log.
pub struct LogPump {
    process: Child,
    done: bool,
}

impl LogPump {
    /// Starts a pump into `log` (appended to when `append`, else replaced);
    /// returns it with the child's stdout and stderr: both ends of one pipe,
    /// so their lines interleave as the child writes them.
    pub fn start(log: &Path, append: bool) -> std::io::Result<(Self, Stdio, Stdio)> {
        let file = OpenOptions::new().create(true).append(true).open(log)?;
        if !append {
            file.set_len(0)?;
        }
        let (reader, writer) = std::io::pipe()?;
        let process = Command::new(crate::children::SELF_EXE)
            .arg0(crate::children::self_name())
            .arg(SUBCOMMAND)
            .arg(log)
            .stdin(reader)
            .stdout(file)
            .process_group(0)
            .spawn()?;
        let pump = Self {
            process,
            done: false,
        };
        let err = writer.try_clone()?;
        Ok((pump, writer.into(), err.into()))
    }

    pub fn pid(&self) -> u32 {
        self.process.id()
    }

    /// Waits up to `grace` for the pump to write the end of the output and
    /// exit (it does once every process holding the pipe has exited), then
    /// kills it. Call it once the child is gone.
    pub fn finish(&mut self, grace: Duration) {
        if self.done {
            return;
        }
        let until = Instant::now() + grace;
        while Instant::now() < until {
            if !matches!(self.process.try_wait(), Ok(None)) {
                self.done = true;
                return;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        let _ = self.process.kill();
        let _ = self.process.wait();
        self.done = true;
    }
}

impl Drop for LogPump {
    fn drop(&mut self) {
        self.finish(PUMP_GRACE);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(tag: &str) -> std::path::PathBuf {
        let p = std::env::temp_dir().join(format!("cosim-capped-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_file(&p);
        p
    }

    fn run(path: &Path, input: &[u8], cap: Cap, chunk: usize) {
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .unwrap();
        let mut log = CappedFile::new(file, cap).unwrap();
        for c in input.chunks(chunk) {
            log.take(c).unwrap();
        }
        log.write_tail().unwrap();
    }

    const CAP: Cap = Cap { head: 10, tail: 8 };

    #[test]
    fn output_within_the_cap_is_kept_whole() {
        let path = temp("whole");
        for input in [&b""[..], b"0123456789", b"0123456789abcdefgh"] {
            let _ = std::fs::remove_file(&path);
            run(&path, input, CAP, 3);
            assert_eq!(std::fs::read(&path).unwrap(), input);
        }
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn a_flood_keeps_the_head_a_marker_with_the_dropped_count_and_the_tail() {
        let path = temp("flood");
        let input: Vec<u8> = (0..10_000u32).map(|i| b'a' + (i % 26) as u8).collect();
        for chunk in [1, 7, 64, 20_000] {
            let _ = std::fs::remove_file(&path);
            run(&path, &input, CAP, chunk);
            let text = String::from_utf8(std::fs::read(&path).unwrap()).unwrap();
            let dropped = input.len() - CAP.head - CAP.tail;
            let expected = format!(
                "{}\n[cosim log-pump: {dropped} bytes of output dropped here; this log keeps the first 10 and the last 8 bytes of each session]\n{}",
                std::str::from_utf8(&input[..CAP.head]).unwrap(),
                std::str::from_utf8(&input[input.len() - CAP.tail..]).unwrap()
            );
            assert_eq!(text, expected, "chunk {chunk}");
        }
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn the_tail_is_rewritten_as_the_output_goes_on() {
        let path = temp("rewrite");
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .unwrap();
        let mut log = CappedFile::new(file, CAP).unwrap();
        log.take(b"head line\nABCDEFGHIJKL").unwrap();
        log.write_tail().unwrap();
        let first = std::fs::read_to_string(&path).unwrap();
        assert!(
            first.starts_with("head line\n[cosim log-pump: 4 bytes")
                && first.ends_with("]\nEFGHIJKL"),
            "{first}"
        );
        log.take(b"MN").unwrap();
        log.write_tail().unwrap();
        let second = std::fs::read_to_string(&path).unwrap();
        assert!(
            second.starts_with("head line\n[cosim log-pump: 6 bytes")
                && second.ends_with("]\nGHIJKLMN"),
            "{second}"
        );
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn an_appended_session_keeps_the_earlier_one_and_has_its_own_cap() {
        let path = temp("append");
        std::fs::write(&path, b"earlier session\n").unwrap();
        let input = vec![b'x'; 1000];
        run(&path, &input, CAP, 100);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.starts_with("earlier session\nxxxxxxxxxx\n[cosim log-pump: 982 bytes"),
            "{text}"
        );
        assert!(text.ends_with("]\nxxxxxxxx"), "{text}");
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn the_pump_copies_a_reader_to_its_end() {
        let path = temp("pump");
        let input: Vec<u8> = (0..(5u64 << 20)).map(|i| (i % 251) as u8).collect();
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .unwrap();
        pump(&input[..], file, Cap::DEFAULT).unwrap();
        let out = std::fs::read(&path).unwrap();
        assert_eq!(&out[..HEAD_BYTES], &input[..HEAD_BYTES]);
        assert_eq!(
            &out[out.len() - TAIL_BYTES..],
            &input[input.len() - TAIL_BYTES..]
        );
        let marker_len = out.len() - HEAD_BYTES - TAIL_BYTES;
        assert!(marker_len < 200, "{marker_len}");
        std::fs::remove_file(&path).unwrap();
    }
}
