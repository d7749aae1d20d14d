//! `check-driver`: attach to a running driver in the controller's place, follow the
//! checker's schedule of commands and probes, and report which rules hold (see the crate
//! documentation). Exit status 0 only if every rule holds; 1 if one is broken; 2 if the
//! check could not run (no driver, bad options).

use clap::Parser;
use driver_check::{answer, evaluate, extra_commands, Received, Record, Schedule, Sent};
use shm_types::arm::ArmDescription;
use shm_types::messages::{state_flags, CommandMsg, IntentMsg, PlantStateMsg};
use shm_types::rt;
use shm_types::services::{self, Inbox, Outbox, Reader, ServiceNames};
use std::process::ExitCode;
use std::time::Duration;

/// Check a robot driver against the contract of docs/DRIVER.md: attach to it on
/// teleop/<PREFIX>/ in the controller's place (and the recogniser's, so a driver that
/// waits for both starts), answer its states, withhold answers to provoke its watchdog,
/// send halts and malformed, foreign, late and duplicate commands, and report rate,
/// jitter, sequence and session rules, flags, the watchdog's delay, halt obedience,
/// refusals and the end of the run.
#[derive(Parser)]
#[command(
    name = "check-driver",
    version,
    after_help = "Example (the driver first, on its own prefix; nothing else on that prefix):\n  \
        example-driver --prefix mydrv --duration 60 &\n  \
        check-driver --prefix mydrv --seconds 5\n\n\
        The commands move joint 6 at most 16 mrad/s, alternating in sign."
)]
struct Cli {
    /// Run prefix of the driver's services (teleop/<PREFIX>/…).
    #[arg(long)]
    prefix: String,
    /// Seconds of commands and probes (at least what the probes need: about 2 s).
    #[arg(long, default_value_t = 5.0)]
    seconds: f64,
    /// Seconds to wait for the driver's first state.
    #[arg(long, default_value_t = 20.0)]
    attach_timeout: f64,
    /// After the checks, answer on until the driver's END_OF_RUN state (at most
    /// --end-timeout s) and check it ("checks done; waiting for END_OF_RUN" on stderr).
    #[arg(long)]
    until_end: bool,
    /// Seconds to wait for END_OF_RUN with --until-end.
    #[arg(long, default_value_t = 30.0)]
    end_timeout: f64,
    /// The driver's arm description file: its states' arm_id must be its identity.
    #[arg(long, value_name = "FILE")]
    arm: Option<std::path::PathBuf>,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

fn main() -> ExitCode {
    teleop_cli::end_quietly_on_closed_stdout();
    let cli: Cli = teleop_cli::parse();
    match run(&cli) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!(
                "check-driver: error: {}",
                teleop_cli::one_line("check-driver", &e)
            );
            ExitCode::from(2)
        }
    }
}

