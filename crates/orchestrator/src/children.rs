//! The server processes of a run: spawned with an argument vector (never a
//! shell), in their own process group (Ctrl-C reaches only the orchestrator),
//! with stdout and stderr captured in the output folder.

use std::fs::{File, OpenOptions};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use cosim_protocol::Role;

/// A running server process.
pub struct ServerProcess {
    pub role: Role,
    /// The program as the scene named it.
    pub program: String,
    child: Child,
    exited: Option<ExitStatus>,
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

impl ServerProcess {
    /// Starts `argv` plus the standard server arguments, its output going
    /// to `log` (appended to when `append`, e.g. a resumed run; else replaced).
    pub fn spawn(
        role: Role,
        argv: &[String],
        extra: &[String],
        log: &Path,
        append: bool,
    ) -> std::io::Result<Self> {
        let out = if append {
            OpenOptions::new().create(true).append(true).open(log)?
        } else {
            File::create(log)?
        };
        let err = out.try_clone()?;
        let mut cmd = Command::new(&argv[0]);
        cmd.args(&argv[1..])
            .args(extra)
            .env(
                cosim_protocol::server::ORCHESTRATOR_PID_ENV,
                std::process::id().to_string(),
            )
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .process_group(0);
        let child = cmd.spawn()?;
        Ok(Self {
            role,
            program: argv[0].clone(),
            child,
            exited: None,
        })
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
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

    /// Waits up to `grace` for a voluntary exit, then kills. Returns the status.
    pub fn stop(&mut self, grace: Duration) -> Option<ExitStatus> {
        let until = Instant::now() + grace;
        while Instant::now() < until {
            if let Some(s) = self.poll() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let _ = self.child.kill();
        let s = self.child.wait().ok();
        self.exited = s;
        s
    }
}

impl Drop for ServerProcess {
    fn drop(&mut self) {
        if self.poll().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}
