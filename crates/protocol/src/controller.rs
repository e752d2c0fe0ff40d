//! The orchestrator's side of the control plane, written once: the
//! counterpart of [`crate::server::serve`]. The lock-step run and the
//! conformance kit both drive servers through a [`Controller`].
//!
//! A controller owns the orchestrator's node, its wake inbox and one command
//! and reply link per server role. It knows nothing of processes: every wait
//! takes a [`Peers`] probe that says whether the servers still live, so a
//! dead server ends a wait at once instead of at its deadline.

use std::time::{Duration, Instant};

use crate::bed_report::BedReport;
use crate::cleanup;
use crate::control::{ControlMessage, Diagnostics, Role};
use crate::names::{Party, RunNames};
use crate::transport::{ControlIn, ControlOut, Endpoint, Inbox, OpenError, Wait};
use crate::PROTOCOL_VERSION;

/// Why the servers can no longer be waited for (from a [`Peers`] probe).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PeerDown {
    /// The process of `role` ended; `status` describes how.
    Exited { role: Role, status: String },
    /// The user interrupted the run.
    Interrupted,
}

/// Tells a waiting controller whether the server processes still live.
pub trait Peers {
    /// `Ok` while every server lives and the run goes on.
    fn check(&mut self) -> Result<(), PeerDown>;
}

impl<F: FnMut() -> Result<(), PeerDown>> Peers for F {
    fn check(&mut self) -> Result<(), PeerDown> {
        self()
    }
}

/// Why a control exchange failed. Every variant names the server's role.
#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    /// The server's process ended; `last_word` is the `Error` it published
    /// before it did, if any.
    #[error("the {role} server ended with {status}{}", last_word.as_ref().map(|r| format!(" after reporting: {r}")).unwrap_or_default())]
    Exited {
        role: Role,
        status: String,
        last_word: Option<String>,
    },
    #[error("interrupted")]
    Interrupted,
    #[error("no {what} from the {role} server within {seconds} s")]
    Timeout {
        role: Role,
        what: String,
        seconds: f64,
    },
    /// The server answered `Error`.
    #[error("the {role} server reported an error: {reason}")]
    Remote { role: Role, reason: String },
    #[error("protocol violation by the {role} server: {detail}")]
    Protocol { role: Role, detail: String },
    #[error("{0}")]
    Transport(String),
}

impl From<OpenError> for ControlError {
    fn from(e: OpenError) -> Self {
        ControlError::Transport(e.to_string())
    }
}

/// A server's answer to `Checkpoint`.
#[derive(Clone, Debug, PartialEq)]
pub enum CheckpointAnswer {
    Done,
    Unsupported(String),
}

/// The command and reply link of one server role.
struct Link {
    role: Role,
    cmd: ControlOut,
    reply: ControlIn,
}

/// The orchestrator's node and its control links to the servers of a run.
pub struct Controller {
    roles: Vec<Role>,
    inbox: Inbox,
    links: Vec<Link>,
    /// Dropped last: every port above belongs to this node.
    endpoint: Endpoint,
}

impl Controller {
    /// Opens the orchestrator's node, its inbox and a link to each of `roles`
    /// (before any server exists, so no message is published unread).
    pub fn open(names: &RunNames, roles: &[Role], wait: Wait) -> Result<Self, OpenError> {
        let endpoint = Endpoint::open(names, Party::Orchestrator)?;
        let inbox = endpoint.inbox(Party::Orchestrator, wait)?;
        let mut links = Vec::with_capacity(roles.len());
        for role in roles {
            links.push(Link {
                role: *role,
                reply: endpoint.control_in(&names.reply(*role))?,
                cmd: endpoint.control_out(&names.command(*role), Party::Server(*role))?,
            });
        }
        Ok(Self {
            roles: roles.to_vec(),
            inbox,
            links,
            endpoint,
        })
    }

    /// The node, for the caller's data ports.
    pub fn endpoint(&self) -> &Endpoint {
        &self.endpoint
    }

    /// The inbox, for waits on data samples.
    pub fn inbox(&self) -> &Inbox {
        &self.inbox
    }

    /// The roles linked, in the order given to [`Controller::open`].
    pub fn roles(&self) -> Vec<Role> {
        self.roles.clone()
    }

