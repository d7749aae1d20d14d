//! Service names and the iceoryx2 plumbing every process of the loop shares.
//!
//! All services of one run live under a per-run prefix, `teleop/<run>/…`, so that runs (and
//! tests) never see each other's channels:
//!
//! | service | pattern | publisher / notifier | subscribers / listeners |
//! |---|---|---|---|
//! | `teleop/<run>/state` | publish-subscribe of [`PlantStateMsg`] | the plant | controller, recogniser |
//! | `teleop/<run>/state/wake` | event | the plant, after each state | controller (recogniser in lockstep) |
//! | `teleop/<run>/command` | publish-subscribe of [`CommandMsg`] | the controller | plant |
//! | `teleop/<run>/command/wake` | event | the controller, after each command | plant |
//! | `teleop/<run>/intent` | publish-subscribe of [`IntentMsg`] | the recogniser | plant, controller |
//! | `teleop/<run>/intent/wake` | event | the recogniser, after each intent | plant, controller |
//! | `teleop/<run>/truth` | publish-subscribe of [`GroundTruthMsg`] (optional) | the simulator, right after each state | tools only (the Zenoh bridge, monitors) |
//! | `teleop/<run>/truth/wake` | event | the simulator, after each truth | nobody in the loop |
//!
//! The truth channel is not part of the loop: only `plant-sim` publishes it (a real driver
//! does not know the operator's intent), no process of the loop opens it, and a tool that
//! reads it attaches read-only ([`Reader::attach`]), so a run without it (a real driver)
//! differs in nothing else.
//!
//! Every publish-subscribe service allows exactly one publisher (a second process that
//! tries to publish on a channel is refused by iceoryx2), up to [`MAX_SUBSCRIBERS`]
//! subscribers, no history, and a subscriber buffer of [`SUBSCRIBER_BUFFER`] samples with
//! safe overflow (a slow reader loses the oldest samples, it never blocks the writer).
//! A subscriber ([`Inbox`]) wakes on the event service's listener, then drains its samples;
//! a realtime recogniser reads states ([`Reader`]) without listening, at a time of its own
//! choosing ([`RecognizerPorts`]), so that nothing competes with the controller between a
//! state and its command.
//!
//! Nodes are created without iceoryx2's signal handling: the processes install their own
//! ([`crate::rt::install_shutdown_handler`]) and shut down cleanly on SIGINT / SIGTERM;
//! what a killed process leaves behind is removed by [`cleanup_dead_nodes`], which every
//! process calls at start-up (so a restarted publisher is not refused by the
//! one-publisher rule because of its dead predecessor).
//!
//! A peer built against another contract version opens a service with another message
//! type name (`teleop::PlantState::v1` against `v3`); iceoryx2 refuses it and the opening
//! fails with [`ChannelError::ContractMismatch`], whose message says so.
//!
//! [`PlantStateMsg`]: crate::messages::PlantStateMsg
//! [`CommandMsg`]: crate::messages::CommandMsg
//! [`IntentMsg`]: crate::messages::IntentMsg
//! [`GroundTruthMsg`]: crate::messages::GroundTruthMsg

use crate::messages::{CommandMsg, IntentMsg, PlantStateMsg};
use core::fmt::Debug;
use core::time::Duration;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};

/// Subscribers per channel (controller, recogniser, plant's recorder, a monitor).
pub const MAX_SUBSCRIBERS: usize = 4;
/// Samples a subscriber buffers before the oldest is overwritten.
pub const SUBSCRIBER_BUFFER: usize = 16;

