//! The example driver as the plant of the real loop: `example-driver`, `controller run` and
//! `recognizer run` as three processes on real iceoryx2 channels (a fresh run prefix, a
//! watchdog, children always killed and reaped). The controller is SIGKILLed half-way; the
//! driver's watchdog must halt the robot. And SIGTERM ends the driver with a last END_OF_RUN state.

use serde_json::Value;
use shm_types::messages::PlantStateMsg;
use shm_types::services::{self, unique_run_prefix, Inbox, ServiceNames};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};
use teleop_harness::{Output, Process, Stream};

/// Kills and reaps every child however the test ends (each a [`Process`] guard), then
/// removes what they left.
struct Children(Vec<Process>);

impl Drop for Children {
    fn drop(&mut self) {
        self.0.clear();
        services::cleanup_dead_nodes();
    }
}

/// `program` of the binaries' folder with `args`, its stdout kept line by line (`keep`) or
/// discarded, its stderr in `log`.
fn start(dir: &Path, program: &str, args: &[&str], keep: bool, log: PathBuf) -> Process {
    let mut cmd = Command::new(dir.join(program));
    cmd.args(args);
    let stdout = if keep { Output::Lines } else { Output::Null };
    Process::spawn(program, cmd, stdout, Output::File(log)).unwrap()
}

/// The controller in plain admittance (assist off, realtime) on `prefix`, its log in `out`.
fn admittance_controller(dir: &Path, prefix: &str, out: &Path) -> Process {
    let args = [
        "run",
        "--prefix",
        prefix,
        "--clock",
        "realtime",
        "--assist",
        "off",
        "--no-rt",
        "--idle-timeout",
        "20",
    ];
    start(dir, "controller", &args, false, out.join("controller.log"))
}

/// The directory of `example-driver`; `controller`, `recognizer` and `plant-sim` live in
/// the same target dir (built with the test's profile when missing).
fn bin_dir() -> PathBuf {
    let me = PathBuf::from(env!("CARGO_BIN_EXE_example-driver"));
    let dir = me.parent().unwrap().to_path_buf();
    let packages = ["controller", "recognizer", "plant-sim"];
    if packages
        .iter()
        .any(|n| teleop_harness::sibling(&dir, n).is_err())
    {
        teleop_harness::cargo_build(&dir, &packages, false).unwrap();
    }
    dir
}

