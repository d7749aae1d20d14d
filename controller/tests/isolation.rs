//! Local isolation, with real processes on real iceoryx2 channels: the loop runs in an
//! iceoryx2 domain of its user alone (`shm_types::services::loop_config`: a root folder
//! 0700, shared memory under the prefix `teleop_u<uid>_`, every object 0600), and another
//! local user can neither attach to it nor disturb it.
//!
//! The other user is `nobody` (uid/gid 65534), taken by a child process through setuid —
//! possible when the test runs as root (as CI does); otherwise the test says so and skips.
//! Every child is killed and reaped when its guard drops; every wait has a watchdog.

mod loop_common;

use loop_common::{bin_dir, out_dir, start, train_planar_model, Output, Process, Stream, SERIAL};
use shm_types::services::{self, local_domain};
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const NOBODY: u32 = 65534;

/// Runs `program args` as `nobody` (setuid in the child) with a watchdog; its output.
fn as_nobody(program: &str, args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    let mut cmd = Command::new(program);
    cmd.args(args)
        .env_clear()
        .env("PATH", "/usr/bin:/bin")
        .envs(env.iter().copied())
        .current_dir("/")
        .uid(NOBODY)
        .gid(NOBODY)
        .stdin(Stdio::null());
    let mut child = Process::spawn(
        format!("{program} as nobody"),
        cmd,
        Output::Lines,
        Output::Lines,
    )
    .unwrap();
    let status = child.wait_for(Duration::from_secs(30)).unwrap();
    std::process::Output {
        status,
        stdout: child.text(Stream::Stdout).into_bytes(),
        stderr: child.text(Stream::Stderr).into_bytes(),
    }
}

fn root_user() -> bool {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() == 0 }
}

#[test]
fn another_user_can_neither_attach_to_nor_disturb_the_loop() {
    if !root_user() {
        eprintln!(
            "SKIPPED: another_user_can_neither_attach_to_nor_disturb_the_loop needs root to \
             run a child as another user (setuid to nobody); run the tests as root (CI does)"
        );
        return;
    }
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = out_dir("isolation");
    let model = train_planar_model(&dir);
    let domain = local_domain();
    let prefix = services::unique_run_prefix("iso");
    let common = ["--prefix", &prefix, "--clock", "lockstep", "--no-rt"];
    let mut rec = start(
        "recognizer",
        "recognizer",
        &[
            &[
                "run",
                "--model",
                model.to_str().unwrap(),
                "--idle-timeout",
                "30",
            ],
            &common[..],
        ]
        .concat(),
        dir.join("recognizer.log"),
    );
    let mut ctl = start(
        "controller",
        "controller",
        &[&["run", "--idle-timeout", "30"], &common[..]].concat(),
        dir.join("controller.log"),
    );
    let plant_out = dir.join("plant");
    let mut plant = start(
        "plant-sim",
        "plant-sim",
        &[
            &[
                "run",
                "--duration",
                "8",
                "--peer-timeout",
                "20",
                "--seed",
                "3",
                "--out",
                plant_out.to_str().unwrap(),
            ],
            &common[..],
        ]
        .concat(),
        dir.join("plant.log"),
    );
    let started = Instant::now();
    while !plant.log_text().contains("started") {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "watchdog: the plant never started; {}",
            plant.log_text()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    // The running loop's objects: all ours, all private.
    let ours: Vec<PathBuf> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&domain.prefix))
        .map(|e| e.path())
        .collect();
    assert!(ours.len() >= 10, "the loop's shared memory: {ours:?}");

    // Another user tries everything a shell can: read, truncate, remove every shared
    // memory object of the loop, list and empty its root folder.
    let shm: Vec<String> = ours.iter().map(|p| p.display().to_string()).collect();
    let script = format!(
        "for f in {shm}; do \
           cat \"$f\" >/dev/null 2>&1 && echo \"READ $f\"; \
           ( : > \"$f\" ) 2>/dev/null && echo \"TRUNCATED $f\"; \
           rm -f \"$f\" 2>/dev/null; [ -e \"$f\" ] || echo \"REMOVED $f\"; \
         done; \
         ls {root} >/dev/null 2>&1 && echo LISTED; \
         rm -rf {root}services {root}nodes 2>/dev/null; \
         echo done",
        shm = shm.join(" "),
        root = domain.root
    );
    let out = as_nobody("/bin/sh", &["-c", &script], &[]);
    let said = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(said.trim_end().ends_with("done"), "{said}");
    for word in ["READ", "TRUNCATED", "REMOVED", "LISTED"] {
        assert!(!said.contains(word), "nobody could: {said}");
    }
    for folder in ["services", "nodes"] {
        assert!(
            std::path::Path::new(&format!("{}{folder}", domain.root)).is_dir(),
            "nobody emptied the root folder ({folder})"
        );
    }
    // Nor can it join the loop as a process: pointed at the loop's domain, the
    // controller refuses the folder that is not its user's and exits 1 with the reason.
    let attach = as_nobody(
        bin_dir().join("controller").to_str().unwrap(),
        &["run", "--prefix", &prefix, "--idle-timeout", "2", "--no-rt"],
        &[(services::ROOT_ENV, domain.root.trim_end_matches('/'))],
    );
    let why = String::from_utf8_lossy(&attach.stderr).to_string();
    assert_eq!(attach.status.code(), Some(1), "{why}");
    assert!(
        why.contains("owned by uid 0") || why.contains("cannot"),
        "{why}"
    );

    // The loop did not notice: every tick answered, and it ends normally.
    assert!(
        plant.wait_for(Duration::from_secs(120)).unwrap().success(),
        "{}",
        plant.log_text()
    );
    let p: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(plant_out.join("plant.json")).unwrap())
            .unwrap();
    assert_eq!(p["ticks"], 8000, "{p}");
    assert_eq!(p["commands_missing"], 0, "{p}");
    assert!(ctl.wait_for(Duration::from_secs(20)).unwrap().success());
    assert!(rec.wait_for(Duration::from_secs(20)).unwrap().success());
}

