//! `example-driver`: the constant-pose robot as the plant of the loop (see the crate docs
//! and docs/DRIVER.md). The tick: publish state *n* at its absolute deadline t₀ + n·T,
//! collect the command answering it until the next deadline, apply the newest command (or
//! halt), repeat; the last state carries `END_OF_RUN`.

use clap::Parser;
use example_driver::{Applied, ConstantPoseRobot, Halt};
use shm_types::arm::ArmDescription;
use shm_types::messages::state_flags;
use shm_types::rt;
use shm_types::services::{self, PlantPorts, ServiceNames};
use std::process::ExitCode;
use std::time::Duration;

/// A constant-pose PowerCube with a scripted wrench, standing in for the plant of the loop
/// on the shm-types contract alone: it publishes its state every tick on
/// teleop/<prefix>/state, applies the controller's newest command (holding its pose: the
/// commanded velocities are reported, not integrated), halts when commands stop
/// (watchdog, 2 ticks) and refuses non-finite or unknown-mode commands.
#[derive(Parser)]
#[command(
    name = "example-driver",
    version,
    after_help = "Example (start the controller and the recogniser on the same prefix):\n  \
        controller run --prefix myrun --clock realtime --assist off &\n  \
        recognizer run --prefix myrun --model model.json &\n  \
        example-driver --prefix myrun --rate 1000 --duration 10\n\n\
        SIGINT and SIGTERM end the run cleanly: the motors halt and the next state, the \
        last, carries END_OF_RUN."
)]
struct Cli {
    /// Run prefix of the loop's iceoryx2 services (teleop/<PREFIX>/…): the controller's
    /// and the recogniser's --prefix. (`--run` is the old name.)
    #[arg(long, value_name = "PREFIX", alias = "run")]
    prefix: String,
    /// Tick rate, Hz (1 … 8000): the driver is the loop's clock.
    #[arg(long, default_value_t = 1000.0)]
    rate: f64,
    /// Seconds to run; then a last state with END_OF_RUN.
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// The constant wrench at the tool point, base frame: force N, then torque N·m.
    #[arg(long, value_name = "FX,FY,FZ,TX,TY,TZ", default_value = "5,0,0,0,0,0")]
    wrench: String,
    /// Seconds to wait for the controller (and the recogniser) to connect.
    #[arg(long, default_value_t = 20.0)]
    peer_timeout: f64,
    /// Start without waiting for the recogniser (the intent channel is optional).
    #[arg(long)]
    no_recognizer: bool,
    /// The arm description file (the controller's --arm must be the same) [default: the
    /// PowerCube arm of assets/arms/powercube.json].
    #[arg(long, value_name = "FILE")]
    arm: Option<std::path::PathBuf>,
    /// Print the run's figures as JSON on stdout (else a summary on stderr).
    #[arg(long)]
    json: bool,
}

/// What the run saw, beyond the robot's counters.
#[derive(Debug, Default)]
struct Report {
    answered_in_time: u64,
    deadline_misses: u64,
    intents: u64,
    newest_intent_sequence: Option<u64>,
    last_command_sequence: Option<u64>,
    last_velocity_tool_velocity: Option<[f64; 3]>,
    /// Sequence of the tick where the running watchdog halt began (None: not halted by it).
    watchdog_halt_since: Option<u64>,
}

fn parse_wrench(text: &str) -> Result<[f64; 6], String> {
    let values: Vec<&str> = text.split(',').collect();
    if values.len() != 6 {
        return Err(format!(
            "--wrench {text:?}: six comma-separated numbers FX,FY,FZ,TX,TY,TZ expected"
        ));
    }
    let mut w = [0.0; 6];
    for (w, v) in w.iter_mut().zip(values) {
        *w = v
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("--wrench: {v:?} is not a finite number"))?;
    }
    Ok(w)
}

