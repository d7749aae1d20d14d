//! `check-driver` against real drivers over real iceoryx2 channels (each run its own
//! prefix, every child killed and reaped): `plant-sim run --clock realtime`, the Rust
//! `example-driver` and the Python example driver must pass every rule; a Python driver
//! that ignores halts must fail, naming the rule. And the Python driver in the real loop
//! (`controller run`, `recognizer run`): the loop closes, its watchdog halts ≤ 2 ticks
//! after the controller is killed, SIGTERM ends it with a last END_OF_RUN state.

use shm_types::messages::{state_flags, CommandMsg, PlantStateMsg};
use shm_types::services::{self, unique_run_prefix, Inbox, ServiceNames};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};
use teleop_harness::{Output, Process, Stream};

/// Kills and reaps every child however the test ends (each a [`Process`] guard), then
/// removes what they left in shared memory.
struct Children(Vec<Process>);

impl Drop for Children {
    fn drop(&mut self) {
        self.0.clear();
        services::cleanup_dead_nodes();
    }
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The target dir of `check-driver`; the drivers and the loop are built there when missing.
fn bin_dir() -> PathBuf {
    let me = PathBuf::from(env!("CARGO_BIN_EXE_check-driver"));
    let dir = me.parent().unwrap().to_path_buf();
    let packages = ["controller", "recognizer", "plant-sim", "example-driver"];
    if packages
        .iter()
        .any(|n| teleop_harness::sibling(&dir, n).is_err())
    {
        teleop_harness::cargo_build(&dir, &packages, false).unwrap();
    }
    dir
}

fn python_driver() -> PathBuf {
    root().join("examples/python-driver/driver.py")
}

/// Runs `check-driver --until-end` against a driver started by `start` on a fresh prefix;
/// SIGTERMs the driver when the checker says its checks are done. Returns the checker's
/// exit code and report.
fn check(start: impl FnOnce(&str) -> Command) -> (i32, String) {
    let prefix = unique_run_prefix("chk");
    let mut children = Children(Vec::new());
    children
        .0
        .push(Process::spawn("the driver", start(&prefix), Output::Null, Output::Inherit).unwrap());
    let mut cmd = Command::new(bin_dir().join("check-driver"));
    cmd.args([
        "--prefix",
        &prefix,
        "--seconds",
        "3",
        "--until-end",
        "--end-timeout",
        "20",
    ])
    .arg("--arm")
    .arg(root().join("assets/arms/powercube.json"));
    let mut checker = Process::spawn("check-driver", cmd, Output::Lines, Output::Lines).unwrap();
    // Watch its stderr for "checks done", then ask the driver to end.
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut asked = false;
    let status = loop {
        if let Some(s) = checker.exited().unwrap() {
            break s;
        }
        if !asked && checker.text(Stream::Stderr).contains("checks done") {
            // (a driver that has ended already is not signalled)
            let _ = children.0[0].signal(libc::SIGTERM);
            asked = true;
        }
        if Instant::now() > deadline {
            checker.kill().unwrap();
            panic!("check-driver did not finish within 120 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    eprintln!("{}", checker.text(Stream::Stderr));
    let report = checker.text(Stream::Stdout);
    eprintln!("{report}");
    (status.code().unwrap_or(-1), report)
}

#[test]
fn plant_sim_keeps_every_rule() {
    let dir = bin_dir();
    let (code, report) = check(|prefix| {
        let mut c = Command::new(dir.join("plant-sim"));
        c.args([
            "run", "--prefix", prefix, "--clock", "realtime", "--rate", "1000",
        ])
        .args(["--duration", "60", "--no-rt"]);
        c
    });
    assert_eq!(code, 0, "{report}");
    assert!(report.contains("PASS end of run"), "{report}");
}

#[test]
fn the_rust_example_driver_keeps_every_rule() {
    let dir = bin_dir();
    let (code, report) = check(|prefix| {
        let mut c = Command::new(dir.join("example-driver"));
        c.args(["--prefix", prefix, "--rate", "1000", "--duration", "60"]);
        c
    });
    assert_eq!(code, 0, "{report}");
}

#[test]
fn the_python_example_driver_keeps_every_rule() {
    let (code, report) = check(|prefix| {
        let mut c = Command::new("python3");
        c.arg(python_driver())
            .args(["--prefix", prefix, "--rate", "250", "--duration", "60"]);
        c
    });
    assert_eq!(code, 0, "{report}");
}

#[test]
fn a_driver_that_ignores_halts_fails_naming_the_rule() {
    let (code, report) = check(|prefix| {
        let mut c = Command::new("python3");
        c.arg(root().join("driver-check/tests/fixtures/halt_ignoring_driver.py"))
            .args(["--prefix", prefix, "--rate", "250", "--duration", "60"]);
        c
    });
    assert_eq!(code, 1, "{report}");
    assert!(report.contains("FAIL halt obeyed"), "{report}");
    assert!(
        report.contains("PASS watchdog: halt"),
        "only the halt rule: {report}"
    );
}

fn run_ok(cmd: &mut Command, what: &str) {
    let out = cmd.output().unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(
        out.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn the_python_driver_closes_the_real_loop_and_halts_when_the_controller_dies() {
    let dir = bin_dir();
    let out = std::env::temp_dir().join(unique_run_prefix("pyloop"));
    std::fs::create_dir_all(&out).unwrap();
    let (data, model) = (out.join("train.csv"), out.join("model.json"));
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
            .arg(&model),
        "recognizer train",
    );
    let prefix = unique_run_prefix("pyloop");
    let names = ServiceNames::new(&prefix).unwrap();
    let node = services::node("pyloop-monitor").unwrap();
    let states: Inbox<PlantStateMsg> = Inbox::open(&node, &names.state).unwrap();
    let commands: Inbox<CommandMsg> = Inbox::open(&node, &names.command).unwrap();
    let mut children = Children(Vec::new());
    let mut controller = Command::new(dir.join("controller"));
    controller
        .args([
            "run", "--prefix", &prefix, "--clock", "realtime", "--assist", "adaptive",
        ])
        .args(["--no-rt", "--idle-timeout", "60"])
        .arg("--arm")
        .arg(root().join("assets/arms/powercube.json"));
    let mut recognizer = Command::new(dir.join("recognizer"));
    recognizer
        .args([
            "run", "--prefix", &prefix, "--clock", "realtime", "--no-rt", "--model",
        ])
        .arg(&model);
    let mut driver = Command::new("python3");
    driver
        .arg(python_driver())
        .args(["--prefix", &prefix, "--rate", "250", "--duration", "60"]);
    for (name, cmd, stderr) in [
        ("controller", controller, Output::Null),
        ("recognizer", recognizer, Output::Null),
        ("the Python driver", driver, Output::Lines),
    ] {
        children
            .0
            .push(Process::spawn(name, cmd, Output::Inherit, stderr).unwrap());
    }
    let mut seen: Vec<PlantStateMsg> = Vec::new();
    let mut last_command = None;
    let mut answered = std::collections::HashSet::new();
    let mut pump = |seen: &mut Vec<PlantStateMsg>, until: Duration| {
        let t = Instant::now();
        while t.elapsed() < until {
            while let Some(s) = states.receive().unwrap() {
                seen.push(s);
            }
            while let Some(c) = commands.receive().unwrap() {
                answered.insert(c.sequence);
                last_command = Some(c.sequence);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        (last_command, answered.len())
    };
    // The loop closes: 4 s at 250 Hz.
    let deadline = Instant::now() + Duration::from_secs(30);
    while seen.len() < 1000 && Instant::now() < deadline {
        pump(&mut seen, Duration::from_millis(100));
    }
    let (_, n_answered) = pump(&mut seen, Duration::from_millis(100));
    assert!(
        seen.len() >= 1000,
        "the driver published {} states",
        seen.len()
    );
    assert!(
        n_answered as f64 >= 0.9 * seen.len() as f64,
        "{n_answered} of {} states answered",
        seen.len()
    );
    // Kill the controller: the watchdog halts within 2 ticks of the last command.
    children.0[0].kill().unwrap();
    let (last, _) = pump(&mut seen, Duration::from_millis(500));
    let last = last.expect("commands came");
    let halted = seen
        .iter()
        .find(|s| s.sequence > last && s.flags & state_flags::WATCHDOG_HALT != 0)
        .expect("a WATCHDOG_HALT state after the controller died");
    let delay = halted.sequence - 1 - last;
    assert!(
        delay <= 2,
        "halted {delay} ticks after the last command {last}"
    );
    assert!(halted.applied_commands.iter().all(|v| *v == 0.0));
    // SIGTERM: a last END_OF_RUN state, exit 0.
    children.0[2].signal(libc::SIGTERM).unwrap();
    let t = Instant::now();
    let status = loop {
        if let Some(s) = children.0[2].exited().unwrap() {
            break s;
        }
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "the driver ignored SIGTERM"
        );
        pump(&mut seen, Duration::from_millis(20));
    };
    pump(&mut seen, Duration::from_millis(100));
    assert!(status.success(), "the driver exited with {status}");
    let end = seen.last().unwrap();
    assert!(
        end.flags & state_flags::END_OF_RUN != 0,
        "last state flags {:#x}",
        end.flags
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_controller_refuses_a_driver_with_another_arm_and_a_bad_arm_file() {
    let dir = bin_dir();
    let tmp = std::env::temp_dir().join(unique_run_prefix("arms"));
    std::fs::create_dir_all(&tmp).unwrap();
    let mut arm: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("assets/arms/powercube.json")).unwrap(),
    )
    .unwrap();
    arm["tool_offset"] = 0.12.into();
    let other = tmp.join("longer-tool.json");
    std::fs::write(&other, arm.to_string()).unwrap();
    arm["joints"].as_array_mut().unwrap().pop();
    let five = tmp.join("five-joints.json");
    std::fs::write(&five, arm.to_string()).unwrap();

    // A bad file: one line, exit 1, before anything opens.
    let out = Command::new(dir.join("controller"))
        .args(["run", "--prefix", "never", "--arm"])
        .arg(&five)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("five-joints.json: joints: 5 given, the contract carries exactly 6"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");

    // The driver drives another arm: the controller sends nothing and says why.
    let prefix = unique_run_prefix("arms");
    let names = ServiceNames::new(&prefix).unwrap();
    let node = services::node("arms-monitor").unwrap();
    let commands: Inbox<CommandMsg> = Inbox::open(&node, &names.command).unwrap();
    let mut children = Children(Vec::new());
    let mut controller = Command::new(dir.join("controller"));
    controller.args([
        "run",
        "--prefix",
        &prefix,
        "--clock",
        "realtime",
        "--no-rt",
        "--idle-timeout",
        "3",
    ]);
    children
        .0
        .push(Process::spawn("controller", controller, Output::Inherit, Output::Lines).unwrap());
    let mut driver = Command::new(dir.join("example-driver"));
    driver
        .args([
            "--prefix",
            &prefix,
            "--rate",
            "500",
            "--duration",
            "20",
            "--no-recognizer",
        ])
        .arg("--arm")
        .arg(&other);
    children
        .0
        .push(Process::spawn("example-driver", driver, Output::Inherit, Output::Null).unwrap());
    let t = Instant::now();
    let status = loop {
        if let Some(s) = children.0[0].exited().unwrap() {
            break s;
        }
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "the controller went on"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let err = children.0[0].text(Stream::Stderr);
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains(
            "the plant drives another arm (give both the same --arm file); no command sent"
        ),
        "{err}"
    );
    assert!(commands.receive().unwrap().is_none(), "a command was sent");
    let _ = std::fs::remove_dir_all(&tmp);
}
