//! The bridge process's loop: drain the loop's channels into Zenoh, and Zenoh's inbound
//! samples into the loop's channels, every poll period, in a process of its own.

use crate::cdr::CdrWriter;
use crate::native::{self, Native};
use crate::net::{Network, NetworkError};
use crate::ros;
use iceoryx2::prelude::ZeroCopySend;
use shm_types::messages::{state_flags, CommandMsg, GroundTruthMsg, IntentMsg, PlantStateMsg};
use shm_types::rt;
use shm_types::services::{self, ChannelError, Outbox, Reader, ServiceNames};
use std::time::Duration;
use zenoh::bytes::Encoding;
use zenoh::handlers::{RingChannel, RingChannelHandler};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::{Sample, SampleKind};
use zenoh::Wait;

/// A loop channel the bridge carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, clap::ValueEnum)]
pub enum Channel {
    /// The plant's state.
    State,
    /// The controller's command (drives the motors: inbound only with `--allow-commands`).
    Command,
    /// The recogniser's intent.
    Intent,
    /// The simulator's ground truth (optional: a real driver publishes none). Inbound only
    /// beside an inbound state, on a host without a plant of its own.
    Truth,
}

impl Channel {
    /// Every channel.
    pub const ALL: [Channel; 4] = [
        Channel::State,
        Channel::Command,
        Channel::Intent,
        Channel::Truth,
    ];

    /// Its name (`state`, `command`, `intent`, `truth`).
    pub fn name(self) -> &'static str {
        match self {
            Channel::State => "state",
            Channel::Command => "command",
            Channel::Intent => "intent",
            Channel::Truth => "truth",
        }
    }
}

/// What the bridge does.
#[derive(Debug, Clone)]
pub struct Options {
    /// The loop's iceoryx2 run prefix.
    pub prefix: String,
    /// The Zenoh key prefix (`teleop/<prefix>` by default).
    pub namespace: String,
    /// The Zenoh session.
    pub network: Network,
    /// Channels carried from Zenoh into the loop; every other channel goes out.
    pub inbound: Vec<Channel>,
    /// Whether an inbound command channel is allowed (it drives the motors).
    pub allow_commands: bool,
    /// The task states' names, for the intent's JSON.
    pub state_names: Vec<String>,
    /// How often the channels are drained.
    pub poll: Duration,
    /// An inbound channel silent this long (after it flowed) is said to be lost.
    pub quiet_after: Duration,
    /// How long an outbound channel may take to appear before the bridge gives up.
    pub wait_for_loop: Duration,
    /// Stop after this long (default: at the loop's end of run, or a signal).
    pub duration: Option<Duration>,
}

