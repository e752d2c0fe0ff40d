//! iceoryx2 ports of one party and the deadline-bounded wait.
//!
//! Only publish–subscribe and event services are used. Every message is
//! published, then the receiver's wake event is notified. A receiver drains its
//! subscribers, waits on its own wake listener for at most a slice of time,
//! and drains again (drain–wait–drain), always against its own clock: a
//! `timed_wait` may return early and a notification may have been consumed by
//! an earlier wait, so only the data decides.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::control::{ControlMessage, DecodeError};
use crate::names::{Party, RunNames};
use crate::wire::{check_sample, BodyPose, BodyWrench, CheckedElement, DataError, StepHeader};

pub type Ipc = ipc::Service;

/// Capacity settings every party uses, so any party may create a service first.
const MAX_PUBLISHERS: usize = 2;
const MAX_SUBSCRIBERS: usize = 4;
const MAX_NODES: usize = 8;
const BUFFER: usize = 16;

/// Opening a party's node or one of its ports failed.
#[derive(Debug, thiserror::Error)]
#[error("cannot open {what} of run {run_id}: {detail}")]
pub struct OpenError {
    pub what: String,
    pub run_id: String,
    pub detail: String,
}

/// Sending failed.
#[derive(Debug, thiserror::Error)]
#[error("cannot send {what}: {detail}")]
pub struct SendError {
    pub what: &'static str,
    pub detail: String,
}

/// Receiving failed or brought a message that must be refused.
#[derive(Debug, thiserror::Error)]
pub enum ReceiveError {
    #[error("cannot receive {what}: {detail}")]
    Port { what: &'static str, detail: String },
    #[error(transparent)]
    Decode(#[from] DecodeError),
    #[error(transparent)]
    Data(#[from] DataError),
}

/// How a party waits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wait {
    /// Block on the wake listener.
    Block,
    /// Poll for this long, then block.
    SpinThenBlock(Duration),
}

/// One party's node in a run.
pub struct Endpoint {
    pub node: Node<Ipc>,
    pub names: RunNames,
}

fn open_err(names: &RunNames, what: impl Into<String>, e: impl std::fmt::Debug) -> OpenError {
    OpenError {
        what: what.into(),
        run_id: names.run_id.clone(),
        detail: format!("{e:?}"),
    }
}

impl Endpoint {
    /// Creates this party's node with the run's configuration; iceoryx2 signal
    /// handling is disabled (the orchestrator owns Ctrl-C). Every resource of
    /// the run present by then, this node's included, is made owner-only
    /// ([`crate::cleanup::restrict_to_owner`]).
    pub fn open(names: &RunNames, party: Party) -> Result<Self, OpenError> {
        let config = names.config();
        let node_name = NodeName::new(&format!("cosim-{}", party.as_str()))
            .map_err(|e| open_err(names, "node name", e))?;
        crate::node_counter::create_owner_only(&config)
            .map_err(|e| open_err(names, "node counter", e))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| open_err(names, "node", e))?;
        crate::cleanup::restrict_to_owner(names)
            .map_err(|e| open_err(names, "owner-only permissions", e))?;
        Ok(Self {
            node,
            names: names.clone(),
        })
    }

    fn bytes_service(
        &self,
        name: &ServiceName,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u8], ()>,
        OpenError,
    > {
        self.node
            .service_builder(name)
            .publish_subscribe::<[u8]>()
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .subscriber_max_buffer_size(BUFFER)
            .history_size(0)
            .open_or_create()
            .map_err(|e| open_err(&self.names, name.to_string(), e))
    }

    fn data_service<T: std::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        name: &ServiceName,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [T], StepHeader>,
        OpenError,
    > {
        self.node
            .service_builder(name)
            .publish_subscribe::<[T]>()
            .user_header::<StepHeader>()
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .subscriber_max_buffer_size(BUFFER)
            .history_size(0)
            .open_or_create()
            .map_err(|e| open_err(&self.names, name.to_string(), e))
    }

    fn event_service(
        &self,
        party: Party,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, OpenError> {
        let name = self.names.wake(party);
        self.node
            .service_builder(&name)
            .event()
            .max_nodes(MAX_NODES)
            .max_notifiers(MAX_SUBSCRIBERS)
            .max_listeners(2)
            .open_or_create()
            .map_err(|e| open_err(&self.names, name.to_string(), e))
    }

    /// This party's own wake listener.
    pub fn inbox(&self, party: Party, wait: Wait) -> Result<Inbox, OpenError> {
        let listener = self
            .event_service(party)?
            .listener_builder()
            .create()
            .map_err(|e| open_err(&self.names, "wake listener", e))?;
        Ok(Inbox { listener, wait })
    }

    fn notifier(&self, party: Party) -> Result<Notifier<Ipc>, OpenError> {
        self.event_service(party)?
            .notifier_builder()
            .create()
            .map_err(|e| open_err(&self.names, "wake notifier", e))
    }

    /// Sends control messages on `service`, waking `to`.
    pub fn control_out(&self, service: &ServiceName, to: Party) -> Result<ControlOut, OpenError> {
        let publisher = self
            .bytes_service(service)?
            .publisher_builder()
            .initial_max_slice_len(4096)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| open_err(&self.names, format!("publisher {service}"), e))?;
        Ok(ControlOut {
            publisher,
            wake: self.notifier(to)?,
            buf: Vec::with_capacity(4096),
        })
    }

    /// Receives control messages on `service`.
    pub fn control_in(&self, service: &ServiceName) -> Result<ControlIn, OpenError> {
        let subscriber = self
            .bytes_service(service)?
            .subscriber_builder()
            .create()
            .map_err(|e| open_err(&self.names, format!("subscriber {service}"), e))?;
        Ok(ControlIn { subscriber })
    }

    /// Publishes per-body data on `service`, waking every party in `to`.
    pub fn data_out<T: std::fmt::Debug + ZeroCopySend + Copy + Default + 'static>(
        &self,
        service: &ServiceName,
        n_bodies: usize,
        to: &[Party],
    ) -> Result<DataOut<T>, OpenError> {
        let publisher = self
            .data_service::<T>(service)?
            .publisher_builder()
            .initial_max_slice_len(n_bodies.max(1))
            .create()
            .map_err(|e| open_err(&self.names, format!("publisher {service}"), e))?;
        let wake = to
            .iter()
            .map(|p| self.notifier(*p))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(DataOut {
            publisher,
            wake,
            n_bodies,
        })
    }