fn run(cli: &Cli) -> Result<bool, String> {
    let option = |e: teleop_cli::OptionError| e.to_string();
    teleop_cli::seconds("--seconds", cli.seconds).map_err(option)?;
    teleop_cli::seconds("--attach-timeout", cli.attach_timeout).map_err(option)?;
    teleop_cli::seconds("--end-timeout", cli.end_timeout).map_err(option)?;
    let expected_arm = match &cli.arm {
        Some(p) => Some(
            ArmDescription::load(p)
                .map_err(|e| format!("--arm: {e}"))?
                .identity(),
        ),
        None => None,
    };
    let names = ServiceNames::new(&cli.prefix).map_err(|e| format!("--prefix: {e}"))?;
    rt::install_shutdown_handler().map_err(|e| format!("signal handler: {e}"))?;
    let node = services::node("check-driver").map_err(|e| e.to_string())?;
    let e = |e: services::ChannelError| e.to_string();
    // The controller's ends …
    let state: Inbox<PlantStateMsg> = Inbox::open(&node, &names.state).map_err(e)?;
    let command: Outbox<CommandMsg> = Outbox::open(&node, &names.command)
        .map_err(|err| format!("{err} (is a controller running on this prefix? stop it first)"))?;
    // … and the recogniser's (no intent is sent: a driver must not need one).
    let _second_reader: Reader<PlantStateMsg> = Reader::open(&node, &names.state).map_err(e)?;
    let _intent: Outbox<IntentMsg> = Outbox::open(&node, &names.intent)
        .map_err(|err| format!("{err} (is a recogniser running on this prefix? stop it first)"))?;
    if let Some(w) = rt::try_realtime(79).warning("check-driver") {
        eprintln!("{w}");
    }

    // Attach: the first state.
    let started = rt::monotonic_ns();
    let first = loop {
        if let Some(s) = state.receive().map_err(e)? {
            break s;
        }
        if rt::shutdown_requested() {
            return Err("interrupted before the first state".into());
        }
        if rt::monotonic_ns() - started > (cli.attach_timeout * 1e9) as u64 {
            return Err(format!(
                "no state on {} within {} s (is the driver running with this prefix?)",
                names.state, cli.attach_timeout
            ));
        }
        state.wait(Duration::from_millis(10)).map_err(e)?;
    };
    if !(first.period.is_finite() && first.period > 0.0 && first.period <= 1.0) {
        return Err(format!(
            "the driver's period {} s is not within (0, 1] s: cannot schedule the checks",
            first.period
        ));
    }
    let schedule = Schedule::new(first.period, cli.seconds);
    eprintln!(
        "check-driver: attached to session {} at state {} (period {} s); {} ticks of checks",
        first.session, first.sequence, first.period, schedule.total
    );
    let capacity = (schedule.total + 64) as usize
        + if cli.until_end {
            (cli.end_timeout / first.period) as usize
        } else {
            0
        };
    let mut record = Record {
        states: Vec::with_capacity(capacity),
        sent: Vec::with_capacity(capacity * 2),
        first_sequence: first.sequence,
        schedule: Some(schedule),
        expected_arm,
        end_of_run: None,
        states_after_end: 0,
    };
    let mut pending = Some((first, rt::monotonic_ns()));
    let last_k = schedule.total;
    let mut announced = false;
    let mut end_seen = false;
    let mut end_deadline = 0;
    let idle_limit = ((first.period * 50.0).max(1.0) * 1e9) as u64;
    let mut last_state_ns = rt::monotonic_ns();
    loop {
        // Drain; answer only the newest (like the controller), record them all.
        let mut newest = pending.take();
        while let Some(s) = state.receive().map_err(e)? {
            let now = rt::monotonic_ns();
            if let Some(n) = newest {
                record.states.push(Received {
                    state: n.0,
                    receive_ns: n.1,
                });
            }
            newest = Some((s, now));
        }
        let Some((s, receive_ns)) = newest else {
            let now = rt::monotonic_ns();
            if end_seen && now > end_deadline {
                break;
            }
            if cli.until_end && announced && now > end_deadline {
                record.end_of_run = Some(false);
                break;
            }
            if now - last_state_ns > idle_limit && !end_seen {
                eprintln!(
                    "check-driver: no state for {} s: the driver stopped",
                    idle_limit as f64 * 1e-9
                );
                if cli.until_end && announced {
                    record.end_of_run = Some(false);
                }
                break;
            }
            if rt::shutdown_requested() {
                break;
            }
            state.wait(Duration::from_millis(2)).map_err(e)?;
            continue;
        };
        last_state_ns = receive_ns;
        record.states.push(Received {
            state: s,
            receive_ns,
        });
        if s.session != first.session {
            eprintln!(
                "check-driver: a new session {} (the driver restarted): checks stop here",
                s.session
            );
            break;
        }
        if end_seen {
            record.states_after_end += 1;
            continue;
        }
        let k = s.sequence.saturating_sub(first.sequence);
        let action = if k < last_k {
            schedule.action(k)
        } else {
            driver_check::Action::Velocity
        };
        for c in extra_commands(action, &s, true) {
            send(&command, &mut record, c)?;
        }
        if let Some(c) = answer(action, &s, receive_ns) {
            send(&command, &mut record, c)?;
        }
        for c in extra_commands(action, &s, false) {
            send(&command, &mut record, c)?;
        }
        if s.flags & state_flags::END_OF_RUN != 0 {
            end_seen = true;
            record.end_of_run = Some(true);
            // Anything of this session after the last state breaks the rule.
            end_deadline = rt::monotonic_ns() + 200_000_000;
            if !announced && !cli.until_end {
                eprintln!("check-driver: the driver ended its run before the checks were done");
            }
            continue;
        }
        if k >= last_k && !announced {
            announced = true;
            if !cli.until_end {
                break;
            }
            eprintln!("check-driver: checks done; waiting for END_OF_RUN");
            end_deadline = rt::monotonic_ns() + (cli.end_timeout * 1e9) as u64;
        }
        if cli.until_end && announced && rt::monotonic_ns() > end_deadline {
            record.end_of_run = Some(false);
            break;
        }
    }
    let report = evaluate(&record);
    if cli.json {
        println!("{}", report.json());
    } else {
        print!("{}", report.text());
    }
    Ok(report.passed())
}

fn send(out: &Outbox<CommandMsg>, record: &mut Record, mut c: CommandMsg) -> Result<(), String> {
    c.send_ns = rt::monotonic_ns();
    out.send(&c).map_err(|e| e.to_string())?;
    record.sent.push(Sent {
        command: c,
        sent_ns: c.send_ns,
    });
    Ok(())
}