fn run(cli: &Cli) -> Result<(), String> {
    let option = |e: teleop_cli::OptionError| e.to_string();
    // A real driver is not tied to the simulated JR3's 8 kHz: any rate up to it.
    teleop_cli::within("--rate", cli.rate, 1.0, 8000.0).map_err(option)?;
    teleop_cli::seconds("--duration", cli.duration).map_err(option)?;
    teleop_cli::seconds("--peer-timeout", cli.peer_timeout).map_err(option)?;
    let wrench = parse_wrench(&cli.wrench)?;
    let arm = match &cli.arm {
        Some(path) => ArmDescription::load(path).map_err(|e| format!("--arm: {e}"))?,
        None => ArmDescription::powercube(),
    };
    let names = ServiceNames::new(&cli.prefix).map_err(|e| format!("--prefix: {e}"))?;
    let period_ns = (1e9 / cli.rate).round() as u64;
    let ticks = (cli.duration * cli.rate).round() as u64;

    // Start-up: a node (removing what dead nodes left behind), the plant's three ports,
    // then wait for the peers before the first state.
    // SIGINT / SIGTERM only set a flag; the tick loop ends the run with END_OF_RUN.
    if let Err(e) = rt::install_shutdown_handler() {
        eprintln!("example-driver: no shutdown handler ({e}); a signal ends the driver at once");
    }
    let node = services::node("example-driver").map_err(|e| e.to_string())?;
    let ports = PlantPorts::open(&node, &names).map_err(|e| e.to_string())?;
    let state_readers = if cli.no_recognizer { 1 } else { 2 };
    let waited = rt::monotonic_ns();
    while !(ports.state.subscribers() >= state_readers
        && ports.command.publishers() >= 1
        && (cli.no_recognizer || ports.intent.publishers() >= 1))
    {
        if rt::monotonic_ns() - waited > (cli.peer_timeout * 1e9) as u64 {
            return Err(format!(
                "the controller{} did not connect to teleop/{}/ within {} s",
                if cli.no_recognizer {
                    ""
                } else {
                    " and the recogniser"
                },
                cli.prefix,
                cli.peer_timeout
            ));
        }
        std::thread::sleep(Duration::from_millis(2));
    }

    let session = rt::monotonic_ns();
    let mut robot = ConstantPoseRobot::new(arm, wrench, period_ns as f64 * 1e-9, session);
    let mut report = Report::default();
    let timer = rt::DeadlineTimer::new().map_err(|e| format!("the tick timer (timerfd): {e}"))?;
    if let Err(rt::OsError { errno, .. }) = rt::precise_timers() {
        eprintln!("example-driver: timer slack not reduced (errno {errno}): ticks may start up to 50 µs late");
    }
    let t0 = rt::monotonic_ns() + 5_000_000;
    let channel = |e: services::ChannelError| e.to_string();
    let mut last = ticks;
    for n in 0..=ticks {
        rt::sleep_until_ns(t0 + n * period_ns);
        let stop = rt::shutdown_requested();
        if stop {
            // Halt the motors first: the last state reports them standing.
            robot.halt();
            eprintln!("example-driver: shutting down at state {n}");
        }
        let flags = if n == ticks || stop {
            state_flags::END_OF_RUN
        } else {
            0
        };
        ports
            .state
            .send(&robot.state(flags, rt::monotonic_ns()))
            .map_err(channel)?;
        if n == ticks || stop {
            last = n;
            break;
        }
        // Collect the answer to state n until the next deadline.
        let deadline = t0 + (n + 1) * period_ns;
        let mut answered = false;
        loop {
            answered |= drain(&ports, &mut robot, &mut report, n)?;
            let now = rt::monotonic_ns();
            if answered || now >= deadline {
                break;
            }
            // Woken by the command, or by a high-resolution timer at the absolute deadline
            // — never by a listener timeout, which rounds to the kernel tick (a 1 ms wait
            // takes 7-8 ms on a 250 Hz kernel; docs/DRIVER.md, "Pacing").
            ports
                .command
                .wait_until(&timer, deadline)
                .map_err(channel)?;
        }
        if answered {
            report.answered_in_time += 1;
        } else {
            report.deadline_misses += 1;
        }
        robot.step();
        match robot.applied() {
            Applied::Halted(Halt::Watchdog) => {
                report.watchdog_halt_since.get_or_insert(n);
            }
            _ => report.watchdog_halt_since = None,
        }
    }
    // Late answers to the last states (the command answering END_OF_RUN among them).
    std::thread::sleep(Duration::from_millis(20));
    drain(&ports, &mut robot, &mut report, last)?;
    print_report(cli, &robot, &report, last);
    Ok(())
}

