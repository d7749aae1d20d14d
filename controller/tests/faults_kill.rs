//! Kills with real processes on real iceoryx2 channels: `plant-sim run`, `controller run`
//! and `recognizer run` are started as separate processes on a fresh run prefix, then one
//! of them is killed (SIGKILL): the plant halts the arm, the fixture fades out, the
//! controller stops commanding a dead plant.
//!
//! A monitor thread of the test subscribes to the run's three channels and records every
//! state, command and intent with its receive time (`CLOCK_MONOTONIC`, the clock of all
//! processes), so delays are measured from what really went over the channels — in ticks
//! (sequence numbers) where the issue counts ticks, in wall-clock ms for recovery.
//!
//! Every child is killed and reaped when its guard drops (also on a panic); each test has
//! a watchdog on every wait. (Shutdown signals and kill/restart cycles: faults_restart.rs.)

mod fault_common;
mod loop_common;

use fault_common::*;
use loop_common::SERIAL;
use shm_types::messages::state_flags;
use shm_types::rt::monotonic_ns;
use shm_types::services;
use std::time::{Duration, Instant};

#[test]
fn controller_killed_the_realtime_plant_halts_within_two_ticks_and_says_why() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = Run::new("fault-ctl-rt", "realtime");
    let monitor = Monitor::start(&run.prefix);
    let mut rec = run.recognizer();
    let mut ctl = run.controller();
    let mut plant = run.plant(2.0, 10.0);
    wait_states(&monitor, 600);
    ctl.kill().unwrap();
    let killed = monotonic_ns();
    assert!(
        plant.wait_for(Duration::from_secs(30)).unwrap().success(),
        "{}",
        plant.log_text()
    );
    assert!(
        rec.wait_for(Duration::from_secs(10)).unwrap().success(),
        "{}",
        rec.log_text()
    );
    let seen = monitor.finish();

    // Measured from the plant's records: the last tick answered, the first halted by the
    // watchdog, and what it applied after.
    let out = run.plant_out(1);
    let (h, rows) = ticks(&out);
    let (lat, wd, applied) = (
        col(&h, "latency_ns"),
        col(&h, "watchdog"),
        col(&h, "applied_max"),
    );
    // The halt after the kill (a stall of the noisy machine may have tripped it before):
    // after the last command the monitor saw before the kill.
    let before_kill = seen
        .commands
        .iter()
        .filter(|c| c.at < killed)
        .map(|c| c.sequence as usize)
        .max()
        .unwrap();
    let first_halt = rows
        .iter()
        .enumerate()
        .position(|(i, r)| i > before_kill && r[wd] == "1")
        .expect("the watchdog halted the arm");
    let last_answered = rows[..first_halt]
        .iter()
        .rposition(|r| !r[lat].is_empty())
        .expect("commands came before the kill");
    let delay_ticks = first_halt - last_answered;
    println!("controller killed (realtime): halt {delay_ticks} ticks after the last command");
    assert!(
        delay_ticks <= 2,
        "halted {delay_ticks} ticks after the last command"
    );
    // Zero applied velocity from the state after the halted step on, to the end.
    for r in &rows[first_halt + 1..] {
        assert_eq!(
            r[applied].parse::<f64>().unwrap(),
            0.0,
            "the arm stays halted"
        );
        assert!(r[lat].is_empty(), "no command after the kill");
    }
    // Why: the state flag (as the monitor saw it on the channel), the counters, one line.
    let flagged: Vec<_> = seen
        .states
        .iter()
        .filter(|s| s.flags & state_flags::WATCHDOG_HALT != 0)
        .collect();
    assert!(flagged.iter().any(|s| s.at > killed));
    // Held halted from the halt on: every later state says so and shows no motion (before
    // the kill a stall of the noisy machine may have tripped the watchdog too; it recovered).
    let last_free = seen
        .states
        .iter()
        .rposition(|s| s.flags & state_flags::WATCHDOG_HALT == 0)
        .unwrap();
    let held = &seen.states[last_free + 1..];
    assert!(held.len() > 100, "{} halted states", held.len());
    assert!(held.iter().all(|s| s.applied_max == 0.0));
    assert!(
        seen.states[last_free].sequence <= first_halt as u64,
        "the channel's last unhalted state {} comes before the recorded halt {first_halt}",
        seen.states[last_free].sequence
    );
    // The clock goes on without commands: the plant paces on absolute deadlines (a
    // high-resolution timer), not on listener timeouts, which round to the kernel tick —
    // before, it fell to 62–154 states/s here. States per second over the second after the
    // kill, from the plant's own publication times, and each state's lag behind its
    // deadline t0 + n·T (t0 from the first state). Generous bounds: a shared, noisy 2-core VM.
    let first = seen
        .states
        .iter()
        .find(|s| s.sequence == 0)
        .expect("state 0 seen");
    let period_ns = 1_000_000u64;
    let after: Vec<&SeenState> = seen
        .states
        .iter()
        .filter(|s| s.at > killed + 20_000_000 && s.flags & state_flags::END_OF_RUN == 0)
        .collect();
    let (a, b) = (after.first().unwrap(), after.last().unwrap());
    let rate = (b.sequence - a.sequence) as f64 / ((b.publish_ns - a.publish_ns) as f64 * 1e-9);
    let mut lags: Vec<u64> = after
        .iter()
        .map(|s| {
            s.publish_ns
                .saturating_sub(first.publish_ns + s.sequence * period_ns)
        })
        .collect();
    lags.sort_unstable();
    let median_lag = lags[lags.len() / 2];
    let j = plant_json(&out);
    let halt_ns = j["worst_halt_delay_ns"].as_u64().unwrap();
    println!(
        "controller killed (realtime): {rate:.1} states/s over {} states after the kill, lag \
         median {:.3} ms max {:.3} ms; halt {:.3} ms after the last command's deadline",
        b.sequence - a.sequence,
        median_lag as f64 / 1e6,
        lags.last().unwrap().to_owned() as f64 / 1e6,
        halt_ns as f64 / 1e6
    );
    assert!((950.0..=1050.0).contains(&rate), "{rate} states/s");
    // No drift: the clock holds (2 ms is the target; 10 ms leaves room for a suite of
    // parallel tests on a loaded 2-core VM, where one run measured a 4.4 ms median).
    assert!(median_lag < 10_000_000, "median lag {median_lag} ns");
    // Two periods plus the wake-up; 13–19 ms before (7–8 ms per listener timeout).
    assert!(
        halt_ns < 6_000_000,
        "halted {halt_ns} ns after the deadline"
    );
    assert!(j["watchdog_trips"].as_u64().unwrap() >= 1);
    assert!(j["worst_halt_delay_ticks"].as_u64().unwrap() <= 2);
    assert!(j["watchdog_halts"].as_u64().unwrap() >= (rows.len() - first_halt) as u64);
    let log = plant.log_text();
    let line = log
        .lines()
        .rfind(|l| l.contains("watchdog: no command since state"))
        .unwrap_or_else(|| panic!("{log}"));
    assert!(
        line.contains(&format!("arm halted at state {first_halt} ")),
        "{line} (records: {first_halt})"
    );
    assert!(seen.commands.iter().all(|c| c.finite));
}

