//! The references of a block: the raw iceoryx2 round trip (a `PlantStateMsg` to
//! `controller latency-echo`, answered at once with a `CommandMsg`), and a fixed CPU kernel
//! timed on the loop's CPU and on the recogniser's.

use super::EchoArgs;
use shm_types::messages::{CommandMsg, PlantStateMsg};
use shm_types::rt;
use shm_types::services::{node, unique_run_prefix, Inbox, Outbox, ServiceNames};
use std::path::Path;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use teleop_harness::{Output, Process};

/// `controller latency-echo`: answers every state with a command at once.
pub fn echo(a: &EchoArgs) -> Result<(), String> {
    let names = ServiceNames::new(&a.prefix).map_err(|e| e.to_string())?;
    let node = node("latency-echo").map_err(|e| e.to_string())?;
    let inbox: Inbox<PlantStateMsg> =
        Inbox::open(&node, &names.state).map_err(|e| e.to_string())?;
    let out: Outbox<CommandMsg> = Outbox::open(&node, &names.command).map_err(|e| e.to_string())?;
    if a.rt {
        if let Some(w) = rt::try_realtime(79).warning("latency-echo") {
            eprintln!("{w}");
        }
    }
    let mut last_state = rt::monotonic_ns();
    loop {
        while let Some(s) = inbox.receive().map_err(|e| e.to_string())? {
            last_state = rt::monotonic_ns();
            let c = CommandMsg {
                sequence: s.sequence,
                ..CommandMsg::default()
            };
            out.send(&c).map_err(|e| e.to_string())?;
            if s.flags != 0 {
                return Ok(());
            }
        }
        // Wake on the event, but look again after 1 ms even without one: a wake-up that
        // never arrives (seen once on the loaded machine) then costs a millisecond in the
        // histogram instead of hanging the benchmark.
        inbox
            .wait(Duration::from_millis(1))
            .map_err(|e| e.to_string())?;
        if rt::monotonic_ns() - last_state > 10_000_000_000 {
            return Err("no state for 10 s".into());
        }
    }
}

/// The calibration kernel: a fixed amount of dense floating-point work on the stack, like
/// the controller's tick (6×6 matrices), 24 products of a 6×6 matrix with itself,
/// renormalised. Fixed forever: changing it changes every compute ratio (a new baseline).
#[inline(never)]
fn calibration_kernel(seed: f64) -> f64 {
    let mut m = [[0.0f64; 6]; 6];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = seed + 0.01 * (i * 6 + j) as f64 - 0.1 * (i == j) as u8 as f64;
        }
    }
    for _ in 0..24 {
        let mut p = [[0.0f64; 6]; 6];
        for (i, row) in p.iter_mut().enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                *x = (0..6).map(|k| m[i][k] * m[k][j]).sum();
            }
        }
        let norm = p
            .iter()
            .flatten()
            .fold(0.0f64, |a, x| a.max(x.abs()))
            .max(1e-300);
        for (r, pr) in m.iter_mut().zip(p.iter()) {
            for (x, y) in r.iter_mut().zip(pr.iter()) {
                *x = y / norm;
            }
        }
    }
    m[0][0] + m[5][5]
}

/// Times one run of the kernel, ns.
fn time_kernel() -> u64 {
    let t = rt::monotonic_ns();
    std::hint::black_box(calibration_kernel(std::hint::black_box(0.5)));
    (rt::monotonic_ns() - t).max(1)
}

/// The references of one block: raw round trip, the kernel on the loop's CPU and on the
/// recogniser's, ns; answers lost.
pub(super) struct References {
    pub raw: Vec<u64>,
    pub kernel_loop_cpu: Vec<u64>,
    pub kernel_recognizer_cpu: Vec<u64>,
    pub lost: u64,
}