/// Takes every waiting command and intent; returns whether the answer to state `n` came.
fn drain(
    ports: &PlantPorts,
    robot: &mut ConstantPoseRobot,
    report: &mut Report,
    n: u64,
) -> Result<bool, String> {
    let mut answered = false;
    while let Some(c) = ports.command.receive().map_err(|e| e.to_string())? {
        answered |= c.sequence == n;
        robot.receive_command(&c);
        if c.sequence <= n {
            report.last_command_sequence = report.last_command_sequence.max(Some(c.sequence));
            if c.is_valid_velocity() {
                report.last_velocity_tool_velocity = Some(robot.tool_velocity(&c.joint_velocities));
            }
        }
    }
    while let Some(i) = ports.intent.receive().map_err(|e| e.to_string())? {
        report.intents += 1;
        report.newest_intent_sequence = report.newest_intent_sequence.max(Some(i.sequence));
    }
    Ok(answered)
}

fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map_or("null".into(), |v| v.to_string())
}

fn print_report(cli: &Cli, robot: &ConstantPoseRobot, r: &Report, ticks: u64) {
    let c = robot.counters();
    let halted_at_end = matches!(robot.applied(), Applied::Halted(_));
    // How many ticks after the last command the final watchdog halt began.
    let halt_after = match (r.watchdog_halt_since, r.last_command_sequence) {
        (Some(h), Some(l)) if h > l => Some(h - l),
        _ => None,
    };
    if cli.json {
        let v = r
            .last_velocity_tool_velocity
            .map(|v| format!("[{}, {}, {}]", v[0], v[1], v[2]));
        println!(
            "{{\"ticks\": {ticks}, \"states_published\": {}, \"rate_hz\": {}, \"commands\": {}, \
             \"answered_in_time\": {}, \"deadline_misses\": {}, \"rejected_commands\": {}, \
             \"stale_commands\": {}, \"foreign_commands\": {}, \"watchdog_halts\": {}, \
             \"commanded_halts\": {}, \"refused_halts\": {}, \"intents\": {}, \
             \"newest_intent_sequence\": {}, \"last_command_sequence\": {}, \
             \"halted_at_end\": {halted_at_end}, \"watchdog_halt_ticks_after_last_command\": {}, \
             \"last_velocity_command_tool_velocity\": {}}}",
            ticks + 1,
            cli.rate,
            c.commands,
            r.answered_in_time,
            r.deadline_misses,
            c.rejected_commands,
            c.stale_commands,
            c.foreign_commands,
            c.watchdog_halts,
            c.commanded_halts,
            c.refused_halts,
            r.intents,
            opt(r.newest_intent_sequence),
            opt(r.last_command_sequence),
            opt(halt_after),
            v.unwrap_or_else(|| "null".into()),
        );
    } else {
        eprintln!(
            "example-driver: {ticks} ticks at {} Hz; {} commands ({} in time, {} deadline \
             misses, {} refused), {} watchdog halts, {} intents{}",
            cli.rate,
            c.commands,
            r.answered_in_time,
            r.deadline_misses,
            c.rejected_commands,
            c.watchdog_halts,
            r.intents,
            halt_after.map_or(String::new(), |h| format!(
                "; halted by the watchdog {h} ticks after the last command"
            ))
        );
    }
}

fn main() -> ExitCode {
    teleop_cli::end_quietly_on_closed_stdout();
    let cli: Cli = teleop_cli::parse();
    teleop_cli::finish("example-driver", run(&cli))
}