#[test]
fn controller_killed_the_lockstep_plant_halts_and_ends_after_its_timeout() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = Run::new("fault-ctl-ls", "lockstep");
    let monitor = Monitor::start(&run.prefix);
    let mut rec = run.recognizer();
    let mut ctl = run.controller();
    // 600 simulated seconds: it would take minutes; it must end on the timeout instead.
    let mut plant = run.plant(100.0, 1.0);
    wait_states(&monitor, 500);
    ctl.kill().unwrap();
    let killed = Instant::now();
    let status = plant.wait_for(Duration::from_secs(20)).unwrap();
    let took = killed.elapsed();
    assert!(!status.success(), "a run cut short ends with an error");
    println!("controller killed (lockstep): the plant ended after {took:?} (timeout 1 s)");
    assert!(took >= Duration::from_millis(900), "{took:?}");
    let log = plant.log_text();
    assert!(log.contains("no command within 1s"), "{log}");
    assert!(log.contains("arm halted"), "{log}");
    // The last state says END_OF_RUN: the recogniser ends cleanly.
    assert!(
        rec.wait_for(Duration::from_secs(10)).unwrap().success(),
        "{}",
        rec.log_text()
    );
    let seen = monitor.finish();
    let last = seen.states.last().unwrap();
    assert!(last.flags & state_flags::END_OF_RUN != 0);
    assert!(last.flags & state_flags::WATCHDOG_HALT != 0);
    assert_eq!(
        last.applied_max, 0.0,
        "the last state shows the halt applied"
    );
    let out = run.plant_out(1);
    let j = plant_json(&out);
    assert_eq!(j["ended"], "peer_timeout");
    assert_eq!(j["watchdog_trips"], 1);
    let (h, rows) = ticks(&out);
    assert_eq!(rows.last().unwrap()[col(&h, "watchdog")], "1");
}

