//! The server processes of a run: spawned with an argument vector (never a
//! shell), in their own process group (Ctrl-C reaches only the orchestrator),
//! with stdout and stderr captured in a capped log in the output folder
//! (see [`crate::capped_log`]), each with a scratch folder of its own (in
//! the system's temporary folder) that is removed once it has exited.

use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use cosim_fmu_adapter::SCRATCH_DIR_ENV;
use cosim_protocol::Role;

use crate::capped_log::{LogPump, PUMP_GRACE};

/// A running server process.
pub struct ServerProcess {
    pub role: Role,
    /// The program as the scene named it.
    pub program: String,
    child: Child,
    exited: Option<ExitStatus>,
    /// The pump of its log.
    log: LogPump,
    /// The log file its stdout and stderr go to.
    log_path: PathBuf,
    /// Its scratch folder (named to it by [`SCRATCH_DIR_ENV`]), removed
    /// once it has exited, however it ended: what it unpacked there (an
    /// FMU) does not outlive a killed server.
    scratch: Option<tempfile::TempDir>,
}

/// Describes an exit status the way a user reads it.
pub fn describe(status: ExitStatus) -> String {
    if let Some(sig) = status.signal() {
        let name = match sig {
            libc::SIGKILL => "SIGKILL",
            libc::SIGTERM => "SIGTERM",
            libc::SIGSEGV => "SIGSEGV",
            libc::SIGABRT => "SIGABRT",
            libc::SIGINT => "SIGINT",
            libc::SIGBUS => "SIGBUS",
            _ => "signal",
        };
        format!("killed by signal {sig} ({name})")
    } else {
        format!("exit code {}", status.code().unwrap_or(-1))
    }
}

/// The running `cosim` binary as a path that stays valid while this process
/// lives: the kernel resolves it to this process's own image even after the
/// file was replaced or deleted (a rebuild during a run).
pub const SELF_EXE: &str = "/proc/self/exe";

/// The name to show for the running binary in messages and `ps`.
pub fn self_name() -> String {
    std::env::current_exe()
        .map(|p| p.display().to_string())
        .unwrap_or_else(|_| "cosim".into())
}

impl ServerProcess {
    /// Starts `argv` plus the standard server arguments, its output going
    /// to the capped log `log` (appended to when `append`, e.g. a resumed
    /// run; else replaced), in directory `cwd` where given (a relative
    /// program path with a `/` is then taken from `cwd` too), else in this
    /// process's.
    pub fn spawn(
        role: Role,
        argv: &[String],
        extra: &[String],
        log: &Path,
        append: bool,
        cwd: Option<&Path>,
    ) -> std::io::Result<Self> {
        let log_path = log.to_path_buf();
        let scratch = tempfile::Builder::new()
            .prefix(&crate::stale_scratch::prefix(role))
            .tempdir()?;
        let (log, out, err) = LogPump::start(log, append)?;
        let program = if argv[0] == SELF_EXE {
            self_name()
        } else {
            argv[0].clone()
        };
        let mut cmd = match cwd {
            Some(dir) => {
                let exe = Path::new(&argv[0]);
                let mut cmd = if exe.is_relative() && exe.components().count() > 1 {
                    Command::new(dir.join(exe))
                } else {
                    Command::new(exe)
                };
                cmd.current_dir(dir);
                cmd
            }
            None => Command::new(&argv[0]),
        };
        cmd.arg0(&program)
            .args(&argv[1..])
            .args(extra)
            .env(
                cosim_protocol::server::ORCHESTRATOR_PID_ENV,
                std::process::id().to_string(),
            )
            .env(SCRATCH_DIR_ENV, scratch.path())
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .process_group(0);
        let child = cmd.spawn()?;
        Ok(Self {
            role,
            program,
            child,
            exited: None,
            log,
            log_path,
            scratch: Some(scratch),
        })
    }

    /// The log file its stdout and stderr go to.
    pub fn log_path(&self) -> &Path {
        &self.log_path
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The pid of the process that writes its log.
    pub fn log_pump_pid(&self) -> u32 {
        self.log.pid()
    }

    /// The exit status, if the process has ended.
    pub fn poll(&mut self) -> Option<ExitStatus> {
        if self.exited.is_none() {
            if let Ok(Some(s)) = self.child.try_wait() {
                self.exited = Some(s);
            }
        }
        self.exited
    }

    /// Waits up to `grace` for a voluntary exit, then kills; either way
    /// nothing of its process group is left, and its log is complete.
    /// Returns the status.
    pub fn stop(&mut self, grace: Duration) -> Option<ExitStatus> {
        let until = Instant::now() + grace;
        while Instant::now() < until {
            if let Some(s) = self.poll() {
                self.kill_group();
                self.log.finish(PUMP_GRACE);
                self.scratch = None;
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        self.kill_group();
        let s = self.child.wait().ok();
        self.exited = s;
        self.kill_group();
        self.log.finish(PUMP_GRACE);
        self.scratch = None;
        s
    }

    /// Kills the server's whole process group (it leads its own, see
    /// [`ServerProcess::spawn`]): whatever it started (a wrapper script's
    /// child, a helper it forked) goes with it.
    fn kill_group(&mut self) {
        if let Some(pid) = rustix::process::Pid::from_raw(self.child.id() as i32) {
            let _ = rustix::process::kill_process_group(pid, rustix::process::Signal::KILL);
        }
        let _ = self.child.kill();
    }
}

impl Drop for ServerProcess {
    fn drop(&mut self) {
        let running = self.poll().is_none();
        self.kill_group();
        if running {
            let _ = self.child.wait();
        }
        // The server is gone: its scratch folder goes after it.
        self.scratch = None;
    }
}