/// What went wrong opening the loop's channels.
#[derive(Debug, thiserror::Error)]
pub enum ChannelError {
    /// The run prefix is empty, too long or has characters other than `A–Z a–z 0–9 _ -`.
    #[error("run prefix {0:?} must be 1–64 characters of A-Z a-z 0-9 _ -")]
    Prefix(String),
    /// The service exists with another message type: the peer that created it (or this
    /// process) was built against another contract version (see
    /// [`crate::messages::CONTRACT_VERSION`]); the two cannot talk.
    #[error(
        "contract versions differ on {service}: this process speaks {ours} (contract \
         v{contract}), the peer that opened the service another message type \
         (rebuild both against the same shm-types)"
    )]
    ContractMismatch {
        /// The service.
        service: String,
        /// This process's iceoryx2 type name, e.g. `teleop::PlantState::v3`.
        ours: &'static str,
        /// This build's [`crate::messages::CONTRACT_VERSION`].
        contract: u32,
    },
    /// A read-only attach found no such channel: no loop of that run prefix is running.
    #[error("no channel {service}: is a loop with that run prefix running? (teleop-topic list)")]
    NotRunning {
        /// The service.
        service: String,
    },
    /// iceoryx2 refused an operation (the service, port or node named).
    #[error("iceoryx2: {what}: {detail}")]
    Iceoryx {
        /// What was being opened or done.
        what: String,
        /// iceoryx2's error.
        detail: String,
    },
}

// Lazy: on the tick path `what` is a `&'static str` and nothing is allocated unless an
// error actually occurs.
fn ice<E: Debug, S: Into<String>>(what: S) -> impl FnOnce(E) -> ChannelError {
    move |e| ChannelError::Iceoryx {
        what: what.into(),
        detail: format!("{e:?}"),
    }
}

/// The names of one run's services.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    /// The run prefix.
    pub run: String,
    /// Plant state channel.
    pub state: String,
    /// Command channel.
    pub command: String,
    /// Intent channel.
    pub intent: String,
    /// Ground-truth channel (optional: the simulator publishes it, nothing in the loop
    /// reads it).
    pub truth: String,
}

impl ServiceNames {
    /// The names under `teleop/<run>/`.
    pub fn new(run: &str) -> Result<ServiceNames, ChannelError> {
        let ok = !run.is_empty()
            && run.len() <= 64
            && run
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !ok {
            return Err(ChannelError::Prefix(run.to_string()));
        }
        Ok(ServiceNames {
            run: run.to_string(),
            state: format!("teleop/{run}/state"),
            command: format!("teleop/{run}/command"),
            intent: format!("teleop/{run}/intent"),
            truth: format!("teleop/{run}/truth"),
        })
    }

    /// The event service beside a channel.
    pub fn wake(channel: &str) -> String {
        format!("{channel}/wake")
    }
}

mod domain;
pub use domain::{
    cleanup_dead_nodes, local_domain, loop_config, node, DomainError, LocalDomain, LoopNode,
    ROOT_ENV,
};

/// iceoryx2's system-wide unique id of a publisher (the raw 128-bit value of its
/// `UniquePublisherId`): the sender of a sample, as its header says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct PublisherId(pub u128);

impl PublisherId {
    /// The process id of the process that created the publisher (iceoryx2 builds the id
    /// from it).
    pub fn pid(self) -> u32 {
        iceoryx2_bb_posix::unique_system_id::UniqueSystemId::from(self.0)
            .pid()
            .value() as u32
    }
}

/// The sending end of a channel: its only publisher and the notifier of its event service.
pub struct Outbox<T: Debug + ZeroCopySend + 'static> {
    service: PubSub<T>,
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
}

/// The reading end of a channel without its wake-ups: a subscriber only. A reader that
/// times its own reads (a realtime recogniser, see [`RecognizerPorts`]) is not woken by
/// this channel's publisher, which then notifies one listener fewer on its critical path.
pub struct Reader<T: Debug + ZeroCopySend + 'static> {
    service: PubSub<T>,
    subscriber: Subscriber<ipc::Service, T, ()>,
}

/// A listener of a channel's event service: the wake-ups its publisher sends after each
/// message.
pub struct WakeUps {
    listener: Listener<ipc::Service>,
    /// The listener's descriptor (readable when a wake-up is pending), for
    /// [`WakeUps::wait_until`].
    fd: i32,
}

/// The receiving end of a channel: a [`Reader`] and the [`WakeUps`] of the same channel.
/// It dereferences to its reader (`receive`, `publishers`).
pub struct Inbox<T: Debug + ZeroCopySend + 'static> {
    reader: Reader<T>,
    wake_ups: WakeUps,
}

type PubSub<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;

