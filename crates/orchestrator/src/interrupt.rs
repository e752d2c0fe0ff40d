//! Stopping a command that runs child `cosim run` processes (a sweep, a
//! study, an ensemble): Ctrl-C or SIGTERM sets one process-wide flag, which
//! [`crate::sweep::run_child`] forwards to its child's process group as
//! SIGINT, so every child stops cleanly (servers ended, shared memory
//! removed, results so far written). A child also gets SIGINT from the
//! kernel when the command that started it dies without a word (SIGKILL):
//! see [`follow_parent`].

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Once;

/// Names the process that started a child `cosim run`, for [`follow_parent`].
pub const PARENT_PID_ENV: &str = "COSIM_PARENT_PID";

static REQUESTED: AtomicBool = AtomicBool::new(false);
static INSTALL: Once = Once::new();

/// Installs the Ctrl-C and SIGTERM handler that sets the flag (once per
/// process; later calls do nothing).
pub fn install() {
    INSTALL.call_once(|| {
        let _ = ctrlc::set_handler(|| REQUESTED.store(true, Ordering::Relaxed));
    });
}

/// Whether Ctrl-C or SIGTERM arrived since [`install`].
pub fn requested() -> bool {
    REQUESTED.load(Ordering::Relaxed)
}

/// In a `cosim run` started by a sweep, study or ensemble ([`PARENT_PID_ENV`]
/// set): asks the kernel for SIGINT when that process dies, so a killed
/// sweep leaves no run behind. Refused when it is already gone.
pub fn follow_parent() -> Result<(), String> {
    let Some(pid) = std::env::var(PARENT_PID_ENV)
        .ok()
        .and_then(|v| v.parse::<u32>().ok())
    else {
        return Ok(());
    };
    rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::INT))
        .map_err(|e| format!("cannot follow the process that started this run: {e}"))?;
    if std::os::unix::process::parent_id() != pid {
        return Err(format!(
            "the command that started this run (pid {pid}) is gone; nothing was run"
        ));
    }
    Ok(())
}
