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
        })
    }

    /// The event service beside a channel.
    pub fn wake(channel: &str) -> String {
        format!("{channel}/wake")
    }
}

/// An iceoryx2 node of the loop (inter-process, no signal handling).
pub type LoopNode = Node<ipc::Service>;

/// Creates a node named `name` (e.g. `plant`), after removing what dead nodes left behind.
pub fn node(name: &str) -> Result<LoopNode, ChannelError> {
    cleanup_dead_nodes();
    let node_name = NodeName::new(name).map_err(ice(format!("node name {name}")))?;
    NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(ice(format!("node {name}")))
}

/// Removes the stale resources of every dead node on the machine; returns how many nodes
/// were cleaned up.
pub fn cleanup_dead_nodes() -> usize {
    // iceoryx2 warns that no config file exists (its defaults are what the loop wants).
    iceoryx2::prelude::set_log_level(LogLevel::Error);
    let mut cleaned = 0;
    let _ = Node::<ipc::Service>::list(Config::global_config(), |state| {
        if let NodeState::<ipc::Service>::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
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
        let publisher = service.publisher_builder().create().map_err(ice(format!(
            "publisher of {name} (is another process publishing?)"
        )))?;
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
        match self.subscriber.receive().map_err(ice("receive"))? {
            Some(sample) => Ok(Some(*sample)),
            None => Ok(None),
        }
    }
}

impl WakeUps {
    /// Opens a listener of the event service beside channel `channel`.
    pub fn open(node: &LoopNode, channel: &str) -> Result<WakeUps, ChannelError> {
        let listener = open_event(node, channel)?
            .listener_builder()
            .create()
            .map_err(ice(format!("listener of {channel}")))?;
        Ok(WakeUps { listener })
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
        assert!(Outbox::<CommandMsg>::open(&node, &names.command).is_err());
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
