//! Per-run names: every run has its own iceoryx2 file prefix and service names,
//! so parallel runs and leftovers of killed runs never collide.

use std::sync::atomic::{AtomicU32, Ordering};

use iceoryx2::prelude::{Config, FileName, SemanticString, ServiceName};

use crate::control::Role;

/// The three parties of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Party {
    Orchestrator,
    Server(Role),
}

impl Party {
    pub fn as_str(self) -> &'static str {
        match self {
            Party::Orchestrator => "orchestrator",
            Party::Server(r) => r.as_str(),
        }
    }
}

/// Identity of one run: a run id and the iceoryx2 prefix derived from it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunNames {
    pub run_id: String,
}

/// Every resource file of a run starts with this, then the run id.
pub const PREFIX_STEM: &str = "cosim_";

static COUNTER: AtomicU32 = AtomicU32::new(0);

impl RunNames {
    /// A run id unique on this machine: process id, a per-process counter and
    /// the start time, so a recycled process id never meets a stale run.
    pub fn unique() -> Self {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        Self {
            run_id: format!("{}x{}x{:x}", std::process::id(), n, nanos & 0xffff_ffff),
        }
    }

    /// Names for a run id received on the command line.
    pub fn from_run_id(run_id: &str) -> Result<Self, String> {
        if run_id.is_empty()
            || run_id.len() > 40
            || !run_id.chars().all(|c| c.is_ascii_alphanumeric())
        {
            return Err(format!(
                "run id must be 1–40 ASCII letters and digits, got {run_id:?}"
            ));
        }
        Ok(Self {
            run_id: run_id.to_string(),
        })
    }

    /// The id of the process that made this run id with [`RunNames::unique`]
    /// (its first field), if the id has that form.
    pub fn creator_pid(&self) -> Option<u32> {
        let (pid, rest) = self.run_id.split_once('x')?;
        rest.contains('x').then(|| pid.parse().ok()).flatten()
    }

    /// File-name prefix of every iceoryx2 resource of this run.
    pub fn prefix(&self) -> String {
        format!("{PREFIX_STEM}{}_", self.run_id)
    }

    /// iceoryx2 configuration for this run, set in code (no config file is read).
    pub fn config(&self) -> Config {
        let mut config = Config::default();
        config.global.prefix =
            FileName::new(self.prefix().as_bytes()).expect("run ids are valid file names");
        config
    }

    fn service(&self, tail: &str) -> ServiceName {
        ServiceName::new(&format!("cosim/{}/{tail}", self.run_id)).expect("valid service name")
    }

    /// Orchestrator → server commands.
    pub fn command(&self, role: Role) -> ServiceName {
        self.service(&format!("ctl/{role}/cmd"))
    }

    /// Server → orchestrator replies.
    pub fn reply(&self, role: Role) -> ServiceName {
        self.service(&format!("ctl/{role}/reply"))
    }

    /// Multibody → DEM body poses.
    pub fn poses(&self) -> ServiceName {
        self.service("data/poses")
    }

    /// DEM → multibody body wrenches.
    pub fn wrenches(&self) -> ServiceName {
        self.service("data/wrenches")
    }

    /// Orchestrator → multibody body wrenches of scheme `implicit`: the
    /// iterate each run of an interval uses.
    pub fn coupled_wrenches(&self) -> ServiceName {
        self.service("data/coupled_wrenches")
    }

    /// Wake-up events addressed to one party.
    pub fn wake(&self, party: Party) -> ServiceName {
        self.service(&format!("wake/{}", party.as_str()))
    }
}