fn open_pubsub<T: Debug + ZeroCopySend + 'static>(
    node: &LoopNode,
    name: &str,
) -> Result<PubSub<T>, ChannelError> {
    let service_name = ServiceName::new(name).map_err(ice(format!("service name {name}")))?;
    // Several processes open the same services at once: retry while another is creating it.
    let mut last = None;
    for _ in 0..200 {
        match node
            .service_builder(&service_name)
            .publish_subscribe::<T>()
            .max_publishers(1)
            .max_subscribers(MAX_SUBSCRIBERS)
            .history_size(0)
            .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
            .enable_safe_overflow(true)
            .open_or_create()
        {
            Ok(s) => return Ok(s),
            Err(PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                PublishSubscribeOpenError::IncompatibleTypes,
            )) => {
                // Not a race to wait out: the service carries another message type.
                return Err(ChannelError::ContractMismatch {
                    service: name.to_string(),
                    // SAFETY: reading the type's name; nothing is assumed about a layout.
                    ours: unsafe { <T as ZeroCopySend>::type_name() },
                    contract: crate::messages::CONTRACT_VERSION,
                });
            }
            Err(e) => {
                last = Some(format!("{e:?}"));
                std::thread::sleep(Duration::from_millis(5));
            }
        }
    }
    Err(ChannelError::Iceoryx {
        what: format!("publish-subscribe service {name}"),
        detail: last.unwrap_or_default(),
    })
}

