//! The live view: a Foxglove WebSocket server fed from the loop's channels.

use crate::events::{Level, LogLine, LoopEvents};
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use serde_json::{json, Value};
use shm_types::arm::ArmDescription;
use shm_types::messages::{CommandMsg, IntentMsg, PlantStateMsg};
use shm_types::services::{ChannelError, LoopNode, Reader, ServiceNames};
use shm_types::task::TaskDescription;
use std::net::{SocketAddr, ToSocketAddrs};
use std::sync::Arc;
use std::time::{Duration, Instant};
use teleop_record::foxglove::{self as scene_topics, Scene};
use teleop_record::JsonLine;

/// Topic of the recogniser's estimate with named probabilities (plots).
pub const TOPIC_ESTIMATE: &str = "/teleop/estimate";
/// Topic of the loop's log lines (`foxglove.Log`).
pub const TOPIC_LOG: &str = "/log";
/// Topic of the view's own status (what it received, lost, sent).
pub const TOPIC_STATUS: &str = "/view/status";

/// The fixture entity's fastest rate in the live view, per second.
const FIXTURE_HZ: f64 = 20.0;

/// Why the view cannot start or stopped.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// `--listen` is not an address.
    #[error("--listen {value:?}: not HOST:PORT ({detail})")]
    Address {
        /// As given.
        value: String,
        /// Why.
        detail: String,
    },
    /// The address could not be bound (in use, not this machine's).
    #[error("--listen {addr}: cannot serve the live view there: {detail}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The system's reason.
        detail: String,
    },
    /// `--scene-hz` out of range.
    #[error("--scene-hz {0}: must be a finite rate in (0, 1000] Hz")]
    SceneRate(f64),
    /// The loop's channels did not appear.
    #[error("run prefix {prefix}: no running loop to attach to within {waited_s} s ({source})")]
    NoLoop {
        /// The run prefix.
        prefix: String,
        /// How long the view waited, s.
        waited_s: f64,
        /// The last attach error.
        source: ChannelError,
    },
    /// Reading a channel failed.
    #[error("{0}")]
    Channel(#[from] ChannelError),
    /// The SDK refused a channel (a bug here: the topics are fixed).
    #[error("foxglove channel {topic}: {detail}")]
    Foxglove {
        /// The topic.
        topic: &'static str,
        /// The SDK's error.
        detail: String,
    },
}

/// What the view shows and where it listens.
#[derive(Debug, Clone)]
pub struct ViewConfig {
    /// The loop's run prefix.
    pub prefix: String,
    /// Where the WebSocket server listens (port 0: any free port).
    pub listen: SocketAddr,
    /// Frames of the 3D scene per second of wall-clock time.
    pub scene_hz: f64,
    /// The arm (its DH chain for the frame transforms).
    pub arm: ArmDescription,
    /// The task (reference path, fixture primitives, state names).
    pub task: TaskDescription,
    /// How long to wait for the loop's channels to appear.
    pub wait: Duration,
    /// How long to keep serving after the run's last state.
    pub linger: Duration,
}

/// Parses `HOST:PORT` (an IP address or a name that resolves, e.g. `localhost:8765`).
pub fn parse_listen(value: &str) -> Result<SocketAddr, ViewError> {
    let err = |detail: String| ViewError::Address {
        value: value.to_string(),
        detail,
    };
    if let Ok(a) = value.parse::<SocketAddr>() {
        return Ok(a);
    }
    value
        .to_socket_addrs()
        .map_err(|e| err(e.to_string()))?
        .next()
        .ok_or_else(|| err("resolves to no address".into()))
}

/// Received, lost (sequence gaps: the view fell behind and its subscriber buffer dropped the
/// oldest) and last sequence of one channel.
#[derive(Debug, Default, Clone, Copy)]
struct Counts {
    received: u64,
    lost: u64,
    last: Option<u64>,
}

impl Counts {
    /// A message of `sequence`; `skipped` is how many sequences its publisher says it
    /// skipped on purpose since the last one (the recogniser's superseded and lost
    /// states: no intent of theirs was ever sent).
    fn push(&mut self, sequence: u64, skipped: u64) {
        self.received += 1;
        if let Some(last) = self.last {
            if sequence > last + 1 {
                self.lost += (sequence - last - 1).saturating_sub(skipped);
            }
        }
        self.last = Some(sequence);
    }
}