fn run_ok(cmd: &mut Command, what: &str) {
    let out = cmd.output().unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(
        out.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A recogniser model trained like the demo's: three synthetic-operator runs of the planar
/// task, `recognizer train` with its defaults.
fn train_model(dir: &Path, out: &Path) -> PathBuf {
    let data = out.join("train.csv");
    let model = out.join("model.json");
    run_ok(
        Command::new(dir.join("plant-sim"))
            .args([
                "synth", "--task", "planar", "--runs", "3", "--seed", "1001", "--out",
            ])
            .arg(&data),
        "plant-sim synth",
    );
    run_ok(
        Command::new(dir.join("recognizer"))
            .arg("train")
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(&model)
            // The light model this test was written against (4-state gestemes, composed
            // task input), not `train`'s heavier cross-validated default.
            .args([
                "--preset",
                "paper",
                "--task-input",
                "composed",
                "--select",
                "off",
            ]),
        "recognizer train",
    );
    model
}

#[test]
fn the_loop_closes_on_the_example_driver_and_its_watchdog_halts_when_the_controller_dies() {
    let dir = bin_dir();
    let out = dir
        .join("driver-tests")
        .join(format!("loop-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let model = train_model(&dir, &out);
    let prefix = unique_run_prefix("driver");
    let model = model.to_str().unwrap();
    let mut children = Children(vec![
        start(
            &dir,
            "recognizer",
            &[
                "run", "--prefix", &prefix, "--clock", "realtime", "--no-rt", "--model", model,
            ],
            false,
            out.join("recognizer.log"),
        ),
        // Plain admittance: the command's tool velocity is c·(filtered push) along the push.
        admittance_controller(&dir, &prefix, &out),
        start(
            &dir,
            "example-driver",
            &[
                "--run", // the old name of --prefix, kept as an alias
                &prefix,
                "--rate",
                "1000",
                "--duration",
                "3",
                "--json",
                "--wrench",
                "5,0,0,0,0,0",
                "--peer-timeout",
                "20",
            ],
            true,
            out.join("driver.log"),
        ),
    ]);

    // Watch the state channel as a monitor (a third subscriber): once 1.5 s of states went
    // out, kill the controller.
    let node = services::node("driver-test").unwrap();
    let names = ServiceNames::new(&prefix).unwrap();
    let monitor: Inbox<PlantStateMsg> = Inbox::open(&node, &names.state).unwrap();
    let started = Instant::now();
    let limit = Duration::from_secs(60);
    let mut newest = None;
    while newest.is_none_or(|s: u64| s < 1500) {
        assert!(
            started.elapsed() < limit,
            "watchdog: no state 1500 within {limit:?} (newest {newest:?}); logs in {}",
            out.display()
        );
        monitor.wait(Duration::from_millis(20)).unwrap();
        while let Some(s) = monitor.receive().unwrap() {
            newest = Some(s.sequence);
        }
    }
    children.0[1].kill().unwrap(); // SIGKILL, reaped

    // The driver runs to its end (3 s) and the recogniser stops on END_OF_RUN.
    let mut end = None;
    while end.is_none() {
        assert!(
            started.elapsed() < limit,
            "watchdog: the driver did not finish within {limit:?}; logs in {}",
            out.display()
        );
        while monitor.receive().unwrap().is_some() {}
        end = children.0[2].exited().unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        end.unwrap().success(),
        "example-driver failed; logs in {}",
        out.display()
    );
    let report: Value =
        serde_json::from_str(&children.0[2].text(Stream::Stdout)).expect("the driver's JSON");
    let recognizer_end = Instant::now();
    while children.0[0].is_running() {
        assert!(
            recognizer_end.elapsed() < Duration::from_secs(10),
            "the recogniser did not stop on END_OF_RUN"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(children.0[0].exited().unwrap().unwrap().success());
    drop(children);

    let get = |k: &str| {
        report[k]
            .as_u64()
            .unwrap_or_else(|| panic!("{k}: {report}"))
    };
    assert_eq!(get("ticks"), 3000);
    assert_eq!(get("states_published"), 3001);
    // Commands answered the driver's states: every one for a state it had published (none
    // foreign), none refused, and many (the controller lived for half the run and more).
    let commands = get("commands");
    let last = get("last_command_sequence");
    assert!(
        last >= 1000,
        "the controller answered until about state 1500: {report}"
    );
    assert!(
        commands > last / 2,
        "most states up to the kill answered: {report}"
    );
    assert_eq!(get("foreign_commands"), 0);
    assert_eq!(get("rejected_commands"), 0);
    // The answer is the admittance's to the driver's wrench: the tool is sent along the push.
    let v: Vec<f64> = report["last_velocity_command_tool_velocity"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!(v[0] > 0.01, "the tool is commanded along +x: {v:?}");
    assert!(v[1].abs() < 0.1 * v[0] && v[2].abs() < 0.1 * v[0], "{v:?}");
    // Intents arrived, for states of this run.
    assert!(get("intents") > 1000, "{report}");
    assert!(get("newest_intent_sequence") >= 2900, "{report}");
    // The watchdog halted the robot at the latest on the step from the second state after
    // the last command (exactly the second unless that command itself came late; the rule
    // is unit-tested), and it stayed halted to the end.
    let halt = get("watchdog_halt_ticks_after_last_command");
    assert!((1..=2).contains(&halt), "{report}");
    assert_eq!(report["halted_at_end"], true);
    assert!(get("watchdog_halts") >= 2998 - last, "{report}");
}

#[test]
fn the_driver_has_help_and_refuses_bad_options_with_a_message() {
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_example-driver"));
    let help = Command::new(&exe).arg("--help").output().unwrap();
    assert!(help.status.success());
    let text = String::from_utf8_lossy(&help.stdout);
    for option in ["--prefix", "--rate", "--duration", "--wrench"] {
        assert!(text.contains(option), "{option}: {text}");
    }
    for (args, needle) in [
        (&["--prefix", "a/b"][..], "prefix"),
        (&["--prefix", "x", "--rate", "0"][..], "--rate"),
        (&["--prefix", "x", "--duration", "nan"][..], "--duration"),
        (&["--prefix", "x", "--wrench", "1,2,3"][..], "six"),
        (&["--prefix", "x", "--wrench", "1,2,3,4,5,inf"][..], "inf"),
    ] {
        let out = Command::new(&exe).args(args).output().unwrap();
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn sigterm_ends_the_driver_cleanly_with_a_last_end_of_run_state() {
    let dir = bin_dir();
    let out = dir
        .join("driver-tests")
        .join(format!("sigterm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let prefix = unique_run_prefix("driver-term");
    let mut children = Children(vec![
        admittance_controller(&dir, &prefix, &out),
        start(
            &dir,
            "example-driver",
            &[
                "--prefix",
                &prefix,
                "--duration",
                "60",
                "--no-recognizer",
                "--peer-timeout",
                "20",
                "--json",
            ],
            true,
            out.join("driver.log"),
        ),
    ]);
    let node = services::node("driver-term-test").unwrap();
    let names = ServiceNames::new(&prefix).unwrap();
    let monitor: Inbox<PlantStateMsg> = Inbox::open(&node, &names.state).unwrap();
    let started = Instant::now();
    let limit = Duration::from_secs(60);
    let mut newest: Option<PlantStateMsg> = None;
    while newest.is_none_or(|s| s.sequence < 300) {
        assert!(
            started.elapsed() < limit,
            "no state 300; logs in {}",
            out.display()
        );
        monitor.wait(Duration::from_millis(20)).unwrap();
        while let Some(s) = monitor.receive().unwrap() {
            newest = Some(s);
        }
    }
    children.0[1].signal(libc::SIGTERM).unwrap();
    let mut end = None;
    while end.is_none() {
        assert!(
            started.elapsed() < limit,
            "the driver did not end on SIGTERM; logs in {}",
            out.display()
        );
        while let Some(s) = monitor.receive().unwrap() {
            newest = Some(s);
        }
        end = children.0[1].exited().unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    while let Some(s) = monitor.receive().unwrap() {
        newest = Some(s);
    }
    assert!(
        end.unwrap().success(),
        "exit status {end:?}; logs in {}",
        out.display()
    );
    let last = newest.unwrap();
    assert_ne!(last.flags & shm_types::messages::state_flags::END_OF_RUN, 0);
    assert!(last.sequence < 60_000, "ended early, at {}", last.sequence);
    // The last state reports the motors halted.
    assert!(last
        .joint_status
        .iter()
        .all(|s| s & shm_types::messages::joint_status::HALTED != 0));
    // The controller saw the END_OF_RUN and ended too.
    let controller_end = Instant::now();
    while children.0[0].is_running() {
        assert!(
            controller_end.elapsed() < Duration::from_secs(10),
            "the controller did not stop on END_OF_RUN"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(children.0[0].exited().unwrap().unwrap().success());
}
