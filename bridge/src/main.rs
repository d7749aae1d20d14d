//! `teleop-bridge`: the loop's channels to and from Zenoh (see the crate docs).

use clap::Parser;
use std::process::ExitCode;
use std::time::Duration;
use teleop_bridge::net::{Mode, Network, DEFAULT_LISTEN};
use teleop_bridge::{Channel, Options};

/// Forwards a running loop's channels between iceoryx2 and Zenoh: out, the state (as
/// ROS 2 JointState, WrenchStamped, PoseStamped in CDR), command, intent and the
/// simulator's ground truth (JSON), and the loop's own bytes for another bridge; in, only
/// the channels named by --inbound.
#[derive(Debug, Parser)]
#[command(
    name = "teleop-bridge",
    version,
    after_help = "Examples:\n  \
        teleop-bridge --prefix demo-1234 (listens on tcp/127.0.0.1:7447)\n  \
        teleop-bridge --prefix loop1 --inbound intent --listen tcp/0.0.0.0:7447\n  \
        teleop-bridge --prefix remote1 --namespace teleop/loop1 --inbound state --inbound truth --connect tcp/loophost:7447\n\n\
        docs/DISTRIBUTED.md has the topologies."
)]
struct Cli {
    /// The loop's iceoryx2 run prefix.
    #[arg(long)]
    prefix: String,
    /// Zenoh key prefix [default: teleop/<prefix>].
    #[arg(long)]
    namespace: Option<String>,
    /// Zenoh mode.
    #[arg(long, value_enum, default_value = "peer")]
    mode: Mode,
    /// Endpoint to listen on (repeatable) [default: tcp/127.0.0.1:7447 when no --connect].
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// Endpoint to connect to, retried until it answers (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// Turn Zenoh's multicast scouting on (off: peers meet only through the endpoints).
    #[arg(long)]
    multicast_scouting: bool,
    /// A channel carried from Zenoh into the loop (repeatable): intent (a remote
    /// recogniser), state (the recogniser's side), truth (beside state: the remote side
    /// can score itself), command (needs --allow-commands).
    #[arg(long, value_enum, value_name = "CHANNEL")]
    inbound: Vec<Channel>,
    /// Let --inbound command publish commands from the network to the plant.
    #[arg(long)]
    allow_commands: bool,
    /// The task (builtin name or file) whose state names label the intent's and the
    /// truth's JSON.
    #[arg(long, default_value = "planar")]
    task: String,
    /// How often the channels are drained, µs.
    #[arg(long, default_value_t = 250)]
    poll_us: u64,
    /// An inbound channel silent this long after flowing is reported lost, ms.
    #[arg(long, default_value_t = 50)]
    quiet_ms: u64,
    /// Give up when an outbound channel has not appeared after this long, s.
    #[arg(long, default_value_t = 60.0)]
    wait: f64,
    /// Stop after this long, s [default: the loop's end of run, or SIGINT/SIGTERM].
    #[arg(long)]
    duration: Option<f64>,
}

fn seconds(option: &str, v: f64) -> Result<Duration, String> {
    if v.is_finite() && v > 0.0 && v < 1e9 {
        Ok(Duration::from_secs_f64(v))
    } else {
        Err(format!(
            "--{option} {v}: must be a finite number of seconds > 0"
        ))
    }
}

fn options(cli: Cli) -> Result<Options, String> {
    let task = match cli.task.as_str() {
        "planar" | "five_state" | "object3d" => {
            shm_types::task::TaskDescription::builtin(&cli.task)
        }
        file => shm_types::task::TaskDescription::load(std::path::Path::new(file)),
    }
    .map_err(|e| format!("--task: {e}"))?;
    if cli.poll_us == 0 || cli.poll_us > 1_000_000 {
        return Err(format!("--poll-us {}: must be 1 … 1000000", cli.poll_us));
    }
    if cli.quiet_ms == 0 {
        return Err("--quiet-ms 0: must be at least 1".into());
    }
    let listen = if cli.listen.is_empty() && cli.connect.is_empty() {
        vec![DEFAULT_LISTEN.to_string()]
    } else {
        cli.listen
    };
    Ok(Options {
        namespace: cli
            .namespace
            .unwrap_or_else(|| format!("teleop/{}", cli.prefix)),
        prefix: cli.prefix,
        network: Network {
            mode: cli.mode,
            listen,
            connect: cli.connect,
            multicast_scouting: cli.multicast_scouting,
        },
        inbound: cli.inbound,
        allow_commands: cli.allow_commands,
        state_names: task.states.iter().map(|s| s.name.clone()).collect(),
        poll: Duration::from_micros(cli.poll_us),
        quiet_after: Duration::from_millis(cli.quiet_ms),
        wait_for_loop: seconds("wait", cli.wait)?,
        duration: cli.duration.map(|d| seconds("duration", d)).transpose()?,
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(e) = shm_types::rt::install_shutdown_handler() {
        eprintln!("teleop-bridge: cannot install the SIGINT/SIGTERM handler: {e}");
        return ExitCode::FAILURE;
    }
    match options(cli).and_then(|o| teleop_bridge::run(&o).map_err(|e| e.to_string())) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("teleop-bridge: {e}");
            ExitCode::from(2)
        }
    }
}