/// The SDK's channels, by topic.
struct Channels {
    state: Arc<RawChannel>,
    command: Arc<RawChannel>,
    intent: Arc<RawChannel>,
    tf: Arc<RawChannel>,
    tool_pose: Arc<RawChannel>,
    scene: Arc<RawChannel>,
    estimate: Arc<RawChannel>,
    log: Arc<RawChannel>,
    status: Arc<RawChannel>,
}

fn channel(
    ctx: &Arc<Context>,
    topic: &'static str,
    schema_name: &str,
    schema: String,
) -> Result<Arc<RawChannel>, ViewError> {
    ChannelBuilder::new(topic)
        .context(ctx)
        .message_encoding("json")
        .schema(Schema::new(schema_name, "jsonschema", schema.into_bytes()))
        .build_raw()
        .map_err(|e| ViewError::Foxglove {
            topic,
            detail: e.to_string(),
        })
}

/// The schema of [`TOPIC_ESTIMATE`]: one probability per state name.
fn estimate_schema(state_names: &[String]) -> String {
    let num = json!({"type": ["number", "null"]});
    let props: serde_json::Map<String, Value> = state_names
        .iter()
        .map(|n| (n.clone(), num.clone()))
        .collect();
    json!({"$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "teleop.Estimate", "type": "object",
        "description": "The recogniser's estimate: each task state's probability by name, the CUSUM statistic",
        "properties": {
            "timestamp": time_schema(),
            "time": {"type": ["number", "null"], "description": "simulated time of the state used, s"},
            "most_probable": {"type": "string"},
            "probability": {"type": ["number", "null"], "description": "the most probable state's"},
            "probabilities": {"type": "object", "properties": props, "required": state_names},
            "cusum_statistic": {"type": ["number", "null"], "description": "g_t of the gesteme restarts"},
            "cusum_alarm": {"type": "boolean"},
        },
        "required": ["timestamp", "time", "most_probable", "probability", "probabilities", "cusum_statistic", "cusum_alarm"]})
    .to_string()
}