#[test]
fn recogniser_killed_the_fixture_fades_out_within_10_ms_and_admittance_goes_on() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = Run::new("fault-rec", "realtime");
    let monitor = Monitor::start(&run.prefix);
    let mut rec = run.recognizer();
    let mut ctl = run.controller();
    let mut plant = run.plant(3.0, 10.0);
    // Until the controller has used a fresh intent with symbols (the fixture engaged).
    monitor.wait_for("a fresh intent in use", Duration::from_secs(30), |s| {
        s.commands
            .iter()
            .filter(|c| c.intent_sequence != u64::MAX && c.intent_sequence + 8 > c.sequence)
            .count()
            > 200
    });
    rec.kill().unwrap();
    assert!(
        plant.wait_for(Duration::from_secs(30)).unwrap().success(),
        "{}",
        plant.log_text()
    );
    assert!(
        ctl.wait_for(Duration::from_secs(10)).unwrap().success(),
        "{}",
        ctl.log_text()
    );
    let seen = monitor.finish();
    let last_intent = seen.intents.last().unwrap().sequence;

    let out = run.plant_out(1);
    let (h, rows) = ticks(&out);
    let (seq, lat, reasons) = (
        col(&h, "sequence"),
        col(&h, "latency_ns"),
        col(&h, "reasons"),
    );
    let period_ms = 1.0;
    // The fixture weight the controller applied, as each command carried it
    // (`CommandMsg::fixture_weight`): engaged before the kill, 0 within 10 ms of plant time
    // after the recogniser's last intent, and 0 from then on.
    let engaged = seen
        .commands
        .iter()
        .filter(|c| c.sequence <= last_intent && c.fixture_weight > 0.0)
        .count();
    assert!(
        engaged > 100,
        "the fixture was engaged before the kill ({engaged} commands)"
    );
    let after: Vec<&Vec<String>> = rows
        .iter()
        .filter(|r| r[seq].parse::<u64>().unwrap() > last_intent)
        .collect();
    assert!(after.len() > 500, "the run went on after the kill");
    let mut commands_after: Vec<&SeenCommand> = seen
        .commands
        .iter()
        .filter(|c| c.sequence > last_intent)
        .collect();
    commands_after.sort_by_key(|c| c.sequence);
    assert!(
        commands_after.len() > 500,
        "{} commands",
        commands_after.len()
    );
    let first_zero = commands_after
        .iter()
        .position(|c| c.fixture_weight == 0.0)
        .expect("the fixture faded out");
    for c in &commands_after[first_zero..] {
        assert_eq!(
            c.fixture_weight, 0.0,
            "faded for good (command {})",
            c.sequence
        );
        assert!(
            c.intent_sequence == u64::MAX || c.intent_sequence <= last_intent,
            "no intent after the recogniser's last"
        );
    }
    let faded_at_ms = (commands_after[first_zero].sequence - last_intent) as f64 * period_ms;
    println!(
        "recogniser killed: applied fixture weight 0 {faded_at_ms} ms (plant time) after the \
         last intent"
    );
    assert!(faded_at_ms <= 10.0, "{faded_at_ms} ms");
    // Plain admittance goes on: (almost) every tick answered with a velocity command.
    let answered = after.iter().filter(|r| !r[lat].is_empty()).count();
    let velocity = after.iter().filter(|r| r[reasons] == "0").count();
    assert!(
        answered as f64 >= 0.95 * after.len() as f64,
        "{answered} of {}",
        after.len()
    );
    assert!(
        velocity as f64 >= 0.95 * after.len() as f64,
        "{velocity} of {}",
        after.len()
    );
    let log = ctl.log_text();
    let fade = log
        .rfind("fixture faded out")
        .unwrap_or_else(|| panic!("{log}"));
    assert!(
        log.rfind("fresh again").is_none_or(|back| back < fade),
        "{log}"
    );
    assert!(seen.commands.iter().all(|c| c.finite));
    assert!(seen.intents.iter().all(|i| i.finite));
}

