//! `teleop-topic`: list the running loops, echo a channel, measure its rate (read-only).

use clap::{Parser, Subcommand};
use shm_types::messages::{CommandMsg, IntentMsg, PlantStateMsg};
use shm_types::services::{node, running_channels, ChannelError, Reader, ServiceNames};
use std::process::ExitCode;
use std::time::{Duration, Instant};
use teleop_record::JsonLine;
use teleop_topic::{Channel, RateWindow, Stamped};

/// Topic tools for a running loop, like `ros2 topic list / echo / hz`. They attach
/// read-only: never a publisher, never creating a channel, never slowing the loop (a slow
/// reader loses its own oldest samples).
#[derive(Debug, Parser)]
#[command(
    name = "teleop-topic",
    version,
    after_help = "Examples:\n  \
        teleop-topic list\n  \
        teleop-topic echo --prefix demo-1234 intent --once\n  \
        teleop-topic hz --prefix demo-1234 state --seconds 5\n\n\
        The realtime demo prints its run prefix (`controller demo --clock realtime`)."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The running loops (run prefixes) and their channels, with their live processes.
    List,
    /// Prints each message of CHANNEL as one line of JSON (a non-finite number as null).
    Echo {
        /// The loop's run prefix (see `list`).
        #[arg(long)]
        prefix: String,
        /// state, command or intent.
        channel: Channel,
        /// Print one message, then exit.
        #[arg(long, conflicts_with = "count")]
        once: bool,
        /// Print this many messages, then exit [default: until interrupted].
        #[arg(long, value_name = "N")]
        count: Option<u64>,
        /// Give up when no message came for this long, s.
        #[arg(long, value_name = "S", default_value_t = 5.0)]
        timeout: f64,
    },
    /// Prints CHANNEL's rate and period jitter every second (from the messages' stamps).
    Hz {
        /// The loop's run prefix (see `list`).
        #[arg(long)]
        prefix: String,
        /// state, command or intent.
        channel: Channel,
        /// Stop after this long, s [default: until interrupted].
        #[arg(long, value_name = "S")]
        seconds: Option<f64>,
        /// Seconds per report.
        #[arg(long, value_name = "S", default_value_t = 1.0)]
        window: f64,
        /// Give up when no message came for this long, s.
        #[arg(long, value_name = "S", default_value_t = 5.0)]
        timeout: f64,
    },
}