fn time_schema() -> Value {
    json!({"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}, "required": ["sec", "nsec"]})
}

fn log_schema() -> String {
    json!({"$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "foxglove.Log", "type": "object",
        "properties": {
            "timestamp": time_schema(),
            "level": {"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
            "message": {"type": "string"}, "name": {"type": "string"},
            "file": {"type": "string"}, "line": {"type": "integer"}},
        "required": ["timestamp", "level", "message", "name", "file", "line"]})
    .to_string()
}

fn status_schema() -> String {
    let per_channel = json!({"type": "object", "properties": {
        "state": {"type": "integer"}, "command": {"type": "integer"}, "intent": {"type": "integer"}},
        "required": ["state", "command", "intent"]});
    json!({"$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "teleop.ViewStatus", "type": "object",
        "description": "The live view's own figures since it attached",
        "properties": {
            "timestamp": time_schema(),
            "clients": {"type": "integer"},
            "received": per_channel, "lost": per_channel,
            "scene_frames": {"type": "integer", "description": "3D frames sent"},
            "scene_hz": {"type": "number", "description": "the 3D scene's configured rate"}},
        "required": ["timestamp", "clients", "received", "lost", "scene_frames", "scene_hz"]})
    .to_string()
}

/// A finite number, or null.
fn num(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else {
        Value::Null
    }
}

/// The running view: the server bound, waiting for or attached to the loop.
pub struct LiveView {
    /// The SDK's context of our channels (the server holds it weakly: kept alive here).
    _context: Arc<Context>,
    config: ViewConfig,
    addr: SocketAddr,
    server: foxglove::WebSocketServerHandle,
    channels: Channels,
    scene: Scene,
    events: LoopEvents,
    state_names: Vec<String>,
    gesteme_names: Vec<String>,
    wall_offset_ns: i128,
    counts: [Counts; 3],
    scene_frames: u64,
    /// Lost messages already said in the log.
    lost_said: u64,
    /// The recogniser's superseded + lost states at its last intent.
    intent_skips: u64,
    started: Instant,
    lines: Vec<LogLine>,
    buffer: Vec<u8>,
}

impl LiveView {
    /// Binds the server and advertises every channel (nothing attached to the loop yet):
    /// an address in use fails here, before anything else.
    pub fn bind(config: ViewConfig) -> Result<LiveView, ViewError> {
        if !(config.scene_hz.is_finite() && config.scene_hz > 0.0 && config.scene_hz <= 1000.0) {
            return Err(ViewError::SceneRate(config.scene_hz));
        }
        let ctx = Context::new();
        let state_names: Vec<String> = config.task.states.iter().map(|s| s.name.clone()).collect();
        let gesteme_names: Vec<String> = config
            .task
            .gestemes
            .iter()
            .map(|g| g.name.clone())
            .collect();
        let [state, command, intent, _truth] = teleop_record::loop_schemas();
        let [tf, tool_pose, scene] = scene_topics::schemas();
        let channels = Channels {
            state: channel(&ctx, state.0, state.1, state.2)?,
            command: channel(&ctx, command.0, command.1, command.2)?,
            intent: channel(&ctx, intent.0, intent.1, intent.2)?,
            tf: channel(&ctx, tf.0, tf.1, tf.2)?,
            tool_pose: channel(&ctx, tool_pose.0, tool_pose.1, tool_pose.2)?,
            scene: channel(&ctx, scene.0, scene.1, scene.2)?,
            estimate: channel(
                &ctx,
                TOPIC_ESTIMATE,
                "teleop.Estimate",
                estimate_schema(&state_names),
            )?,
            log: channel(&ctx, TOPIC_LOG, "foxglove.Log", log_schema())?,
            status: channel(&ctx, TOPIC_STATUS, "teleop.ViewStatus", status_schema())?,
        };
        let server = WebSocketServer::new()
            .name(format!("teleop-view {}", config.prefix))
            .bind(config.listen.ip().to_string(), config.listen.port())
            .context(&ctx)
            .start_blocking()
            .map_err(|e| ViewError::Bind {
                addr: config.listen,
                detail: match e {
                    foxglove::FoxgloveError::Bind(io) => io.to_string(),
                    other => other.to_string(),
                },
            })?;
        let addr = SocketAddr::new(config.listen.ip(), server.port());
        let scene = Scene::with_rates(
            config.arm.clone(),
            Some(&config.task),
            config.scene_hz,
            FIXTURE_HZ,
        );
        Ok(LiveView {
            _context: ctx,
            events: LoopEvents::new(state_names.clone()),
            config,
            addr,
            server,
            channels,
            scene,
            state_names,
            gesteme_names,
            wall_offset_ns: teleop_record::wall_clock_offset_ns(),
            counts: [Counts::default(); 3],
            scene_frames: 0,
            lost_said: 0,
            intent_skips: 0,
            started: Instant::now(),
            lines: Vec::with_capacity(16),
            buffer: Vec::with_capacity(8192),
        })
    }

    /// The address served (the port the system chose for port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The URL to open in Foxglove.
    pub fn url(&self) -> String {
        format!("ws://{}", self.addr)
    }

    /// Waits for the loop's channels, then serves until the run ends (+ linger) or a
    /// shutdown signal; prints a status line on stderr every second.
    pub fn run(mut self) -> Result<(), ViewError> {
        let names = ServiceNames::new(&self.config.prefix)?;
        let node = shm_types::services::node(&format!("view-{}", std::process::id()))?;
        let (states, commands, intents) = self.attach(&node, &names)?;
        self.say(LogLine {
            level: Level::Info,
            name: "view",
            message: format!("attached to run {}", self.config.prefix),
        });
        let mut next_second = Instant::now() + Duration::from_secs(1);
        let mut ended_at: Option<Instant> = None;
        while !shm_types::rt::shutdown_requested() {
            let busy = self.poll(&states, &commands, &intents)?;
            let now = Instant::now();
            if now >= next_second {
                next_second += Duration::from_secs(1);
                self.second();
            }
            if self.events.ended() && ended_at.is_none() {
                ended_at = Some(now);
            }
            if ended_at.is_some_and(|t| now.duration_since(t) >= self.config.linger) {
                break;
            }
            if !busy {
                std::thread::sleep(Duration::from_micros(500));
            }
        }
        eprintln!("teleop-view: {}", self.status_line());
        Ok(())
    }

    fn attach(
        &self,
        node: &LoopNode,
        names: &ServiceNames,
    ) -> Result<(Reader<PlantStateMsg>, Reader<CommandMsg>, Reader<IntentMsg>), ViewError> {
        let since = Instant::now();
        loop {
            let attempt = (|| {
                Ok::<_, ChannelError>((
                    Reader::attach(node, &names.state)?,
                    Reader::attach(node, &names.command)?,
                    Reader::attach(node, &names.intent)?,
                ))
            })();
            match attempt {
                Ok(r) => return Ok(r),
                Err(e)
                    if since.elapsed() >= self.config.wait
                        || shm_types::rt::shutdown_requested() =>
                {
                    return Err(ViewError::NoLoop {
                        prefix: self.config.prefix.clone(),
                        waited_s: since.elapsed().as_secs_f64().round(),
                        source: e,
                    })
                }
                Err(_) => std::thread::sleep(Duration::from_millis(50)),
            }
        }
    }

    fn wall(&self, monotonic_ns: u64) -> u64 {
        (i128::from(monotonic_ns) + self.wall_offset_ns).clamp(0, i128::from(u64::MAX)) as u64
    }

    fn now_wall(&self) -> u64 {
        self.wall(shm_types::rt::monotonic_ns())
    }

    /// The view's own clock, s (the 3D scene is thinned on it).
    fn clock_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    fn send(channel: &RawChannel, bytes: &[u8], wall_ns: u64) {
        channel.log_with_meta(
            bytes,
            PartialMetadata {
                log_time: Some(wall_ns),
            },
        );
    }

    fn send_value(channel: &RawChannel, buffer: &mut Vec<u8>, v: &Value, wall_ns: u64) {
        buffer.clear();
        if serde_json::to_writer(&mut *buffer, v).is_ok() {
            Self::send(channel, buffer, wall_ns);
        }
    }

    /// Takes every buffered message of the three channels; true when there was any. Plots
    /// get every message; the 3D scene is built from the newest state only (at its rate).
    fn poll(
        &mut self,
        states: &Reader<PlantStateMsg>,
        commands: &Reader<CommandMsg>,
        intents: &Reader<IntentMsg>,
    ) -> Result<bool, ViewError> {
        let mut busy = false;
        let mut newest: Option<PlantStateMsg> = None;
        while let Some(s) = states.receive()? {
            busy = true;
            self.counts[0].push(s.sequence, 0);
            let mut lines = std::mem::take(&mut self.lines);
            self.events.on_state(&s, &mut lines);
            for l in lines.drain(..) {
                self.say(l);
            }
            self.lines = lines;
            if self.channels.state.has_sinks() {
                Self::send(
                    &self.channels.state,
                    s.json_line().as_bytes(),
                    self.wall(s.publish_ns),
                );
            }
            newest = Some(s);
        }
        if let Some(s) = newest {
            let wall = self.wall(s.publish_ns);
            let clock = self.clock_s();
            for (topic, message) in self.scene.on_state_at(&s, wall, clock) {
                let ch = match topic {
                    scene_topics::TOPIC_TF => {
                        self.scene_frames += 1;
                        &self.channels.tf
                    }
                    scene_topics::TOPIC_TOOL_POSE => &self.channels.tool_pose,
                    _ => &self.channels.scene,
                };
                if ch.has_sinks() {
                    Self::send_value(ch, &mut self.buffer, &message, wall);
                }
            }
        }
        while let Some(c) = commands.receive()? {
            busy = true;
            self.counts[1].push(c.sequence, 0);
            let mut lines = std::mem::take(&mut self.lines);
            self.events.on_command(&c, &mut lines);
            for l in lines.drain(..) {
                self.say(l);
            }
            self.lines = lines;
            if self.channels.command.has_sinks() {
                Self::send(
                    &self.channels.command,
                    c.json_line().as_bytes(),
                    self.wall(c.send_ns),
                );
            }
        }
        while let Some(i) = intents.receive()? {
            busy = true;
            let not_sent = (i.superseded_states + i.lost_states).saturating_sub(self.intent_skips);
            self.intent_skips = i.superseded_states + i.lost_states;
            self.counts[2].push(i.sequence, not_sent);
            let wall = self.wall(i.send_ns);
            let mut lines = std::mem::take(&mut self.lines);
            self.events.on_intent(&i, &mut lines);
            for l in lines.drain(..) {
                self.say(l);
            }
            self.lines = lines;
            if self.channels.intent.has_sinks() {
                self.buffer.clear();
                if teleop_record::write_intent_json(
                    &mut self.buffer,
                    &i,
                    &self.state_names,
                    &self.gesteme_names,
                )
                .is_ok()
                {
                    Self::send(&self.channels.intent, &self.buffer, wall);
                }
            }
            if self.channels.estimate.has_sinks() {
                let v = self.estimate(&i, wall);
                Self::send_value(&self.channels.estimate, &mut self.buffer, &v, wall);
            }
            let clock = self.clock_s();
            if let Some((_, message)) = self.scene.on_intent_at(&i, wall, clock) {
                if self.channels.scene.has_sinks() {
                    Self::send_value(&self.channels.scene, &mut self.buffer, &message, wall);
                }
            }
        }
        Ok(busy)
    }

    fn estimate(&self, i: &IntentMsg, wall_ns: u64) -> Value {
        let probabilities: serde_json::Map<String, Value> = self
            .state_names
            .iter()
            .enumerate()
            .map(|(k, n)| (n.clone(), num(i.state_probs.get(k).copied().unwrap_or(0.0))))
            .collect();
        let k = i.most_probable as usize;
        json!({
            "timestamp": scene_topics::time(wall_ns),
            "time": num(i.time),
            "most_probable": self.state_names.get(k).cloned().unwrap_or_else(|| format!("state {k}")),
            "probability": num(i.state_probs.get(k).copied().unwrap_or(f64::NAN)),
            "probabilities": probabilities,
            "cusum_statistic": num(i.cusum_statistic),
            "cusum_alarm": i.cusum_alarm != 0,
        })
    }

    fn say(&mut self, line: LogLine) {
        let wall = self.now_wall();
        let v = json!({
            "timestamp": scene_topics::time(wall),
            "level": line.level as u8,
            "message": line.message,
            "name": line.name,
            "file": "", "line": 0,
        });
        Self::send_value(&self.channels.log, &mut self.buffer, &v, wall);
    }

    /// Once a second: the counters' log lines, the status, the still parts of the scene
    /// again (for a client that joined since).
    fn second(&mut self) {
        let mut lines = std::mem::take(&mut self.lines);
        self.events.summarise_counters(&mut lines);
        for l in lines.drain(..) {
            self.say(l);
        }
        self.lines = lines;
        let lost_now: u64 = self.counts.iter().map(|c| c.lost).sum();
        let wall = self.now_wall();
        let c = &self.counts;
        let v = json!({
            "timestamp": scene_topics::time(wall),
            "clients": self.server.client_count(),
            "received": {"state": c[0].received, "command": c[1].received, "intent": c[2].received},
            "lost": {"state": c[0].lost, "command": c[1].lost, "intent": c[2].lost},
            "scene_frames": self.scene_frames,
            "scene_hz": self.config.scene_hz,
        });
        Self::send_value(&self.channels.status, &mut self.buffer, &v, wall);
        self.scene.refresh();
        eprintln!("teleop-view: {}", self.status_line());
        if lost_now > self.lost_said {
            let grew = lost_now - self.lost_said;
            self.lost_said = lost_now;
            self.say(LogLine {
                level: Level::Warning,
                name: "view",
                message: format!(
                    "this view fell behind: {grew} messages dropped from its buffers ({lost_now} since it attached; the loop is not slowed)"
                ),
            });
        }
    }

    /// The status in one line.
    pub fn status_line(&self) -> String {
        let c = &self.counts;
        format!(
            "{} client(s)  received state {} command {} intent {}  lost to this view state {} command {} intent {}  3D frames {} ({} Hz)",
            self.server.client_count(),
            c[0].received,
            c[1].received,
            c[2].received,
            c[0].lost,
            c[1].lost,
            c[2].lost,
            self.scene_frames,
            self.config.scene_hz
        )
    }
}