/// The references at `rate_hz` for `samples` ticks (see the module's docs).
pub(super) fn references(
    me: &Path,
    rate_hz: f64,
    samples: u64,
    realtime: bool,
    layout: Option<&(String, String)>,
) -> Result<References, String> {
    let stop = AtomicBool::new(false);
    std::thread::scope(|s| {
        // The recogniser CPU's kernel, paced at the rate until the round trip is done.
        let other = s.spawn(|| -> Result<Vec<u64>, String> {
            if let Some((_, list)) = layout {
                rt::pin_process("controller latency", list).map_err(|e| e.to_string())?;
            }
            let _ = rt::precise_timers();
            let period = (1e9 / rate_hz).round() as u64;
            let t0 = rt::monotonic_ns();
            let mut times = Vec::with_capacity(samples as usize + 16);
            let mut n = 0;
            while !stop.load(Ordering::Relaxed) {
                n += 1;
                rt::sleep_until_ns(t0 + n * period);
                times.push(time_kernel());
            }
            Ok(times)
        });
        // In a thread of its own, pinned (the echo, started from it, inherits the pinning),
        // so that this process and the loop it starts next keep every CPU.
        let round_trip = s
            .spawn(|| {
                if let Some((list, _)) = layout {
                    rt::pin_process("controller latency", list).map_err(|e| e.to_string())?;
                }
                // The plant's pacing, exactly (see `plant-sim run`).
                let _ = rt::precise_timers();
                raw_round_trip_here(me, rate_hz, samples, realtime)
            })
            .join()
            .unwrap_or_else(|_| Err("the round-trip thread panicked".into()));
        stop.store(true, Ordering::Relaxed);
        let kernel_recognizer_cpu = other
            .join()
            .unwrap_or_else(|_| Err("the kernel thread panicked".into()))?;
        let (raw, kernel_loop_cpu, lost) = round_trip?;
        Ok(References {
            raw,
            kernel_loop_cpu,
            kernel_recognizer_cpu,
            lost,
        })
    })
}

/// The raw round trip, and the kernel after each answer: (round trips, kernel times,
/// answers lost), ns.
fn raw_round_trip_here(
    me: &Path,
    rate_hz: f64,
    samples: u64,
    realtime: bool,
) -> Result<(Vec<u64>, Vec<u64>, u64), String> {
    let prefix = unique_run_prefix("latencyraw");
    let names = ServiceNames::new(&prefix).map_err(|e| e.to_string())?;
    let node = node("latency-ping").map_err(|e| e.to_string())?;
    let out: Outbox<PlantStateMsg> =
        Outbox::open(&node, &names.state).map_err(|e| e.to_string())?;
    let inbox: Inbox<CommandMsg> = Inbox::open(&node, &names.command).map_err(|e| e.to_string())?;
    let mut echo = Command::new(me);
    echo.args(["latency-echo", "--prefix", &prefix]);
    if realtime {
        echo.arg("--rt");
    }
    // Killed and reaped however the measurement ends.
    let mut child = Process::spawn("the echo", echo, Output::Null, Output::Inherit)
        .map_err(|e| e.to_string())?;
    let waited = rt::monotonic_ns();
    while out.subscribers() < 1 || inbox.publishers() < 1 {
        if let Ok(Some(status)) = child.exited() {
            return Err(format!("the echo exited at start-up ({status})"));
        }
        if rt::monotonic_ns() - waited > 20_000_000_000 {
            return Err("the echo did not connect within 20 s".into());
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    if realtime {
        if let Some(w) = rt::try_realtime(80).warning("controller latency") {
            eprintln!("{w}");
        }
    }
    let ice = |e: shm_types::services::ChannelError| e.to_string();
    let mut round_trips = Vec::with_capacity(samples as usize);
    let mut kernel = Vec::with_capacity(samples as usize);
    let period = (1e9 / rate_hz).round() as u64;
    let t0 = rt::monotonic_ns() + 5_000_000;
    let mut msg = PlantStateMsg::default();
    let mut lost = 0;
    for n in 0..samples {
        rt::sleep_until_ns(t0 + n * period);
        msg.sequence = n;
        msg.flags = (n + 1 == samples) as u32;
        let sent = rt::monotonic_ns();
        out.send(&msg).map_err(ice)?;
        'wait: loop {
            while let Some(c) = inbox.receive().map_err(ice)? {
                if c.sequence == n {
                    round_trips.push((rt::monotonic_ns() - sent).max(1));
                    break 'wait;
                }
            }
            // An answer is lost when the echo falls more than a buffer behind (safe
            // overflow): count it and go on rather than wait for ever.
            if rt::monotonic_ns() - sent > 100_000_000 {
                lost += 1;
                if lost > 10 + samples / 100 {
                    return Err(format!(
                        "the echo stopped answering at {rate_hz} Hz ({lost} answers lost by \
                         state {n}); the measurement is void"
                    ));
                }
                break;
            }
            inbox.wait(Duration::from_millis(10)).map_err(ice)?;
        }
        // The tick's compute, as the controller does it after a state: on this CPU, at
        // this rate.
        kernel.push(time_kernel());
    }
    drop(child);
    Ok((round_trips, kernel, lost))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_calibration_kernel_is_a_fixed_finite_computation() {
        let x = calibration_kernel(0.5);
        assert!(x.is_finite());
        assert_eq!(x, calibration_kernel(0.5));
        assert!(time_kernel() >= 1);
    }
}