#[derive(Debug, thiserror::Error)]
enum TopicError {
    #[error("{0}")]
    Channel(#[from] ChannelError),
    #[error("{0}")]
    Option(#[from] teleop_cli::OptionError),
    #[error("no message on {0} for {1} s (is the loop still running?)")]
    Silent(String, f64),
}

fn positive(option: &'static str, value: f64) -> Result<Duration, TopicError> {
    Ok(teleop_cli::seconds(&format!("--{option}"), value)?)
}

fn main() -> ExitCode {
    teleop_cli::end_quietly_on_closed_stdout();
    let cli: Cli = teleop_cli::parse();
    shm_types::rt::install_shutdown_handler().ok();
    let result = match cli.command {
        Command::List => list(),
        Command::Echo {
            prefix,
            channel,
            once,
            count,
            timeout,
        } => positive("timeout", timeout).and_then(|timeout| {
            if let Some(n) = count {
                teleop_cli::count("--count", n as usize)?;
            }
            let limit = if once { Some(1) } else { count };
            with_channel(&prefix, channel, |r| echo(r, limit, timeout))
        }),
        Command::Hz {
            prefix,
            channel,
            seconds,
            window,
            timeout,
        } => (|| {
            let timeout = positive("timeout", timeout)?;
            let window = positive("window", window)?;
            let seconds = seconds.map(|s| positive("seconds", s)).transpose()?;
            with_channel(&prefix, channel, |r| hz(r, window, seconds, timeout))
        })(),
    };
    teleop_cli::finish("teleop-topic", result)
}

fn list() -> Result<(), TopicError> {
    let channels = running_channels()?;
    if channels.is_empty() {
        println!("no running loop");
        return Ok(());
    }
    let mut run = None;
    for c in &channels {
        if run != Some(&c.run) {
            println!("{}", c.run);
            run = Some(&c.run);
        }
        println!("  {:<8} {} live process(es)", c.channel, c.live_nodes);
    }
    Ok(())
}

fn with_channel(
    prefix: &str,
    channel: Channel,
    tool: impl FnOnce(AnyReader) -> Result<(), TopicError>,
) -> Result<(), TopicError> {
    let names = ServiceNames::new(prefix)?;
    let node = node(&format!("topic-{}", std::process::id()))?;
    let reader = match channel {
        Channel::State => AnyReader::State(Reader::<PlantStateMsg>::attach(&node, &names.state)?),
        Channel::Command => {
            AnyReader::Command(Reader::<CommandMsg>::attach(&node, &names.command)?)
        }
        Channel::Intent => AnyReader::Intent(Reader::<IntentMsg>::attach(&node, &names.intent)?),
    };
    tool(reader)
}

/// A reader of one of the three channels.
enum AnyReader {
    State(Reader<PlantStateMsg>),
    Command(Reader<CommandMsg>),
    Intent(Reader<IntentMsg>),
}

impl AnyReader {
    /// The next message: its JSON line and stamp.
    fn next(&self) -> Result<Option<(String, teleop_topic::Stamp)>, ChannelError> {
        Ok(match self {
            AnyReader::State(r) => r.receive()?.map(|m| (m.json_line(), m.stamp())),
            AnyReader::Command(r) => r.receive()?.map(|m| (m.json_line(), m.stamp())),
            AnyReader::Intent(r) => r.receive()?.map(|m| (m.json_line(), m.stamp())),
        })
    }
    fn name(&self) -> &'static str {
        match self {
            AnyReader::State(_) => "state",
            AnyReader::Command(_) => "command",
            AnyReader::Intent(_) => "intent",
        }
    }
}

/// Between drains: short enough that even an 8 kHz channel (16-sample buffer = 2 ms) is
/// read before it overflows.
const POLL: Duration = Duration::from_micros(250);

fn echo(reader: AnyReader, limit: Option<u64>, timeout: Duration) -> Result<(), TopicError> {
    let mut printed = 0u64;
    let mut last = Instant::now();
    while !shm_types::rt::shutdown_requested() {
        match reader.next()? {
            Some((line, _)) => {
                println!("{line}");
                printed += 1;
                last = Instant::now();
                if limit.is_some_and(|n| printed >= n) {
                    return Ok(());
                }
            }
            None => {
                if last.elapsed() > timeout {
                    return Err(TopicError::Silent(
                        reader.name().into(),
                        timeout.as_secs_f64(),
                    ));
                }
                std::thread::sleep(POLL);
            }
        }
    }
    Ok(())
}

fn hz(
    reader: AnyReader,
    window: Duration,
    seconds: Option<Duration>,
    timeout: Duration,
) -> Result<(), TopicError> {
    let start = Instant::now();
    let mut rates = RateWindow::default();
    let mut window_start = Instant::now();
    let mut last = Instant::now();
    while !shm_types::rt::shutdown_requested() {
        match reader.next()? {
            Some((_, stamp)) => {
                rates.push(stamp);
                last = Instant::now();
            }
            None => {
                if last.elapsed() > timeout {
                    return Err(TopicError::Silent(
                        reader.name().into(),
                        timeout.as_secs_f64(),
                    ));
                }
                std::thread::sleep(POLL);
            }
        }
        if window_start.elapsed() >= window {
            match rates.report() {
                Some(r) => println!("{r}"),
                None => println!("no period yet"),
            }
            rates.next_window();
            window_start = Instant::now();
        }
        if seconds.is_some_and(|s| start.elapsed() >= s) {
            break;
        }
    }
    Ok(())
}
