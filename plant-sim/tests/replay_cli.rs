//! `plant-sim replay` refuses what it cannot play, with a clear message and before it opens
//! any channel: a file that is not MCAP, a missing file.

use std::process::Command;

fn plant_sim() -> Command {
    Command::new(env!("CARGO_BIN_EXE_plant-sim"))
}

#[test]
fn replay_refuses_a_file_that_is_not_a_recording() {
    let dir = std::env::temp_dir().join(format!("plant-sim-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bogus = dir.join("ticks.csv");
    std::fs::write(&bogus, "sequence,time\n0,0\n").unwrap();
    let out = plant_sim().arg("replay").arg(&bogus).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("not an MCAP file"), "{err}");
    let out = plant_sim()
        .arg("replay")
        .arg(dir.join("missing.mcap"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot read"));
    let help = plant_sim().args(["replay", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(help.contains("--clock") && help.contains("--record") && help.contains("--prefix"));
    std::fs::remove_dir_all(&dir).unwrap();
}