    /// [`Controller::roles`] without a copy.
    pub fn roles_linked(&self) -> &[Role] {
        &self.roles
    }

    fn link(&self, role: Role) -> &Link {
        self.links
            .iter()
            .find(|l| l.role == role)
            .expect("a link per role")
    }

    /// Waits until every server's command subscriber and wake listener exist
    /// (so no message or notification is lost), makes the run's node
    /// directories owner-only, and checks no server spoke before `Hello`.
    pub fn attach(&mut self, within: Duration, peers: &mut impl Peers) -> Result<(), ControlError> {
        let until = Instant::now() + within;
        let names = self.endpoint.names.clone();
        for role in self.roles() {
            loop {
                let subs = self.endpoint.subscribers(&names.command(role))?;
                let lis = self.endpoint.listeners(Party::Server(role))?;
                if subs >= 1 && lis >= 1 {
                    break;
                }
                peers.check().map_err(|d| self.down(d))?;
                if Instant::now() >= until {
                    return Err(ControlError::Timeout {
                        role,
                        what: "command subscriber and wake listener".into(),
                        seconds: within.as_secs_f64(),
                    });
                }
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        // Every node of the run exists now; a solver in another language may
        // have left its node directory open to its group.
        cleanup::restrict_to_owner(&names).map_err(|e| ControlError::Transport(e.to_string()))?;
        // Each reply publisher exists by now (creation order): a first
        // receive connects to it, so a message a server publishes right
        // before exiting is still readable.
        for link in &self.links {
            match link.reply.try_recv() {
                Ok(None) => {}
                Ok(Some(m)) => {
                    return Err(ControlError::Protocol {
                        role: link.role,
                        detail: format!("unsolicited {} before Hello", m.kind()),
                    })
                }
                Err(e) => {
                    return Err(ControlError::Protocol {
                        role: link.role,
                        detail: e.to_string(),
                    })
                }
            }
        }
        Ok(())
    }

    /// Sends `msg` to the server of `role`.
    pub fn send(&mut self, role: Role, msg: &ControlMessage) -> Result<(), ControlError> {
        self.links
            .iter_mut()
            .find(|l| l.role == role)
            .expect("a link per role")
            .cmd
            .send(msg)
            .map_err(|e| ControlError::Transport(e.to_string()))
    }

    /// Sends `Shutdown` to every server, ignoring links already gone.
    pub fn shutdown_all(&mut self) {
        for role in self.roles() {
            let _ = self.send(role, &ControlMessage::Shutdown);
        }
    }

    /// A [`PeerDown`] as an error, with the last `Error` the dead server
    /// published.
    fn down(&self, d: PeerDown) -> ControlError {
        match d {
            PeerDown::Interrupted => ControlError::Interrupted,
            PeerDown::Exited { role, status } => {
                let mut last_word = None;
                while let Ok(Some(msg)) = self.link(role).reply.try_recv() {
                    if let ControlMessage::Error { reason } = msg {
                        last_word = Some(reason);
                        break;
                    }
                }
                ControlError::Exited {
                    role,
                    status,
                    last_word,
                }
            }
        }
    }

    /// One message from each server in `roles`, as sent (an `Error` answer
    /// included). A message a server published just before it exited is
    /// still delivered.
    pub fn receive(
        &mut self,
        roles: &[Role],
        within: Duration,
        what: &str,
        peers: &mut impl Peers,
    ) -> Result<Vec<ControlMessage>, ControlError> {
        let mut got: Vec<Option<ControlMessage>> = vec![None; roles.len()];
        let links = &self.links;
        let take = |got: &mut Vec<Option<ControlMessage>>| -> Result<bool, ControlError> {
            for (slot, role) in got.iter_mut().zip(roles) {
                if slot.is_none() {
                    let link = links.iter().find(|l| l.role == *role).expect("link");
                    *slot = link.reply.try_recv().map_err(|e| ControlError::Protocol {
                        role: *role,
                        detail: e.to_string(),
                    })?;
                }
            }
            Ok(got.iter().all(Option::is_some))
        };
        let mut gone = None;
        let waited = self.inbox.wait_until(
            Instant::now() + within,
            || Ok(take(&mut got)?.then_some(())),
            || {
                peers.check().map_err(|d| {
                    gone = Some(d);
                    ControlError::Interrupted
                })
            },
        );
        match (waited, gone) {
            (Ok(Some(())), _) => Ok(got.into_iter().map(Option::unwrap).collect()),
            (Err(_), Some(d)) => {
                // What the server published before it went is still there.
                if take(&mut got)? {
                    return Ok(got.into_iter().map(Option::unwrap).collect());
                }
                Err(self.down(d))
            }
            (Err(e), None) => Err(e),
            (Ok(None), _) => {
                let role = roles
                    .iter()
                    .zip(&got)
                    .find(|(_, g)| g.is_none())
                    .map(|(r, _)| *r)
                    .expect("a missing reply");
                Err(ControlError::Timeout {
                    role,
                    what: what.to_string(),
                    seconds: within.as_secs_f64(),
                })
            }
        }
    }

    /// As [`Controller::receive`], with an `Error` answer as
    /// [`ControlError::Remote`].
    pub fn replies(
        &mut self,
        roles: &[Role],
        within: Duration,
        what: &str,
        peers: &mut impl Peers,
    ) -> Result<Vec<ControlMessage>, ControlError> {
        let msgs = self.receive(roles, within, what, peers)?;
        for (role, m) in roles.iter().zip(&msgs) {
            if let ControlMessage::Error { reason } = m {
                return Err(ControlError::Remote {
                    role: *role,
                    reason: reason.clone(),
                });
            }
        }
        Ok(msgs)
    }

    /// The `Hello` of this run for `role`, announcing `version`.
    pub fn hello_message(&self, role: Role, version: u32, digest: &str) -> ControlMessage {
        ControlMessage::Hello {
            protocol_version: version,
            role,
            run_id: self.endpoint.names.run_id.clone(),
            scene_digest: digest.to_string(),
        }
    }

    /// Greets every server and checks each `Ready`; returns what each
    /// announced, in role order.
    pub fn handshake(
        &mut self,
        digest: &str,
        within: Duration,
        peers: &mut impl Peers,
    ) -> Result<Vec<PeerReady>, ControlError> {
        let roles = self.roles();
        for role in &roles {
            let hello = self.hello_message(*role, PROTOCOL_VERSION, digest);
            self.send(*role, &hello)?;
        }
        let answers = self.replies(&roles, within, "Ready", peers)?;
        roles
            .iter()
            .zip(answers)
            .map(|(role, m)| {
                expect_ready(&m, *role, digest).map_err(|detail| ControlError::Protocol {
                    role: *role,
                    detail,
                })
            })
            .collect()
    }

    /// `Advance{k}` to one server and its `Done`; returns its diagnostics.
    pub fn advance(
        &mut self,
        role: Role,
        k: u64,
        dt: f64,
        within: Duration,
        peers: &mut impl Peers,
    ) -> Result<Diagnostics, ControlError> {
        self.send(role, &advance_message(k, dt))?;
        let reply = self
            .replies(&[role], within, &format!("Done for step {k}"), peers)?
            .remove(0);
        expect_done(role, reply, k)
    }

    /// `make(step, path)` to every server (`path` gives each its file) and
    /// their answers, in role order; `what` names the answer awaited.
    fn request_all(
        &mut self,
        step: u64,
        path: impl Fn(Role) -> String,
        make: fn(u64, String) -> ControlMessage,
        what: &str,
        within: Duration,
        peers: &mut impl Peers,
    ) -> Result<Vec<(Role, ControlMessage)>, ControlError> {
        let roles = self.roles();
        for role in &roles {
            self.send(*role, &make(step, path(*role)))?;
        }
        let answers = self.replies(&roles, within, what, peers)?;
        Ok(roles.into_iter().zip(answers).collect())
    }

    /// `Checkpoint{step}` to every server (`path` gives each its file) and
    /// their answers, in role order.
    pub fn checkpoint(
        &mut self,
        step: u64,
        path: impl Fn(Role) -> String,
        within: Duration,
        peers: &mut impl Peers,
    ) -> Result<Vec<CheckpointAnswer>, ControlError> {
        let make = |step, path| ControlMessage::Checkpoint { step, path };
        let what = format!("the answer to Checkpoint {step}");
        self.request_all(step, path, make, &what, within, peers)?
            .into_iter()
            .map(|(role, m)| expect_checkpoint(role, m, step))
            .collect()
    }

    /// `Restore{step}` to every server (`path` gives each its file) and
    /// their `Restored`.
    pub fn restore(
        &mut self,
        step: u64,
        path: impl Fn(Role) -> String,
        within: Duration,
        peers: &mut impl Peers,
    ) -> Result<(), ControlError> {
        let make = |step, path| ControlMessage::Restore { step, path };
        let what = format!("the answer to Restore {step}");
        for (role, m) in self.request_all(step, path, make, &what, within, peers)? {
            expect_restored(role, m, step)?;
        }
        Ok(())
    }
}

/// `Advance` for step `k` of interval `dt` \[s\]: it starts at t = k·dt.
pub fn advance_message(k: u64, dt: f64) -> ControlMessage {
    ControlMessage::Advance {
        step: k,
        t: k as f64 * dt,
        dt,
    }
}

/// What a server announced in its `Ready`.
#[derive(Clone, Debug, PartialEq)]
pub struct PeerReady {
    /// Free text naming the implementation.
    pub solver: String,
    /// The bed a DEM server runs on.
    pub bed: Option<BedReport>,
}

/// Checks a `Ready` answer: our version, the role addressed, our digest.
/// Returns what the server announced, or what is wrong.
pub fn expect_ready(
    answer: &ControlMessage,
    role: Role,
    digest: &str,
) -> Result<PeerReady, String> {
    match answer {
        ControlMessage::Ready {
            protocol_version,
            role: r,
            scene_digest,
            solver,
            bed,
        } => {
            if *protocol_version != PROTOCOL_VERSION {
                Err(format!(
                    "protocol version mismatch: ours {PROTOCOL_VERSION}, peer's {protocol_version}"
                ))
            } else if scene_digest != digest {
                Err(format!(
                    "scene digest mismatch: ours {digest}, peer's {scene_digest}"
                ))
            } else if *r != role {
                Err(format!("answered as {r}"))
            } else {
                Ok(PeerReady {
                    solver: solver.clone(),
                    bed: *bed,
                })
            }
        }
        other => Err(format!("expected Ready, got {}", other.kind())),
    }
}

/// Reads a `Done` answer to `Advance{k}`: the step it names and its
/// diagnostics, whether or not that step is `k`.
pub fn done_of(
    role: Role,
    reply: ControlMessage,
    k: u64,
) -> Result<(u64, Diagnostics), ControlError> {
    match reply {
        ControlMessage::Done { step, diagnostics } => Ok((step, diagnostics)),
        ControlMessage::Error { reason } => Err(ControlError::Remote { role, reason }),
        other => Err(ControlError::Protocol {
            role,
            detail: format!("expected Done for step {k}, got {}", other.kind()),
        }),
    }
}

/// Checks a `Done` answer for step `k`; returns its diagnostics.
pub fn expect_done(role: Role, reply: ControlMessage, k: u64) -> Result<Diagnostics, ControlError> {
    match done_of(role, reply, k)? {
        (step, diagnostics) if step == k => Ok(diagnostics),
        (step, _) => Err(ControlError::Protocol {
            role,
            detail: format!("expected Done for step {k}, got Done for step {step}"),
        }),
    }
}

/// Checks an answer to `Checkpoint{step}`.
pub fn expect_checkpoint(
    role: Role,
    reply: ControlMessage,
    step: u64,
) -> Result<CheckpointAnswer, ControlError> {
    match reply {
        ControlMessage::CheckpointDone { step: s } if s == step => Ok(CheckpointAnswer::Done),
        ControlMessage::CheckpointUnsupported { reason } => {
            Ok(CheckpointAnswer::Unsupported(reason))
        }
        ControlMessage::Error { reason } => Err(ControlError::Remote { role, reason }),
        other => Err(ControlError::Protocol {
            role,
            detail: format!(
                "expected CheckpointDone for step {step} or CheckpointUnsupported, got {other:?}"
            ),
        }),
    }
}

/// Checks an answer to `Restore{step}`.
pub fn expect_restored(role: Role, reply: ControlMessage, step: u64) -> Result<(), ControlError> {
    match reply {
        ControlMessage::Restored { step: s } if s == step => Ok(()),
        ControlMessage::Error { reason } => Err(ControlError::Remote { role, reason }),
        other => Err(ControlError::Protocol {
            role,
            detail: format!("expected Restored for step {step}, got {other:?}"),
        }),
    }
}