    /// Receives per-body data on `service`.
    pub fn data_in<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
        &self,
        service: &ServiceName,
        n_bodies: usize,
    ) -> Result<DataIn<T>, OpenError> {
        let subscriber = self
            .data_service::<T>(service)?
            .subscriber_builder()
            .create()
            .map_err(|e| open_err(&self.names, format!("subscriber {service}"), e))?;
        Ok(DataIn {
            subscriber,
            n_bodies,
        })
    }

    /// Number of subscribers on a service, and listeners on a party's wake
    /// event: a sender waits for these before its first message.
    pub fn subscribers(&self, service: &ServiceName) -> Result<usize, OpenError> {
        Ok(self
            .bytes_service(service)?
            .dynamic_config()
            .number_of_subscribers())
    }

    pub fn data_subscribers<T: std::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        service: &ServiceName,
    ) -> Result<usize, OpenError> {
        Ok(self
            .data_service::<T>(service)?
            .dynamic_config()
            .number_of_subscribers())
    }

    pub fn listeners(&self, party: Party) -> Result<usize, OpenError> {
        Ok(self
            .event_service(party)?
            .dynamic_config()
            .number_of_listeners())
    }

    /// Opens the data-plane services with the right types (any party may).
    pub fn pose_subscribers(&self) -> Result<usize, OpenError> {
        self.data_subscribers::<BodyPose>(&self.names.poses())
    }

    pub fn wrench_subscribers(&self) -> Result<usize, OpenError> {
        self.data_subscribers::<BodyWrench>(&self.names.wrenches())
    }
}

/// A party's wake listener.
pub struct Inbox {
    listener: Listener<Ipc>,
    wait: Wait,
}

/// Longest single block before liveness checks run again.
pub const LIVENESS_SLICE: Duration = Duration::from_millis(20);

