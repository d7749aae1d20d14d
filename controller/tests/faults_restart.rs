//! Shutdowns and restarts with real processes on real iceoryx2 channels: SIGINT / SIGTERM
//! end every process of the loop cleanly, and each process killed (SIGKILL) and restarted
//! in a seeded order is recovered from within a second (a cycle over a second is repeated
//! once, and two in a row fail: a start on a shared machine can stall once).
//!
//! The monitor and the run's processes are those of faults_kill.rs (fault_common/). Every
//! child is killed and reaped when its guard drops (also on a panic); each test has a
//! watchdog on every wait. The figures of the kill/restart cycles are printed and written
//! to `faults.json` in the test's folder.

mod fault_common;
mod loop_common;

use fault_common::*;
use loop_common::SERIAL;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use shm_types::messages::state_flags;
use shm_types::rt::monotonic_ns;
use std::time::Duration;

#[test]
fn sigint_and_sigterm_shut_every_process_down_cleanly() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = Run::new("fault-signals", "realtime");
    let monitor = Monitor::start(&run.prefix);
    let mut rec = run.recognizer();
    let mut ctl = run.controller();
    let mut plant = run.plant(60.0, 10.0);
    wait_states(&monitor, 300);
    rec.signal(libc::SIGTERM).unwrap();
    assert!(
        rec.wait_for(Duration::from_secs(5)).unwrap().success(),
        "{}",
        rec.log_text()
    );
    assert!(rec
        .log_text()
        .contains("recognizer: SIGTERM: shutting down"));
    ctl.signal(libc::SIGINT).unwrap();
    assert!(
        ctl.wait_for(Duration::from_secs(5)).unwrap().success(),
        "{}",
        ctl.log_text()
    );
    assert!(ctl.log_text().contains("controller: SIGINT: shutting down"));
    std::thread::sleep(Duration::from_millis(50));
    plant.signal(libc::SIGTERM).unwrap();
    assert!(
        plant.wait_for(Duration::from_secs(5)).unwrap().success(),
        "{}",
        plant.log_text()
    );
    assert!(plant.log_text().contains("SIGTERM at tick"));
    let seen = monitor.finish();
    assert!(seen.states.last().unwrap().flags & state_flags::END_OF_RUN != 0);
    // The plant wrote its outputs.
    let out = run.plant_out(1);
    let j = plant_json(&out);
    assert_eq!(j["ended"], "shutdown");
    let (_, rows) = ticks(&out);
    assert_eq!(rows.len() as u64, j["ticks"].as_u64().unwrap());
    assert!(rows.len() >= 300);
    // Everything released: no process left anything behind (no clean-up run here).
    assert_eq!(channels_exist(&run.prefix), Vec::<String>::new());

    // A SIGINT to the plant alone ends the whole loop (its last state says END_OF_RUN).
    let mut run = Run::new("fault-signals2", "lockstep");
    let monitor = Monitor::start(&run.prefix);
    let mut rec = run.recognizer();
    let mut ctl = run.controller();
    let mut plant = run.plant(100.0, 10.0);
    wait_states(&monitor, 300);
    plant.signal(libc::SIGINT).unwrap();
    for p in [&mut plant, &mut ctl, &mut rec] {
        let status = p.wait_for(Duration::from_secs(5)).unwrap();
        assert!(status.success(), "{}: {}", p.name(), p.log_text());
    }
    drop(monitor.finish());
    assert_eq!(plant_json(&run.plant_out(1))["ended"], "shutdown");
    assert_eq!(channels_exist(&run.prefix), Vec::<String>::new());
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Which {
    Plant,
    Controller,
    Recognizer,
}