#[test]
fn shared_memory_squatted_by_another_user_is_refused_with_its_owner() {
    if !root_user() {
        eprintln!(
            "SKIPPED: shared_memory_squatted_by_another_user_is_refused_with_its_owner needs \
             root to create a file as another user (setuid to nobody)"
        );
        return;
    }
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let domain = local_domain();
    let squat = format!("/dev/shm/{}squat-{}", domain.prefix, std::process::id());
    let out = as_nobody(
        "/bin/sh",
        &["-c", &format!("touch {squat} && chmod 666 {squat}")],
        &[],
    );
    assert!(out.status.success(), "{out:?}");
    /// Removes the squatter's file however the test ends.
    struct Remove(String);
    impl Drop for Remove {
        fn drop(&mut self) {
            let _ = std::fs::remove_file(&self.0);
        }
    }
    let _remove = Remove(squat.clone());
    let dir = out_dir("isolation-squat");
    let prefix = services::unique_run_prefix("squat");
    let mut ctl = start(
        "controller",
        "controller",
        &["run", "--prefix", &prefix, "--idle-timeout", "2", "--no-rt"],
        dir.join("controller.log"),
    );
    let status = ctl.wait_for(Duration::from_secs(30)).unwrap();
    let log = ctl.log_text();
    assert_eq!(status.code(), Some(1), "{log}");
    assert!(
        log.contains(&squat) && log.contains(&format!("belongs to uid {NOBODY}")),
        "{log}"
    );
}

#[test]
fn a_rogue_holding_a_publisher_slot_is_named_with_its_pid_and_the_peer_exits_1() {
    // A same-user rogue can open the loop's channels (it is the loop's user); holding the
    // command channel's one publisher slot, it makes a restarted controller fail at once.
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = out_dir("isolation-slot");
    let prefix = services::unique_run_prefix("slot");
    let names = services::ServiceNames::new(&prefix).unwrap();
    let node = services::node("rogue-slot").unwrap();
    let _held: services::Outbox<shm_types::messages::CommandMsg> =
        services::Outbox::open(&node, &names.command).unwrap();
    let mut ctl = start(
        "controller",
        "controller",
        &["run", "--prefix", &prefix, "--idle-timeout", "5", "--no-rt"],
        dir.join("controller.log"),
    );
    let status = ctl.wait_for(Duration::from_secs(30)).unwrap();
    let log = ctl.log_text();
    assert_eq!(status.code(), Some(1), "{log}");
    assert!(
        log.contains(&format!("held by pid {}", std::process::id())),
        "{log}"
    );
}