impl Inbox {
    /// Polls `poll` until it yields, `check` fails, or `deadline` passes
    /// (then `Ok(None)`). `check` runs at least every [`LIVENESS_SLICE`].
    pub fn wait_until<T, E>(
        &self,
        deadline: Instant,
        mut poll: impl FnMut() -> Result<Option<T>, E>,
        mut check: impl FnMut() -> Result<(), E>,
    ) -> Result<Option<T>, E> {
        if let Wait::SpinThenBlock(spin) = self.wait {
            let until = Instant::now() + spin;
            loop {
                if let Some(v) = poll()? {
                    // The wake-up that came with this sample is left
                    // pending on purpose: while it is, the peer's next
                    // notify() is a no-op in iceoryx2 (no socket write), and
                    // draining it here would cost a system call per step.
                    // The next blocking wait returns at once, drains it and
                    // polls again (drain–wait–drain), so nothing is missed.
                    return Ok(Some(v));
                }
                if Instant::now() >= until {
                    break;
                }
                std::hint::spin_loop();
            }
        }
        loop {
            if let Some(v) = poll()? {
                return Ok(Some(v));
            }
            check()?;
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            let slice = LIVENESS_SLICE.min(deadline - now);
            // An error here (e.g. EINTR) is treated as an early wake-up.
            let _ = self.listener.timed_wait(|_| {}, slice);
        }
    }
}

/// Sends control messages, reusing one encode buffer.
pub struct ControlOut {
    publisher: Publisher<Ipc, [u8], ()>,
    wake: Notifier<Ipc>,
    buf: Vec<u8>,
}

impl ControlOut {
    pub fn send(&mut self, msg: &ControlMessage) -> Result<(), SendError> {
        msg.encode_into(&mut self.buf);
        let sample = self
            .publisher
            .loan_slice_uninit(self.buf.len())
            .map_err(|e| SendError {
                what: msg.kind(),
                detail: format!("{e:?}"),
            })?;
        let sample = sample.write_from_slice(&self.buf);
        sample.send().map_err(|e| SendError {
            what: msg.kind(),
            detail: format!("{e:?}"),
        })?;
        self.wake.notify().map_err(|e| SendError {
            what: "wake-up",
            detail: format!("{e:?}"),
        })?;
        Ok(())
    }
}

/// Receives control messages.
pub struct ControlIn {
    subscriber: Subscriber<Ipc, [u8], ()>,
}

impl ControlIn {
    /// The next message, if one is waiting. Malformed bytes are an error.
    pub fn try_recv(&self) -> Result<Option<ControlMessage>, ReceiveError> {
        match self.subscriber.receive() {
            Ok(None) => Ok(None),
            Ok(Some(sample)) => Ok(Some(ControlMessage::decode(sample.payload())?)),
            Err(e) => Err(ReceiveError::Port {
                what: "control message",
                detail: format!("{e:?}"),
            }),
        }
    }
}

/// Publishes one slice of per-body data per step.
pub struct DataOut<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> {
    publisher: Publisher<Ipc, [T], StepHeader>,
    wake: Vec<Notifier<Ipc>>,
    n_bodies: usize,
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + Default + 'static> DataOut<T> {
    /// Publishes `items` (one per body) for `step`, time `time` \[s\].
    pub fn send(&mut self, step: u64, time: f64, items: &[T]) -> Result<(), SendError> {
        debug_assert_eq!(items.len(), self.n_bodies);
        let mut sample = self
            .publisher
            .loan_slice_uninit(items.len())
            .map_err(|e| SendError {
                what: "data sample",
                detail: format!("{e:?}"),
            })?;
        *sample.user_header_mut() = StepHeader {
            step,
            time,
            n_bodies: items.len() as u32,
            reserved: 0,
        };
        let sample = sample.write_from_slice(items);
        sample.send().map_err(|e| SendError {
            what: "data sample",
            detail: format!("{e:?}"),
        })?;
        for n in &self.wake {
            n.notify().map_err(|e| SendError {
                what: "wake-up",
                detail: format!("{e:?}"),
            })?;
        }
        Ok(())
    }
}

/// Receives per-body data, checking step, length and finiteness.
pub struct DataIn<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> {
    subscriber: Subscriber<Ipc, [T], StepHeader>,
    n_bodies: usize,
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + CheckedElement + 'static> DataIn<T> {
    /// If a sample is waiting, checks it is for `expected_step` and copies it
    /// into `out` (capacity reused); returns its header.
    pub fn try_recv_step(
        &self,
        expected_step: u64,
        out: &mut Vec<T>,
    ) -> Result<Option<StepHeader>, ReceiveError> {
        match self.subscriber.receive() {
            Ok(None) => Ok(None),
            Ok(Some(sample)) => {
                let header = *sample.user_header();
                check_sample(&header, sample.payload(), expected_step, self.n_bodies)?;
                out.clear();
                out.extend_from_slice(sample.payload());
                Ok(Some(header))
            }
            Err(e) => Err(ReceiveError::Port {
                what: T::WHAT,
                detail: format!("{e:?}"),
            }),
        }
    }
}