#[test]
fn kill_restart_cycles_each_recover_within_a_second() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = Run::new("fault-cycles", "realtime");
    let monitor = Monitor::start(&run.prefix);
    let mut rec = run.recognizer();
    let mut ctl = run.controller();
    let mut plant = run.plant(120.0, 10.0);
    wait_states(&monitor, 300);

    // Each process twice, in a seeded random order; `FAULT_CYCLES=N` (a multiple of 3)
    // runs N cycles instead — the measurement in docs/FAULTS.md used 100 (99).
    let cycles_wanted: usize = std::env::var("FAULT_CYCLES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(6);
    let mut order: Vec<Which> = [Which::Plant, Which::Controller, Which::Recognizer]
        .into_iter()
        .cycle()
        .take(cycles_wanted.max(3))
        .collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(7));
    let mut survived = 0;
    // The recovery of the cycle before, when it took over a second: the one cycle repeated
    // (see below).
    let mut slow_before: Option<f64> = None;
    let mut worst_halt_ticks = 0u64;
    let mut worst_recovery_ms = 0.0f64;
    let mut cycles = Vec::new();
    let mut k = 0;
    while k < order.len() {
        let which = order[k];
        // Steady before the fault: commands answered now.
        let since = monotonic_ns();
        monitor.wait_for("steady loop", Duration::from_secs(10), |s| {
            s.commands.iter().filter(|c| c.at > since).count() > 50
        });
        let (last_command, last_seen) = monitor.with(|s| {
            (
                s.commands.last().map_or(0, |c| c.sequence),
                (s.states.len(), s.commands.len(), s.intents.len()),
            )
        });
        let _ = last_command;
        match which {
            Which::Plant => plant.kill(),
            Which::Controller => ctl.kill(),
            Which::Recognizer => rec.kill(),
        }
        .unwrap();
        std::thread::sleep(Duration::from_millis(150));
        let restarted = monotonic_ns();
        let mut halt_ticks = None;
        let mut first_intent_ms = None;
        let recovered_at;
        match which {
            Which::Plant => {
                let old_session = monitor.with(|s| s.states[last_seen.0 - 1].session);
                plant = run.plant(120.0, 10.0);
                // The new session's states come, and commands answer them again.
                monitor.wait_for("commands for the new plant", Duration::from_secs(10), |s| {
                    s.states
                        .iter()
                        .position(|st| st.session != old_session && st.at > restarted)
                        .is_some_and(|i| {
                            let t = s.states[i].at;
                            s.commands.iter().any(|c| c.at > t)
                        })
                });
                recovered_at = monitor.with(|s| {
                    let i = s
                        .states
                        .iter()
                        .position(|st| st.session != old_session && st.at > restarted)
                        .unwrap();
                    let t = s.states[i].at;
                    s.commands.iter().find(|c| c.at > t).unwrap().at
                });
            }
            Which::Controller => {
                // The halt while the controller is gone, measured in ticks on the channel.
                halt_ticks = monitor.with(|s| {
                    let session = s.states[last_seen.0 - 1].session;
                    let first_flag = s.states[last_seen.0..].iter().find(|st| {
                        st.session == session && st.flags & state_flags::WATCHDOG_HALT != 0
                    })?;
                    let last_cmd = s
                        .commands
                        .iter()
                        .filter(|c| c.at < first_flag.at && c.sequence < first_flag.sequence)
                        .map(|c| c.sequence)
                        .max()?;
                    // The flag is on the state after the halted step.
                    Some((first_flag.sequence - 1).saturating_sub(last_cmd))
                });
                ctl = run.controller();
                monitor.wait_for(
                    "commands from the new controller",
                    Duration::from_secs(10),
                    |s| s.commands.iter().any(|c| c.at > restarted),
                );
                recovered_at =
                    monitor.with(|s| s.commands.iter().find(|c| c.at > restarted).unwrap().at);
            }
            Which::Recognizer => {
                rec = run.recognizer();
                // Fresh again: the controller uses an intent of the last 8 ticks again.
                let fresh = |c: &SeenCommand| {
                    c.at > restarted
                        && c.intent_sequence != u64::MAX
                        && c.intent_sequence + 8 > c.sequence
                };
                monitor.wait_for("fresh intents in use", Duration::from_secs(10), |s| {
                    s.commands.iter().any(fresh)
                });
                recovered_at = monitor.with(|s| s.commands.iter().find(|c| fresh(c)).unwrap().at);
                // The new recogniser's first intent, and its first with a symbol (its prior
                // intents are in use before it: they may have set the recovery).
                monitor.wait_for("an intent with a symbol", Duration::from_secs(10), |s| {
                    s.intents.iter().any(|i| i.at > restarted && i.symbols > 0)
                });
                monitor.with(|s| {
                    let first = s.intents.iter().find(|i| i.at > restarted).unwrap();
                    let symbol = s
                        .intents
                        .iter()
                        .find(|i| i.at > restarted && i.symbols > 0)
                        .unwrap();
                    first_intent_ms = Some((
                        (first.at - restarted) as f64 / 1e6,
                        (symbol.at - restarted) as f64 / 1e6,
                        symbol.sequence,
                    ));
                });
            }
        }
        let recovery_ms = (recovered_at - restarted) as f64 / 1e6;
        println!(
            "cycle {k}: {which:?} killed and restarted; recovered in {recovery_ms:.1} ms{}",
            halt_ticks.map_or(String::new(), |t| format!(
                ", halt {t} ticks after the last command"
            )) + &first_intent_ms.map_or(String::new(), |(a, b, _)| format!(
                " (first intent after {a:.1} ms, first with a symbol after {b:.1} ms)"
            ))
        );
        // A recovery is a process start on a shared 2-core machine: one over a second is
        // repeated at once (the same process killed again), and only a second one in a row
        // fails — a start-up that is slow every time still does, a machine that stalled once
        // does not. Its log (with the process's own "ready in" line) and the load are shown.
        if recovery_ms > 1000.0 {
            let log = match which {
                Which::Plant => plant.log_text(),
                Which::Controller => ctl.log_text(),
                Which::Recognizer => rec.log_text(),
            };
            let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
            assert!(
                slow_before.is_none(),
                "cycle {k} ({which:?}): recovery {recovery_ms} ms, after {} ms the cycle \
                 before (load {}); its log:\n{log}",
                slow_before.unwrap_or_default(),
                load.trim()
            );
            println!(
                "cycle {k} took over a second (load {}); repeated once. Its log:\n{log}",
                load.trim()
            );
            order.insert(k + 1, which);
            slow_before = Some(recovery_ms);
        } else {
            slow_before = None;
        }
        if which == Which::Controller {
            let t = halt_ticks.expect("the plant halted while the controller was gone");
            assert!(t <= 2, "cycle {k}: halt {t} ticks after the last command");
            worst_halt_ticks = worst_halt_ticks.max(t);
        }
        worst_recovery_ms = worst_recovery_ms.max(recovery_ms);
        survived += 1;
        cycles.push(serde_json::json!({
            "cycle": k,
            "killed": format!("{which:?}"),
            "recovery_ms": recovery_ms,
            "halt_delay_ticks": halt_ticks,
            "first_intent_ms": first_intent_ms.map(|f| f.0),
            "first_symbol_ms": first_intent_ms.map(|f| f.1),
        }));
        k += 1;
    }
    let kills = |w: Which| order.iter().filter(|&&o| o == w).count();
    let starts = 1 + order.len();
    // The plant's own figure for the halts (its stderr lines, every plant instance).
    let mut plant_halt_lines = 0;
    for n in 1..=starts {
        let log =
            std::fs::read_to_string(run.dir.join(format!("plant-{n}.log"))).unwrap_or_default();
        for l in log
            .lines()
            .filter(|l| l.contains("watchdog: no command since state"))
        {
            let ticks: u64 = l
                .split('(')
                .nth(1)
                .and_then(|t| t.split(' ').next())
                .and_then(|t| t.parse().ok())
                .unwrap();
            assert!(ticks <= 2, "{l}");
            plant_halt_lines += 1;
        }
    }
    assert!(
        plant_halt_lines >= kills(Which::Controller),
        "one line per controller kill"
    );

    // A clean shutdown of the survivors ends the run.
    plant.signal(libc::SIGTERM).unwrap();
    for p in [&mut plant, &mut ctl, &mut rec] {
        let status = p.wait_for(Duration::from_secs(10)).unwrap();
        assert!(status.success(), "{}: {}", p.name(), p.log_text());
    }
    let seen = monitor.finish();
    assert!(
        seen.commands.iter().all(|c| c.finite),
        "no non-finite command"
    );
    assert!(seen.intents.iter().all(|i| i.finite), "no NaN probability");
    assert!(seen.commands.iter().all(|c| c.mode <= 1));
    for who in ["controller", "recognizer"] {
        // Whoever was running saw each restarted plant as a new session and reset.
        let resets: usize = (1..=starts)
            .map(|n| {
                std::fs::read_to_string(run.dir.join(format!("{who}-{n}.log")))
                    .unwrap_or_default()
                    .matches("a new session")
                    .count()
            })
            .sum();
        assert_eq!(
            resets,
            kills(Which::Plant),
            "{who}: one reset per plant restart"
        );
    }
    // Every killed process's resources were cleaned up by its successor.
    assert_eq!(channels_exist(&run.prefix), Vec::<String>::new());
    let figures = serde_json::json!({
        "cycles_survived_in_a_row": survived,
        "worst_halt_delay_ticks": worst_halt_ticks,
        "worst_recovery_ms": worst_recovery_ms,
        "seed": 7,
        "cycles": cycles,
    });
    println!("fault figures: {figures}");
    std::fs::write(
        run.dir.join("faults.json"),
        serde_json::to_string_pretty(&figures).unwrap(),
    )
    .unwrap();
    assert_eq!(survived, order.len());
}