/// Why the bridge stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// The options contradict the rules.
    #[error("{0}")]
    Options(String),
    /// The Zenoh session.
    #[error("{0}")]
    Network(#[from] NetworkError),
    /// A Zenoh declaration failed.
    #[error("zenoh: {what}: {why}")]
    Zenoh {
        /// What was declared.
        what: String,
        /// Zenoh's reason.
        why: String,
    },
    /// The loop's channels.
    #[error("{0}")]
    Channel(#[from] ChannelError),
    /// An outbound channel never appeared.
    #[error("no channel teleop/{prefix}/{channel} after {seconds} s: is the loop running with --prefix {prefix}?")]
    NoLoop {
        /// The run prefix.
        prefix: String,
        /// The channel.
        channel: &'static str,
        /// How long the bridge waited.
        seconds: f64,
    },
}

fn zerr<E: std::fmt::Display>(what: impl Into<String>) -> impl FnOnce(E) -> BridgeError {
    move |e| BridgeError::Zenoh {
        what: what.into(),
        why: e.to_string(),
    }
}

/// What the bridge did, printed as one JSON line at exit.
#[derive(Debug, Clone, Default)]
pub struct Counters {
    /// Messages sent to Zenoh per channel (state, command, intent, truth).
    pub sent: [u64; 4],
    /// Messages received from Zenoh and published into the loop, per channel.
    pub received: [u64; 4],
    /// Inbound samples dropped as malformed (wrong size, a delete, not bytes).
    pub malformed: u64,
    /// Times an inbound channel went silent for `quiet_after` after flowing.
    pub link_losses: u64,
    /// Other bridges of this namespace seen joining / leaving (liveliness).
    pub peers_joined: u64,
    /// Other bridges seen leaving.
    pub peers_left: u64,
    /// Zenoh puts that failed.
    pub put_errors: u64,
}

/// Outbound: a reader of a loop channel (attached once the channel exists).
struct Out<T: Native + std::fmt::Debug + ZeroCopySend> {
    reader: Option<Reader<T>>,
}

impl<T: Native + std::fmt::Debug + ZeroCopySend> Out<T> {
    fn try_attach(
        &mut self,
        node: &services::LoopNode,
        names: &ServiceNames,
    ) -> Result<bool, ChannelError> {
        if self.reader.is_some() {
            return Ok(true);
        }
        let name = match T::CHANNEL {
            "state" => &names.state,
            "command" => &names.command,
            "truth" => &names.truth,
            _ => &names.intent,
        };
        match Reader::<T>::attach(node, name) {
            Ok(r) => {
                self.reader = Some(r);
                Ok(true)
            }
            Err(ChannelError::NotRunning { .. }) => Ok(false),
            Err(e) => Err(e),
        }
    }
}

/// Inbound: a Zenoh subscriber of a native key and the loop channel it feeds.
struct In<T: Native + std::fmt::Debug + ZeroCopySend> {
    key: String,
    subscriber: Subscriber<RingChannelHandler<Sample>>,
    outbox: Outbox<T>,
    last_ns: Option<u64>,
    said_quiet: bool,
}

/// How often a missing outbound channel is looked for.
const ATTACH_EVERY_NS: u64 = 50_000_000;

/// A poll period this much longer than asked is a stall.
const STALL_NS: u64 = 10_000_000;

/// States whose publish time the bridge remembers, to time the intents that answer them.
const RING: usize = 4096;

/// Runs the bridge until the loop's end of run (plus a short linger so the last answers
/// pass), `duration`, or SIGINT/SIGTERM. The Zenoh session is opened first: a bad or
/// unbindable endpoint fails here, before anything else.
pub fn run(o: &Options) -> Result<Counters, BridgeError> {
    if o.inbound.contains(&Channel::Command) && !o.allow_commands {
        return Err(BridgeError::Options(
            "--inbound command lets the network drive the motors: add --allow-commands to mean it"
                .into(),
        ));
    }
    if o.inbound.contains(&Channel::Truth) && !o.inbound.contains(&Channel::State) {
        // Where the state goes out, a plant runs here and publishes the truth itself: a
        // bridge holding the truth channel's one publisher slot would keep the simulator
        // from starting.
        return Err(BridgeError::Options(
            "--inbound truth: only beside --inbound state (a host without a plant); where the loop runs, the simulator publishes the truth itself"
                .into(),
        ));
    }
    let names = ServiceNames::new(&o.prefix)?;
    zenoh::key_expr::KeyExpr::try_from(o.namespace.clone()).map_err(|e| {
        BridgeError::Options(format!(
            "--namespace {:?}: not a Zenoh key ({e})",
            o.namespace
        ))
    })?;
    let session = o.network.open()?;
    let zid = session.zid();
    let inbound = |c: Channel| o.inbound.contains(&c);
    let ns = &o.namespace;
    let list = |inb: bool| -> String {
        let v: Vec<&str> = Channel::ALL
            .iter()
            .filter(|c| inbound(**c) == inb)
            .map(|c| c.name())
            .collect();
        if v.is_empty() {
            "none".into()
        } else {
            v.join(", ")
        }
    };
    eprintln!(
        "teleop-bridge: zenoh {:?} {zid} listening on [{}] connecting to [{}]; namespace {ns}; out: {}; in: {}",
        o.network.mode,
        o.network.listen.join(", "),
        o.network.connect.join(", "),
        list(false),
        list(true)
    );
    if !ros::is_ros_namespace(ns) {
        eprintln!(
            "teleop-bridge: note: namespace {ns} is not a valid ROS 2 namespace (ROS names allow A-Z a-z 0-9 _ only): a ROS 2 system will not see these topics; give --namespace teleop/<name>"
        );
    }

    // Liveliness: this bridge's token, and the other bridges' joins and leaves, said when
    // they happen (Zenoh drops a token as soon as its connection closes, or after the
    // 1 s lease when the peer falls silent).
    let _token = session
        .liveliness()
        .declare_token(format!("{ns}/bridges/{zid}"))
        .wait()
        .map_err(zerr("liveliness token"))?;
    let peers = std::sync::Arc::new([
        std::sync::atomic::AtomicU64::new(0),
        std::sync::atomic::AtomicU64::new(0),
    ]);
    let me = format!("{ns}/bridges/{zid}");
    let p = peers.clone();
    let _peer_watch = session
        .liveliness()
        .declare_subscriber(format!("{ns}/bridges/*"))
        .history(true)
        .callback(move |s: Sample| {
            let key = s.key_expr().as_str();
            if key == me {
                return;
            }
            let at = rt::monotonic_ns() as f64 * 1e-6;
            match s.kind() {
                SampleKind::Put => {
                    p[0].fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    eprintln!("teleop-bridge: peer bridge {key} up (t {at:.1} ms)");
                }
                SampleKind::Delete => {
                    p[1].fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    eprintln!("teleop-bridge: peer bridge {key} gone (t {at:.1} ms)");
                }
            }
        })
        .wait()
        .map_err(zerr("liveliness subscriber"))?;

    let node = services::node(&format!("bridge-{}", std::process::id()))?;
    let publisher = |key: String, encoding: Encoding, priority: Priority| {
        session
            .declare_publisher(key.clone())
            .encoding(encoding)
            .congestion_control(CongestionControl::Drop)
            .priority(priority)
            .express(true)
            .wait()
            .map_err(zerr(format!("publisher {key}")))
    };
    let cdr = || Encoding::APPLICATION_CDR;
    let raw = || Encoding::ZENOH_BYTES;
    let rt_prio = Priority::RealTime;
    let mon_prio = Priority::DataHigh;

    // Outbound publishers (declared for the channels that go out).
    struct StateOut {
        native: Publisher<'static>,
        joints: Publisher<'static>,
        wrench: Publisher<'static>,
        pose: Publisher<'static>,
    }
    let state_out = if inbound(Channel::State) {
        None
    } else {
        Some(StateOut {
            native: publisher(native::key(ns, "state"), raw(), rt_prio)?,
            joints: publisher(format!("{ns}/joint_states"), cdr(), mon_prio)?,
            wrench: publisher(format!("{ns}/wrench"), cdr(), mon_prio)?,
            pose: publisher(format!("{ns}/tool_pose"), cdr(), mon_prio)?,
        })
    };
    let command_out = if inbound(Channel::Command) {
        None
    } else {
        Some((
            publisher(native::key(ns, "command"), raw(), rt_prio)?,
            publisher(format!("{ns}/joint_commands"), cdr(), mon_prio)?,
        ))
    };
    let intent_out = if inbound(Channel::Intent) {
        None
    } else {
        Some((
            publisher(native::key(ns, "intent"), raw(), rt_prio)?,
            publisher(format!("{ns}/intent"), Encoding::APPLICATION_JSON, mon_prio)?,
        ))
    };
    // The truth is for monitors alone (nobody's deadline waits for it): monitor priority
    // for both of its keys. A loop without it (a real driver) never creates the channel,
    // and the bridge only keeps looking for it.
    let truth_out = if inbound(Channel::Truth) {
        None
    } else {
        Some((
            publisher(native::key(ns, "truth"), raw(), mon_prio)?,
            publisher(format!("{ns}/truth"), Encoding::APPLICATION_JSON, mon_prio)?,
        ))
    };
    let mut states = Out::<PlantStateMsg> { reader: None };
    let mut commands = Out::<CommandMsg> { reader: None };
    let mut intents = Out::<IntentMsg> { reader: None };
    let mut truths = Out::<GroundTruthMsg> { reader: None };

    // Inbound subscribers, each into its loop channel (this bridge is its only publisher).
    fn inbound_port<T: Native + std::fmt::Debug + ZeroCopySend>(
        session: &zenoh::Session,
        node: &services::LoopNode,
        ns: &str,
        channel: &str,
    ) -> Result<In<T>, BridgeError> {
        let key = native::key(ns, T::CHANNEL);
        let subscriber = session
            .declare_subscriber(key.clone())
            .with(RingChannel::new(64))
            .wait()
            .map_err(zerr(format!("subscriber {key}")))?;
        Ok(In {
            key,
            subscriber,
            outbox: Outbox::<T>::open(node, channel)?,
            last_ns: None,
            said_quiet: false,
        })
    }
    let mut state_in = if inbound(Channel::State) {
        Some(inbound_port::<PlantStateMsg>(
            &session,
            &node,
            ns,
            &names.state,
        )?)
    } else {
        None
    };
    let mut command_in = if inbound(Channel::Command) {
        Some(inbound_port::<CommandMsg>(
            &session,
            &node,
            ns,
            &names.command,
        )?)
    } else {
        None
    };
    let mut intent_in = if inbound(Channel::Intent) {
        Some(inbound_port::<IntentMsg>(
            &session,
            &node,
            ns,
            &names.intent,
        )?)
    } else {
        None
    };
    let mut truth_in = if inbound(Channel::Truth) {
        Some(inbound_port::<GroundTruthMsg>(
            &session,
            &node,
            ns,
            &names.truth,
        )?)
    } else {
        None
    };

    let mut c = Counters::default();
    let mut w = CdrWriter::default();
    let mut published = vec![(u64::MAX, 0u64); RING];
    let mut round_trip = hdrhistogram::Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)
        .expect("valid histogram bounds");
    let mut said_malformed = false;
    let started = rt::monotonic_ns();
    let mut next = started;
    let poll_ns = o.poll.as_nanos() as u64;
    let mut end_of_run_at: Option<u64> = None;
    let linger_ns = 300_000_000;
    let mut next_attach = started;
    // Poll periods that overran by more than STALL_NS (the bridge was not scheduled, or a
    // call blocked): counted, and the longest kept, for the summary.
    let (mut stalls, mut longest_ns) = (0u64, 0u64);

    loop {
        let now = rt::monotonic_ns();
        if rt::shutdown_requested()
            || o.duration
                .is_some_and(|d| now - started >= d.as_nanos() as u64)
            || end_of_run_at.is_some_and(|t| now - t >= linger_ns)
        {
            break;
        }
        // Outbound: attach once the channels exist (looked for every 50 ms: a channel that
        // never comes, e.g. the command on a recogniser's host, costs nothing), then drain.
        if now >= next_attach {
            next_attach = now + ATTACH_EVERY_NS;
            let found = [
                state_out.is_some()
                    && states.reader.is_none()
                    && states.try_attach(&node, &names)?,
                command_out.is_some()
                    && commands.reader.is_none()
                    && commands.try_attach(&node, &names)?,
                intent_out.is_some()
                    && intents.reader.is_none()
                    && intents.try_attach(&node, &names)?,
                truth_out.is_some()
                    && truths.reader.is_none()
                    && truths.try_attach(&node, &names)?,
            ];
            for (channel, found) in Channel::ALL.iter().zip(found) {
                if found {
                    eprintln!(
                        "teleop-bridge: attached to the loop's {} channel (run prefix {})",
                        channel.name(),
                        o.prefix
                    );
                }
            }
            let any_attached = states.reader.is_some()
                || commands.reader.is_some()
                || intents.reader.is_some()
                || truths.reader.is_some()
                || (state_out.is_none()
                    && command_out.is_none()
                    && intent_out.is_none()
                    && truth_out.is_none());
            if !any_attached && now - started > o.wait_for_loop.as_nanos() as u64 {
                return Err(BridgeError::NoLoop {
                    prefix: o.prefix.clone(),
                    channel: Channel::ALL
                        .iter()
                        .find(|c| !inbound(**c))
                        .map_or("state", |c| c.name()),
                    seconds: o.wait_for_loop.as_secs_f64(),
                });
            }
        }
        if let (Some(out), Some(r)) = (&state_out, &states.reader) {
            while let Some(s) = r.receive()? {
                published[(s.sequence as usize) % RING] = (s.sequence, s.publish_ns);
                let ok = out.native.put(s.as_bytes()).wait().is_ok()
                    & out.joints.put(ros::joint_state(&mut w, &s)).wait().is_ok()
                    & out
                        .wrench
                        .put(ros::wrench_stamped(&mut w, &s))
                        .wait()
                        .is_ok()
                    & out.pose.put(ros::pose_stamped(&mut w, &s)).wait().is_ok();
                c.sent[0] += 1;
                c.put_errors += u64::from(!ok);
                if s.flags & state_flags::END_OF_RUN != 0 {
                    end_of_run_at.get_or_insert(now);
                }
            }
        }
        if let (Some((native, ros_pub)), Some(r)) = (&command_out, &commands.reader) {
            while let Some(m) = r.receive()? {
                let ok = native.put(m.as_bytes()).wait().is_ok()
                    & ros_pub.put(ros::joint_command(&mut w, &m)).wait().is_ok();
                c.sent[1] += 1;
                c.put_errors += u64::from(!ok);
            }
        }
        if let (Some((native, json)), Some(r)) = (&intent_out, &intents.reader) {
            while let Some(m) = r.receive()? {
                let ok = native.put(m.as_bytes()).wait().is_ok()
                    & json
                        .put(ros::intent_json(&m, &o.state_names))
                        .wait()
                        .is_ok();
                c.sent[2] += 1;
                c.put_errors += u64::from(!ok);
            }
        }
        if let (Some((native, json)), Some(r)) = (&truth_out, &truths.reader) {
            while let Some(t) = r.receive()? {
                let ok = native.put(t.as_bytes()).wait().is_ok()
                    & json.put(ros::truth_json(&t, &o.state_names)).wait().is_ok();
                c.sent[3] += 1;
                c.put_errors += u64::from(!ok);
            }
        }

        // Inbound: decode (a wrong size is malformed), then publish into the loop.
        let mut malformed = |key: &str, got: usize, want: usize, c: &mut Counters| {
            c.malformed += 1;
            if !said_malformed {
                said_malformed = true;
                eprintln!(
                    "teleop-bridge: malformed sample on {key}: {got} bytes, a message has {want}: dropped and counted (said once)"
                );
            }
        };
        if let Some(p) = &mut state_in {
            while let Ok(Some(sample)) = p.subscriber.try_recv() {
                match take::<PlantStateMsg>(&sample) {
                    Ok(s) => {
                        p.outbox.send(&s)?;
                        p.last_ns = Some(now);
                        c.received[0] += 1;
                        if s.flags & state_flags::END_OF_RUN != 0 {
                            end_of_run_at.get_or_insert(now);
                        }
                    }
                    Err(got) => {
                        malformed(&p.key, got, std::mem::size_of::<PlantStateMsg>(), &mut c)
                    }
                }
            }
        }
        if let Some(p) = &mut command_in {
            while let Ok(Some(sample)) = p.subscriber.try_recv() {
                match take::<CommandMsg>(&sample) {
                    Ok(m) => {
                        p.outbox.send(&m)?;
                        p.last_ns = Some(now);
                        c.received[1] += 1;
                    }
                    Err(got) => malformed(&p.key, got, std::mem::size_of::<CommandMsg>(), &mut c),
                }
            }
        }
        if let Some(p) = &mut intent_in {
            while let Ok(Some(sample)) = p.subscriber.try_recv() {
                match take::<IntentMsg>(&sample) {
                    Ok(mut m) => {
                        // The remote host's clock means nothing here: the intent was sent
                        // on this host's channel now.
                        m.send_ns = rt::monotonic_ns();
                        p.outbox.send(&m)?;
                        p.last_ns = Some(now);
                        c.received[2] += 1;
                        let (seq, publish_ns) = published[(m.sequence as usize) % RING];
                        if seq == m.sequence && m.send_ns > publish_ns {
                            let _ = round_trip.record(m.send_ns - publish_ns);
                        }
                    }
                    Err(got) => malformed(&p.key, got, std::mem::size_of::<IntentMsg>(), &mut c),
                }
            }
        }
        if let Some(p) = &mut truth_in {
            while let Ok(Some(sample)) = p.subscriber.try_recv() {
                match take::<GroundTruthMsg>(&sample) {
                    Ok(t) => {
                        p.outbox.send(&t)?;
                        p.last_ns = Some(now);
                        c.received[3] += 1;
                    }
                    Err(got) => {
                        malformed(&p.key, got, std::mem::size_of::<GroundTruthMsg>(), &mut c)
                    }
                }
            }
        }

        // A silent inbound channel: the link or the remote side is gone.
        if end_of_run_at.is_none() {
            let quiet_ns = o.quiet_after.as_nanos() as u64;
            let checks: [(&str, Option<(&mut Option<u64>, &mut bool)>); 4] = [
                (
                    "state",
                    state_in
                        .as_mut()
                        .map(|p| (&mut p.last_ns, &mut p.said_quiet)),
                ),
                (
                    "command",
                    command_in
                        .as_mut()
                        .map(|p| (&mut p.last_ns, &mut p.said_quiet)),
                ),
                (
                    "intent",
                    intent_in
                        .as_mut()
                        .map(|p| (&mut p.last_ns, &mut p.said_quiet)),
                ),
                (
                    "truth",
                    truth_in
                        .as_mut()
                        .map(|p| (&mut p.last_ns, &mut p.said_quiet)),
                ),
            ];
            for (name, check) in checks {
                let Some((last, said)) = check else { continue };
                let Some(last_ns) = *last else { continue };
                let gap = now.saturating_sub(last_ns);
                if gap >= quiet_ns && !*said {
                    *said = true;
                    c.link_losses += 1;
                    eprintln!(
                        "teleop-bridge: no {name} from the network for {} ms: link or remote side lost (t {:.1} ms)",
                        gap / 1_000_000,
                        now as f64 * 1e-6
                    );
                } else if gap < quiet_ns && *said {
                    *said = false;
                    eprintln!(
                        "teleop-bridge: {name} from the network again (t {:.1} ms)",
                        now as f64 * 1e-6
                    );
                }
            }
        }

        next += poll_ns;
        let now = rt::monotonic_ns();
        let late_ns = now.saturating_sub(next);
        longest_ns = longest_ns.max(late_ns);
        stalls += u64::from(late_ns > STALL_NS);
        if next < now {
            next = now + poll_ns;
        }
        rt::sleep_until_ns(next);
    }

    c.peers_joined = peers[0].load(std::sync::atomic::Ordering::Relaxed);
    c.peers_left = peers[1].load(std::sync::atomic::Ordering::Relaxed);
    let latency = (!round_trip.is_empty()).then(|| {
        serde_json::json!({
            "what": "state published in this loop -> its intent back in this loop's intent channel, us",
            "count": round_trip.len(),
            "p50_us": round_trip.value_at_quantile(0.5) as f64 * 1e-3,
            "p99_us": round_trip.value_at_quantile(0.99) as f64 * 1e-3,
            "p999_us": round_trip.value_at_quantile(0.999) as f64 * 1e-3,
            "max_us": round_trip.max() as f64 * 1e-3,
        })
    });
    let summary = serde_json::json!({
        "sent": {"state": c.sent[0], "command": c.sent[1], "intent": c.sent[2], "truth": c.sent[3]},
        "received": {
            "state": c.received[0], "command": c.received[1], "intent": c.received[2],
            "truth": c.received[3],
        },
        "malformed": c.malformed,
        "link_losses": c.link_losses,
        "peers_joined": c.peers_joined,
        "peers_left": c.peers_left,
        "put_errors": c.put_errors,
        "stalls": stalls,
        "longest_overrun_ms": longest_ns as f64 * 1e-6,
        "round_trip": latency,
    });
    eprintln!("teleop-bridge: summary {summary}");
    drop(session);
    Ok(c)
}

/// The message of a native sample, or the payload's size when it is not one.
fn take<T: Native>(sample: &Sample) -> Result<T, usize> {
    if sample.kind() != SampleKind::Put {
        return Err(0);
    }
    let bytes = sample.payload().to_bytes();
    T::from_bytes(&bytes).ok_or(bytes.len())
}
