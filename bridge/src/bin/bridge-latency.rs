//! `bridge-latency`: what the network costs a remote recogniser. Runs the same realtime
//! loop (same seed, same model) twice, one after the other, and prints side by side the
//! latency from a state's publication to its intent's arrival in the loop's intent channel:
//!
//! - `local`: the recogniser on the loop's own channels;
//! - `bridged`: the recogniser on a second run prefix behind two bridges over loopback TCP
//!   (`teleop-bridge --inbound intent` on the loop, `--inbound state` on the other side).
//!
//! In both the recogniser is woken by each state (`recognizer run --clock lockstep`), so
//! the difference is the bridges and Zenoh. The intent's `send_ns` is when it entered the
//! loop's channel (the recogniser's send, or the loop-side bridge's republication), the
//! state's `publish_ns` when the plant sent it: one clock, this machine's. Also printed:
//! the plant's deadline misses, the loop's sensor-to-command p99, and the commands whose
//! intent was late (3 or more ticks old: the fixture's fade starts at 3 ms at 1 kHz).

use clap::Parser;
use hdrhistogram::Histogram;
use shm_types::messages::{IntentMsg, PlantStateMsg};
use shm_types::services::{node, unique_run_prefix, Reader, ServiceNames};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::time::{Duration, Instant};
use teleop_bridge::harness::{bin_dir, free_port, train_planar_model, LoopCommands, Proc};
use teleop_record::ticks::TickRecord;

#[derive(Debug, Parser)]
#[command(name = "bridge-latency", version)]
struct Cli {
    /// Seconds of each run.
    #[arg(long, default_value_t = 20.0)]
    seconds: f64,
    /// The plant's seed (the same for both runs).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Recogniser model [default: trained on the spot, the light planar model].
    #[arg(long)]
    model: Option<PathBuf>,
    /// Folder for the runs' records.
    #[arg(long, default_value = "out/bridge-latency")]
    out: PathBuf,
}

struct Figures {
    latency: Histogram<u64>,
    ticks: u64,
    misses: u64,
    p99_command_us: f64,
    with_intent: u64,
    late: u64,
}

