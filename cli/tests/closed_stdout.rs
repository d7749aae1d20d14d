//! A command whose output goes into a reader that has already gone (`… | head` after its
//! first line) ends by SIGPIPE, quietly, as Unix tools do: no panic ("failed printing to
//! stdout"), no exit status 101. The pipe's read end is closed before the command starts,
//! so its first write fails every time (no race with the reader).

use std::os::unix::process::ExitStatusExt;
use std::path::PathBuf;
use std::process::{Command, Stdio};

fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent().unwrap().parent().unwrap().join(name)
}

#[test]
fn printing_into_a_closed_pipe_ends_by_sigpipe_not_a_panic() {
    for (name, args) in [("controller", &["run", "--print-config"][..])] {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let out = Command::new(bin(name))
            .args(args)
            .stdin(Stdio::null())
            .stdout(writer)
            .stderr(Stdio::piped())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !stderr.contains("panicked"),
            "{name} {args:?} panicked: {stderr}"
        );
        assert_eq!(
            out.status.signal(),
            Some(libc::SIGPIPE),
            "{name} {args:?}: {:?}, stderr: {stderr}",
            out.status
        );
    }
}