#[test]
fn plant_killed_the_controller_stops_commanding_reports_once_and_waits() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = Run::new("fault-plant", "realtime");
    let monitor = Monitor::start(&run.prefix);
    let mut rec = run.recognizer();
    let mut ctl = run.controller();
    let mut plant = run.plant(30.0, 10.0);
    wait_states(&monitor, 500);
    plant.kill().unwrap();
    let killed = monotonic_ns();
    std::thread::sleep(Duration::from_millis(400));
    assert!(
        ctl.is_running() && rec.is_running(),
        "both keep waiting for a plant"
    );
    let (last_state, late_commands) = monitor.with(|s| {
        let last = s.states.last().unwrap().sequence;
        let late = s
            .commands
            .iter()
            // (a command already on its way when the plant died may reach a monitor
            // starved by the noisy machine a little later: 150 ms of margin)
            .filter(|c| c.sequence > last || c.at > killed + 150_000_000)
            .count();
        (last, late)
    });
    assert_eq!(late_commands, 0, "commands after the plant died");
    for (p, who) in [(&ctl, "controller"), (&rec, "recognizer")] {
        let log = p.log_text();
        let lines: Vec<&str> = log
            .lines()
            .filter(|l| l.contains("plant state stale"))
            .collect();
        assert_eq!(lines.len(), 1, "{who}: {log}");
        // The last state it got: the monitor's (or one before, had the plant died between
        // delivering it to the monitor and to this process).
        let reported: u64 = lines[0]
            .split("last state ")
            .nth(1)
            .and_then(|t| t.split(' ').next())
            .and_then(|t| t.parse().ok())
            .unwrap_or_else(|| panic!("{}", lines[0]));
        assert!(
            reported <= last_state && reported + 2 >= last_state,
            "{who}: {} (monitor: {last_state})",
            lines[0]
        );
        assert!(lines[0].contains("ms ago"), "{}", lines[0]);
    }
    // SIGTERM ends both cleanly while they wait.
    ctl.signal(libc::SIGTERM).unwrap();
    rec.signal(libc::SIGTERM).unwrap();
    assert!(
        ctl.wait_for(Duration::from_secs(5)).unwrap().success(),
        "{}",
        ctl.log_text()
    );
    assert!(
        rec.wait_for(Duration::from_secs(5)).unwrap().success(),
        "{}",
        rec.log_text()
    );
    drop(monitor.finish());
    // The dead plant's resources go with the next clean-up.
    services::cleanup_dead_nodes();
    assert_eq!(channels_exist(&run.prefix), Vec::<String>::new());
}