fn run(bins: &Path, model: &Path, out: &Path, bridged: bool, cli: &Cli) -> Result<Figures, String> {
    std::fs::create_dir_all(out).map_err(|e| e.to_string())?;
    let local = unique_run_prefix(if bridged { "lat-b" } else { "lat-l" });
    let lc = LoopCommands {
        bins,
        prefix: &local,
    };
    let mut procs: Vec<Proc> = Vec::new();
    let remote = unique_run_prefix("lat-r");
    if bridged {
        let endpoint = format!("tcp/127.0.0.1:{}", free_port());
        let me = bins.join("teleop-bridge");
        let mut a = Command::new(&me);
        a.args([
            "--prefix",
            &local,
            "--inbound",
            "intent",
            "--listen",
            &endpoint,
        ]);
        let mut b = Command::new(&me);
        b.args([
            "--prefix",
            &remote,
            "--namespace",
            &format!("teleop/{local}"),
        ])
        .args(["--inbound", "state", "--connect", &endpoint]);
        procs.push(Proc::spawn("bridge A", a)?);
        procs.push(Proc::spawn("bridge B", b)?);
        let rc = LoopCommands {
            bins,
            prefix: &remote,
        };
        procs.push(Proc::spawn("recognizer", rc.recognizer(model))?);
    } else {
        procs.push(Proc::spawn("recognizer", lc.recognizer(model))?);
    }
    procs.push(Proc::spawn("controller", lc.controller())?);
    let mut plant = Proc::spawn("plant", lc.plant(cli.seconds, cli.seed, out))?;

    let names = ServiceNames::new(&local).map_err(|e| e.to_string())?;
    let n = node(&format!("bridge-latency-{}", std::process::id())).map_err(|e| e.to_string())?;
    let attach_until = Instant::now() + Duration::from_secs(30);
    let (states, intents) = loop {
        match (
            Reader::<PlantStateMsg>::attach(&n, &names.state),
            Reader::<IntentMsg>::attach(&n, &names.intent),
        ) {
            (Ok(s), Ok(i)) => break (s, i),
            _ if Instant::now() < attach_until => std::thread::sleep(Duration::from_millis(5)),
            (s, i) => return Err(format!("cannot attach: {:?} {:?}", s.err(), i.err())),
        }
    };
    let mut published = vec![(u64::MAX, 0u64); 8192];
    let mut latency =
        Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3).map_err(|e| e.to_string())?;
    let limit = Instant::now() + Duration::from_secs_f64(cli.seconds * 2.0 + 60.0);
    loop {
        while let Some(s) = states.receive().map_err(|e| e.to_string())? {
            published[s.sequence as usize % 8192] = (s.sequence, s.publish_ns);
        }
        while let Some(i) = intents.receive().map_err(|e| e.to_string())? {
            let (seq, at) = published[i.sequence as usize % 8192];
            if seq == i.sequence && i.send_ns >= at {
                let _ = latency.record((i.send_ns - at).max(1));
            }
        }
        if let Some(status) = plant.exited() {
            if !status.success() {
                return Err(format!("the plant failed ({status}): {}", plant.stderr()));
            }
            break;
        }
        if Instant::now() > limit {
            return Err("watchdog: the plant did not finish".into());
        }
        std::thread::sleep(Duration::from_micros(100));
    }
    drop(procs);

    let plant_json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("plant.json")).map_err(|e| e.to_string())?,
    )
    .map_err(|e| e.to_string())?;
    let mut commands = Vec::new();
    let (mut with_intent, mut late) = (0, 0);
    for t in teleop_record::ticks::read_run(out).map_err(|e| e.to_string())? {
        commands.extend(TickRecord::present(t.latency_ns));
        if let Some(used) = TickRecord::present(t.command_intent_sequence) {
            with_intent += 1;
            late += u64::from(t.sequence.saturating_sub(used) >= 3);
        }
    }
    commands.sort_unstable();
    Ok(Figures {
        latency,
        ticks: plant_json["ticks"].as_u64().unwrap_or(0),
        misses: plant_json["deadline_misses"].as_u64().unwrap_or(0),
        p99_command_us: commands
            .get(commands.len() * 99 / 100)
            .copied()
            .unwrap_or(0) as f64
            * 1e-3,
        with_intent,
        late,
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = (|| -> Result<(), String> {
        let me = std::env::current_exe().map_err(|e| e.to_string())?;
        let bins = bin_dir(&me)?;
        let model = match &cli.model {
            Some(m) => m.clone(),
            None => train_planar_model(&bins, &cli.out)?,
        };
        let local = run(&bins, &model, &cli.out.join("local"), false, &cli)?;
        let bridged = run(&bins, &model, &cli.out.join("bridged"), true, &cli)?;
        println!(
            "state published -> its intent in the loop's intent channel, us ({} s realtime at 1 kHz each, seed {})",
            cli.seconds, cli.seed
        );
        println!(
            "{:<8} {:>7} {:>8} {:>8} {:>9} {:>8} | {:>6} {:>7} {:>13} {:>12}",
            "",
            "intents",
            "p50",
            "p99",
            "p99.9",
            "max",
            "ticks",
            "misses",
            "cmd p99 (us)",
            "late intents"
        );
        for (name, f) in [("local", &local), ("bridged", &bridged)] {
            let q = |x: f64| f.latency.value_at_quantile(x) as f64 * 1e-3;
            println!(
                "{:<8} {:>7} {:>8.0} {:>8.0} {:>9.0} {:>8.0} | {:>6} {:>7} {:>13.0} {:>5} of {:<6}",
                name,
                f.latency.len(),
                q(0.5),
                q(0.99),
                q(0.999),
                f.latency.max() as f64 * 1e-3,
                f.ticks,
                f.misses,
                f.p99_command_us,
                f.late,
                f.with_intent
            );
        }
        println!("late intent: the command used an intent 3 or more ticks old (the fixture's fade starts at max(3 ms, 3 periods)).");
        Ok(())
    })();
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bridge-latency: {e}");
            ExitCode::FAILURE
        }
    }
}