fn open_event(
    node: &LoopNode,
    name: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, ChannelError> {
    let name = ServiceNames::wake(name);
    let service_name = ServiceName::new(&name).map_err(ice(format!("service name {name}")))?;
    let mut last = None;
    for _ in 0..200 {
        match node
            .service_builder(&service_name)
            .event()
            .max_notifiers(MAX_SUBSCRIBERS)
            .max_listeners(MAX_SUBSCRIBERS)
            .open_or_create()
        {
            Ok(s) => return Ok(s),
            Err(e) => {
                last = Some(format!("{e:?}"));
                std::thread::sleep(Duration::from_millis(5));
            }
        }
    }
    Err(ChannelError::Iceoryx {
        what: format!("event service {name}"),
        detail: last.unwrap_or_default(),
    })
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Outbox<T> {
    /// Opens channel `name` as its (only) publisher.
    pub fn open(node: &LoopNode, name: &str) -> Result<Outbox<T>, ChannelError> {
        let service = open_pubsub::<T>(node, name)?;
        let publisher = service.publisher_builder().create().map_err(|e| {
            // The channel admits one publisher: name who holds it (iceoryx2's publisher
            // id carries the creating process's id).
            let mut holders = Vec::new();
            service.dynamic_config().list_publishers(|p| {
                holders.push(PublisherId(p.publisher_id.value()).pid());
                CallbackProgression::Continue
            });
            let held = match holders.as_slice() {
                [] => "is another process publishing?".to_string(),
                pids => format!(
                    "the channel's one publisher slot is held by pid {}; stop that process",
                    pids.iter()
                        .map(|p| p.to_string())
                        .collect::<Vec<_>>()
                        .join(", pid ")
                ),
            };
            ice(format!("publisher of {name} ({held})"))(e)
        })?;
        let notifier = open_event(node, name)?
            .notifier_builder()
            .create()
            .map_err(ice(format!("notifier of {name}")))?;
        Ok(Outbox {
            service,
            publisher,
            notifier,
        })
    }

    /// Subscribers connected to the channel now.
    pub fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Sends `message` zero-copy (loaned from shared memory, written in place) and wakes the
    /// listeners. Allocation-free.
    pub fn send(&self, message: &T) -> Result<(), ChannelError> {
        let sample = self.publisher.loan_uninit().map_err(ice("loan"))?;
        let sample = sample.write_payload(*message);
        sample.send().map_err(ice("send"))?;
        self.notifier.notify().map_err(ice("notify"))?;
        Ok(())
    }
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Reader<T> {
    /// Opens channel `name` as a subscriber, without a listener of its wake-ups.
    pub fn open(node: &LoopNode, name: &str) -> Result<Reader<T>, ChannelError> {
        let service = open_pubsub::<T>(node, name)?;
        let subscriber = service
            .subscriber_builder()
            .create()
            .map_err(ice(format!("subscriber of {name}")))?;
        Ok(Reader {
            service,
            subscriber,
        })
    }

    /// Publishers connected to the channel now (0 or 1).
    pub fn publishers(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    /// Takes the next buffered sample, if any (copied out; the shared-memory sample is
    /// released at once).
    pub fn receive(&self) -> Result<Option<T>, ChannelError> {
        Ok(self.receive_from()?.map(|(message, _)| message))
    }

    /// Takes the next buffered sample with the identity of the publisher that sent it:
    /// iceoryx2's system-wide unique publisher id from the sample header, which iceoryx2
    /// writes, not the sender's payload, so no other process can claim it (see
    /// [`crate::session`]). Allocation-free.
    pub fn receive_from(&self) -> Result<Option<(T, PublisherId)>, ChannelError> {
        match self.subscriber.receive().map_err(ice("receive"))? {
            Some(sample) => Ok(Some((
                *sample,
                PublisherId(sample.header().publisher_id().value()),
            ))),
            None => Ok(None),
        }
    }
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Reader<T> {
    /// Attaches to the *existing* channel `name` as a read-only subscriber (a monitor: it
    /// never creates the service, never publishes, and with safe overflow never slows the
    /// publisher). Fails with [`ChannelError::NotRunning`] when no loop has the channel.
    pub fn attach(node: &LoopNode, name: &str) -> Result<Reader<T>, ChannelError> {
        let service_name = ServiceName::new(name).map_err(ice(format!("service name {name}")))?;
        let service = match node
            .service_builder(&service_name)
            .publish_subscribe::<T>()
            .open()
        {
            Ok(s) => s,
            Err(PublishSubscribeOpenError::DoesNotExist) => {
                return Err(ChannelError::NotRunning {
                    service: name.to_string(),
                })
            }
            Err(PublishSubscribeOpenError::IncompatibleTypes) => {
                return Err(ChannelError::ContractMismatch {
                    service: name.to_string(),
                    // SAFETY: reading the type's name; nothing is assumed about a layout.
                    ours: unsafe { <T as ZeroCopySend>::type_name() },
                    contract: crate::messages::CONTRACT_VERSION,
                });
            }
            Err(e) => return Err(ice(format!("publish-subscribe service {name}"))(e)),
        };
        let subscriber = service.subscriber_builder().create().map_err(ice(format!(
            "subscriber of {name} (all {MAX_SUBSCRIBERS} subscriber slots taken?)"
        )))?;
        Ok(Reader {
            service,
            subscriber,
        })
    }
}

/// One loop channel found on this machine ([`running_channels`]).
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct RunningChannel {
    /// The run prefix (`teleop/<run>/…`).
    pub run: String,
    /// The channel: `state`, `command`, `intent`, `truth`.
    pub channel: String,
    /// The live processes attached to it (a channel whose processes all died has 0).
    pub live_nodes: usize,
}

/// The loop channels on this machine: every publish-subscribe service named
/// `teleop/<run>/<channel>`, sorted by run and channel.
pub fn running_channels() -> Result<Vec<RunningChannel>, ChannelError> {
    iceoryx2::prelude::set_log_level(LogLevel::Error);
    let config = loop_config().map_err(|e| ChannelError::Iceoryx {
        what: "the loop's iceoryx2 domain".into(),
        detail: e.to_string(),
    })?;
    let mut found = Vec::new();
    ipc::Service::list(config, |details| {
        let name = details.static_details.name().to_string();
        let pubsub = matches!(
            details.static_details.messaging_pattern(),
            iceoryx2::service::static_config::messaging_pattern::MessagingPattern::PublishSubscribe(
                _
            )
        );
        if let (true, Some(rest)) = (pubsub, name.strip_prefix("teleop/")) {
            if let Some((run, channel)) = rest.rsplit_once('/') {
                let live_nodes = details.dynamic_details.as_ref().map_or(0, |d| {
                    d.nodes
                        .iter()
                        .filter(|n| matches!(n, NodeState::Alive(_)))
                        .count()
                });
                found.push(RunningChannel {
                    run: run.to_string(),
                    channel: channel.to_string(),
                    live_nodes,
                });
            }
        }
        CallbackProgression::Continue
    })
    .map_err(ice("listing the services"))?;
    found.sort();
    Ok(found)
}

impl WakeUps {
    /// Opens a listener of the event service beside channel `channel`.
    pub fn open(node: &LoopNode, channel: &str) -> Result<WakeUps, ChannelError> {
        let listener = open_event(node, channel)?
            .listener_builder()
            .create()
            .map_err(ice(format!("listener of {channel}")))?;
        // SAFETY: only the number is read; the descriptor stays owned by the listener,
        // which lives as long as `self`.
        let fd = unsafe { listener.file_descriptor().native_handle() };
        Ok(WakeUps { listener, fd })
    }

    /// Waits until the publisher signals or `CLOCK_MONOTONIC` reaches `deadline_ns`, an
    /// **absolute** deadline kept by `timer` (a high-resolution timer, see
    /// [`crate::rt::DeadlineTimer`]) — unlike [`WakeUps::wait`], whose timeout iceoryx2
    /// rounds to the kernel tick. Consumes the pending wake-ups; returns whether any came.
    /// A signal ends the wait early (no wake-up). Allocation-free.
    pub fn wait_until(
        &self,
        timer: &crate::rt::DeadlineTimer,
        deadline_ns: u64,
    ) -> Result<bool, ChannelError> {
        match timer.wait_readable_until(self.fd, deadline_ns) {
            Ok(crate::rt::Wake::Ready) => {
                let mut woke = false;
                self.listener
                    .try_wait(|_| woke = true)
                    .map_err(ice("try_wait"))?;
                Ok(woke)
            }
            Ok(_) => Ok(false),
            Err(e) => Err(ChannelError::Iceoryx {
                what: "wait for a wake-up".into(),
                detail: e.to_string(),
            }),
        }
    }

    /// Waits until the publisher signals (or `timeout` passes); consumes the pending
    /// wake-ups. Returns whether any wake-up came. A signal that interrupts the wait (a
    /// shutdown request, see [`crate::rt::shutdown_requested`]) ends it early: no wake-up.
    pub fn wait(&self, timeout: Duration) -> Result<bool, ChannelError> {
        // iceoryx2 0.10 waits with SO_RCVTIMEO in whole microseconds, and a zero timeval
        // means "for ever": a timeout below 1 µs would block until the next wake-up, which
        // never comes once the publisher is dead. Round up to the next microsecond.
        let timeout = Duration::from_micros(timeout.as_nanos().div_ceil(1000) as u64);
        match self.listener.timed_wait(|_| {}, timeout) {
            Ok(n) => Ok(n > 0),
            Err(ListenerWaitError::InterruptSignal) => Ok(false),
            Err(e) => Err(ice("wait")(e)),
        }
    }

    /// Consumes pending wake-ups without blocking.
    pub fn clear(&self) -> Result<(), ChannelError> {
        self.listener.try_wait(|_| {}).map_err(ice("try_wait"))?;
        Ok(())
    }
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Inbox<T> {
    /// Opens channel `name` as a subscriber and a listener of its wake-ups.
    pub fn open(node: &LoopNode, name: &str) -> Result<Inbox<T>, ChannelError> {
        Ok(Inbox {
            reader: Reader::open(node, name)?,
            wake_ups: WakeUps::open(node, name)?,
        })
    }

    /// Waits until the publisher signals (or `timeout` passes); see [`WakeUps::wait`].
    pub fn wait(&self, timeout: Duration) -> Result<bool, ChannelError> {
        self.wake_ups.wait(timeout)
    }

    /// Waits until the publisher signals or the absolute deadline; see
    /// [`WakeUps::wait_until`].
    pub fn wait_until(
        &self,
        timer: &crate::rt::DeadlineTimer,
        deadline_ns: u64,
    ) -> Result<bool, ChannelError> {
        self.wake_ups.wait_until(timer, deadline_ns)
    }

    /// Consumes pending wake-ups without blocking.
    pub fn clear_wakeups(&self) -> Result<(), ChannelError> {
        self.wake_ups.clear()
    }
}

impl<T: Debug + ZeroCopySend + 'static> core::ops::Deref for Inbox<T> {
    type Target = Reader<T>;

    fn deref(&self) -> &Reader<T> {
        &self.reader
    }
}

/// The plant's ports: publishes states, receives commands and intents.
pub struct PlantPorts {
    /// State channel (publisher).
    pub state: Outbox<PlantStateMsg>,
    /// Command channel (subscriber).
    pub command: Inbox<CommandMsg>,
    /// Intent channel (subscriber: the plant records it and, in lockstep, waits for it).
    pub intent: Inbox<IntentMsg>,
}

impl PlantPorts {
    /// Opens the plant's side of the run's channels.
    pub fn open(node: &LoopNode, names: &ServiceNames) -> Result<PlantPorts, ChannelError> {
        Ok(PlantPorts {
            state: Outbox::open(node, &names.state)?,
            command: Inbox::open(node, &names.command)?,
            intent: Inbox::open(node, &names.intent)?,
        })
    }
}

/// The controller's ports: receives states and intents, publishes commands.
pub struct ControllerPorts {
    /// State channel (subscriber).
    pub state: Inbox<PlantStateMsg>,
    /// Intent channel (subscriber).
    pub intent: Inbox<IntentMsg>,
    /// Command channel (publisher).
    pub command: Outbox<CommandMsg>,
}

impl ControllerPorts {
    /// Opens the controller's side of the run's channels.
    pub fn open(node: &LoopNode, names: &ServiceNames) -> Result<ControllerPorts, ChannelError> {
        Ok(ControllerPorts {
            state: Inbox::open(node, &names.state)?,
            intent: Inbox::open(node, &names.intent)?,
            command: Outbox::open(node, &names.command)?,
        })
    }
}

/// The recogniser's ports: reads states, publishes intents.
///
/// Opened with [`RecognizerPorts::open`] it also listens to the state channel's wake-ups
/// (lockstep: the plant waits for each intent, so the recogniser must start at once).
/// Opened with [`RecognizerPorts::open_unwoken`] it does not: a realtime recogniser reads
/// each state half a period after it was due (`recognizer::process::Schedule::MidTick`),
/// so that on a machine with few cores it never competes with the controller between a
/// state and its command, and the plant's notify after a state wakes one listener fewer.
pub struct RecognizerPorts {
    /// State channel (subscriber).
    pub state: Reader<PlantStateMsg>,
    /// The state channel's wake-ups, unless opened with [`RecognizerPorts::open_unwoken`].
    pub state_wake_ups: Option<WakeUps>,
    /// Intent channel (publisher).
    pub intent: Outbox<IntentMsg>,
}

impl RecognizerPorts {
    /// Opens the recogniser's side of the run's channels, woken by each state.
    pub fn open(node: &LoopNode, names: &ServiceNames) -> Result<RecognizerPorts, ChannelError> {
        let mut ports = RecognizerPorts::open_unwoken(node, names)?;
        ports.state_wake_ups = Some(WakeUps::open(node, &names.state)?);
        Ok(ports)
    }

    /// Opens the recogniser's side of the run's channels without the state's wake-ups
    /// (the recogniser times its own reads).
    pub fn open_unwoken(
        node: &LoopNode,
        names: &ServiceNames,
    ) -> Result<RecognizerPorts, ChannelError> {
        Ok(RecognizerPorts {
            state: Reader::open(node, &names.state)?,
            state_wake_ups: None,
            intent: Outbox::open(node, &names.intent)?,
        })
    }
}

/// A unique run prefix: process id and monotonic time.
pub fn unique_run_prefix(tag: &str) -> String {
    let tag: String = tag
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .take(16)
        .collect();
    format!(
        "{tag}-{}-{}",
        std::process::id(),
        crate::rt::monotonic_ns() % 1_000_000_000_000
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_live_under_the_run_prefix_and_bad_prefixes_are_refused() {
        let n = ServiceNames::new("t1-x_2").unwrap();
        assert_eq!(n.state, "teleop/t1-x_2/state");
        assert_eq!(n.truth, "teleop/t1-x_2/truth");
        assert_eq!(ServiceNames::wake(&n.command), "teleop/t1-x_2/command/wake");
        for bad in ["", "a/b", "a b", &"x".repeat(65)] {
            assert!(matches!(
                ServiceNames::new(bad),
                Err(ChannelError::Prefix(_))
            ));
        }
    }

    #[test]
    fn a_message_goes_through_and_a_second_publisher_is_refused() {
        let names = ServiceNames::new(&unique_run_prefix("unit")).unwrap();
        let node = node("unit-test").unwrap();
        let out: Outbox<CommandMsg> = Outbox::open(&node, &names.command).unwrap();
        let inbox: Inbox<CommandMsg> = Inbox::open(&node, &names.command).unwrap();
        let msg = CommandMsg {
            sequence: 7,
            ..CommandMsg::default()
        };
        out.send(&msg).unwrap();
        assert!(inbox.wait(Duration::from_secs(1)).unwrap());
        assert_eq!(inbox.receive().unwrap().map(|m| m.sequence), Some(7));
        assert_eq!(inbox.receive().unwrap(), None);
        let err = match Outbox::<CommandMsg>::open(&node, &names.command) {
            Ok(_) => panic!("a second publisher was let onto the channel"),
            Err(e) => e.to_string(),
        };
        // The refusal names the holder (this very process).
        assert!(
            err.contains(&format!("held by pid {}", std::process::id())),
            "{err}"
        );
        // The sample header names the sender.
        out.send(&msg).unwrap();
        let (_, from) = inbox.receive_from().unwrap().unwrap();
        assert_eq!(from.pid(), std::process::id());
    }

    /// The state message as a peer built against contract v1 would declare it (the layout
    /// does not matter: the type name alone differs).
    #[derive(Debug, Clone, Copy, ZeroCopySend)]
    #[type_name("teleop::PlantState::v1")]
    #[repr(C)]
    struct PlantStateV1 {
        sequence: u64,
        time: f64,
    }

    #[test]
    fn a_peer_of_another_contract_version_is_refused_with_a_clear_error() {
        let names = ServiceNames::new(&unique_run_prefix("contract")).unwrap();
        let node = node("contract-test").unwrap();
        // This build's plant created the service; an old recogniser tries to subscribe.
        let _plant: Outbox<PlantStateMsg> = Outbox::open(&node, &names.state).unwrap();
        let err = match Inbox::<PlantStateV1>::open(&node, &names.state) {
            Ok(_) => panic!("a v1 subscriber was let onto the v3 state channel"),
            Err(e) => e,
        };
        assert!(
            matches!(&err, ChannelError::ContractMismatch { service, ours, contract: 3 }
                if service == &names.state && *ours == "teleop::PlantState::v1"),
            "{err:?}"
        );
        let text = err.to_string();
        assert!(text.contains("contract versions differ"), "{text}");
        assert!(text.contains(&names.state), "{text}");

        // The other way round: an old plant's service, this build's controller.
        let names = ServiceNames::new(&unique_run_prefix("contract")).unwrap();
        let _old: Outbox<PlantStateV1> = Outbox::open(&node, &names.state).unwrap();
        let started = std::time::Instant::now();
        let err = match Inbox::<PlantStateMsg>::open(&node, &names.state) {
            Ok(_) => panic!("a v3 subscriber was let onto a v1 state channel"),
            Err(e) => e,
        };
        assert!(
            matches!(&err, ChannelError::ContractMismatch { ours, .. }
                if *ours == "teleop::PlantState::v3"),
            "{err:?}"
        );
        assert!(err.to_string().contains("contract versions differ"));
        // Refused at once, not after the retries meant for a service being created.
        assert!(started.elapsed() < Duration::from_millis(500));
    }

    #[test]
    fn a_wait_shorter_than_a_microsecond_still_times_out() {
        let names = ServiceNames::new(&unique_run_prefix("unitwait")).unwrap();
        let (done, finished) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let node = node("unit-wait").unwrap();
            let inbox: Inbox<CommandMsg> = Inbox::open(&node, &names.command).unwrap();
            let woke = [1, 500, 999].map(|ns| inbox.wait(Duration::from_nanos(ns)).unwrap());
            let _ = done.send(woke);
        });
        let woke = finished
            .recv_timeout(Duration::from_secs(10))
            .expect("sub-microsecond waits return (not block for ever)");
        assert_eq!(woke, [false; 3]);
    }
}
