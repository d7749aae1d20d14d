//! A named child process: started with its output routed, waited for with a deadline,
//! signalled by pid, and always reaped.

use crate::{read_lossy, tail, HarnessError, TAIL_LINES};
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How often a wait looks at the child again. Short: the loop's tests measure recovery in
/// tens of milliseconds, and a poll is one waitpid(2).
const POLL: Duration = Duration::from_millis(5);

/// How long, after the child exited, its kept lines may take to arrive. Bounded: a
/// grandchild that inherited the pipe would otherwise hold the wait open.
const DRAIN: Duration = Duration::from_secs(1);

/// Where one output stream of a child goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Output {
    /// Discarded (`/dev/null`).
    Null,
    /// The parent's own stream.
    Inherit,
    /// Written to this file (created, or truncated).
    File(PathBuf),
    /// Kept in memory line by line, each with the time it arrived
    /// ([`Process::lines`], [`Process::wait_for_line_after`]).
    Lines,
}

/// One of a child's two output streams.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// Its standard output.
    Stdout,
    /// Its standard error: the log of the workspace's processes.
    Stderr,
}

impl Stream {
    /// `stdout` or `stderr`.
    pub fn name(self) -> &'static str {
        match self {
            Stream::Stdout => "stdout",
            Stream::Stderr => "stderr",
        }
    }
}

/// Lines read from a pipe by a thread of their own.
#[derive(Clone, Default)]
struct Kept {
    lines: Arc<Mutex<Vec<(Instant, String)>>>,
    /// The pipe reached its end (every writer closed it).
    done: Arc<AtomicBool>,
}

impl Kept {
    fn read_from(pipe: impl Read + Send + 'static) -> Kept {
        let kept = Kept::default();
        let (lines, done) = (kept.lines.clone(), kept.done.clone());
        std::thread::spawn(move || {
            let mut reader = BufReader::new(pipe);
            let mut buf = Vec::new();
            loop {
                buf.clear();
                match reader.read_until(b'\n', &mut buf) {
                    Ok(0) | Err(_) => break,
                    Ok(_) => {
                        let line = String::from_utf8_lossy(&buf);
                        let line = line.trim_end_matches(['\n', '\r']).to_string();
                        if let Ok(mut l) = lines.lock() {
                            l.push((Instant::now(), line));
                        }
                    }
                }
            }
            done.store(true, Ordering::Release);
        });
        kept
    }

    fn snapshot(&self) -> Vec<(Instant, String)> {
        match self.lines.lock() {
            Ok(l) => l.clone(),
            Err(poisoned) => poisoned.into_inner().clone(),
        }
    }

    fn text(&self) -> String {
        let lines: Vec<String> = self.snapshot().into_iter().map(|(_, l)| l).collect();
        lines.join("\n")
    }

    /// Waits (bounded) until the reader has seen the pipe's end.
    fn drain(&self) {
        let until = Instant::now() + DRAIN;
        while !self.done.load(Ordering::Acquire) && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

/// Where a stream went, as far as reading it back is concerned.
enum Sink {
    Elsewhere,
    File(PathBuf),
    Kept(Kept),
}

impl Sink {
    fn stdio(output: &Output) -> Result<(Stdio, Sink), HarnessError> {
        Ok(match output {
            Output::Null => (Stdio::null(), Sink::Elsewhere),
            Output::Inherit => (Stdio::inherit(), Sink::Elsewhere),
            Output::File(path) => {
                let file = std::fs::File::create(path).map_err(|source| HarnessError::Log {
                    path: path.clone(),
                    source,
                })?;
                (Stdio::from(file), Sink::File(path.clone()))
            }
            // The reader starts once the child exists.
            Output::Lines => (Stdio::piped(), Sink::Kept(Kept::default())),
        })
    }

    fn text(&self) -> String {
        match self {
            Sink::Elsewhere => String::new(),
            Sink::File(path) => read_lossy(path),
            Sink::Kept(k) => k.text(),
        }
    }
}

/// A running (or exited) child with a name. Dropped while its child runs, it SIGKILLs and
/// reaps it.
pub struct Process {
    name: String,
    child: Child,
    /// Set once the child is reaped; from then on its pid is never signalled.
    status: Option<ExitStatus>,
    stdout: Sink,
    stderr: Sink,
}

impl Process {
    /// Starts `cmd` as the child `name` (the name its errors and messages use), its stdout
    /// and stderr sent where `stdout` and `stderr` say. Its stdin is what `cmd` says (by
    /// default the parent's).
    pub fn spawn(
        name: impl Into<String>,
        mut cmd: Command,
        stdout: Output,
        stderr: Output,
    ) -> Result<Process, HarnessError> {
        let name = name.into();
        let (out_stdio, mut out_sink) = Sink::stdio(&stdout)?;
        let (err_stdio, mut err_sink) = Sink::stdio(&stderr)?;
        let mut child = cmd
            .stdout(out_stdio)
            .stderr(err_stdio)
            .spawn()
            .map_err(|source| HarnessError::Spawn {
                name: name.clone(),
                source,
            })?;
        if let (Sink::Kept(k), Some(pipe)) = (&mut out_sink, child.stdout.take()) {
            *k = Kept::read_from(pipe);
        }
        if let (Sink::Kept(k), Some(pipe)) = (&mut err_sink, child.stderr.take()) {
            *k = Kept::read_from(pipe);
        }
        Ok(Process {
            name,
            child,
            status: None,
            stdout: out_sink,
            stderr: err_sink,
        })
    }

    /// The usual child of the loop: stdout discarded, stderr (its log) written to `log`.
    pub fn logged(
        name: impl Into<String>,
        cmd: Command,
        log: impl Into<PathBuf>,
    ) -> Result<Process, HarnessError> {
        Process::spawn(name, cmd, Output::Null, Output::File(log.into()))
    }

    /// Its name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Its process id (valid for signals until it is reaped).
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Its exit status, if it has exited (reaping it); None while it runs. Never blocks.
    pub fn exited(&mut self) -> Result<Option<ExitStatus>, HarnessError> {
        if self.status.is_none() {
            let status = self.child.try_wait().map_err(|source| HarnessError::Wait {
                name: self.name.clone(),
                source,
            })?;
            if let Some(s) = status {
                self.reaped(s);
            }
        }
        Ok(self.status)
    }

    /// Whether it still runs (a status that cannot be read counts as not running).
    pub fn is_running(&mut self) -> bool {
        matches!(self.exited(), Ok(None))
    }

    fn reaped(&mut self, status: ExitStatus) {
        self.status = Some(status);
        for sink in [&self.stdout, &self.stderr] {
            if let Sink::Kept(k) = sink {
                k.drain();
            }
        }
    }

    /// Sends `signal` (e.g. `libc::SIGTERM`) to its pid. Refused once it is reaped: the pid
    /// may be another process's by then.
    pub fn signal(&self, signal: i32) -> Result<(), HarnessError> {
        if self.status.is_some() {
            return Err(HarnessError::Reaped {
                name: self.name.clone(),
            });
        }
        let pid = self.child.id() as libc::pid_t;
        // SAFETY: kill(2) on our own child, which is not reaped yet (only this struct reaps
        // it, and it records that in `status`), so the pid is still its own, if only as a
        // zombie.
        if unsafe { libc::kill(pid, signal) } != 0 {
            return Err(HarnessError::Signal {
                name: self.name.clone(),
                signal,
                source: std::io::Error::last_os_error(),
            });
        }
        Ok(())
    }

    /// Waits until it exits, at most `limit`; a child still running then is killed and
    /// reaped, and the error quotes its log's last lines.
    pub fn wait_for(&mut self, limit: Duration) -> Result<ExitStatus, HarnessError> {
        self.wait_until(Instant::now() + limit)
            .map_err(|e| match e {
                HarnessError::Timeout { name, tail, .. } => {
                    HarnessError::Timeout { name, limit, tail }
                }
                e => e,
            })
    }

    /// [`Process::wait_for`] with an absolute deadline (several waits sharing one watchdog).
    pub fn wait_until(&mut self, deadline: Instant) -> Result<ExitStatus, HarnessError> {
        let began = Instant::now();
        loop {
            if let Some(status) = self.exited()? {
                return Ok(status);
            }
            if Instant::now() >= deadline {
                self.kill()?;
                return Err(HarnessError::Timeout {
                    name: self.name.clone(),
                    limit: deadline.saturating_duration_since(began),
                    tail: self.log_tail(TAIL_LINES),
                });
            }
            std::thread::sleep(POLL);
        }
    }

    /// Asks it to stop: SIGTERM, then, if it has not exited after `grace`, SIGKILL; reaped
    /// either way. Its status (a signal status when it had to be killed). A child that has
    /// already exited just gives its status.
    pub fn terminate(&mut self, grace: Duration) -> Result<ExitStatus, HarnessError> {
        if let Some(status) = self.exited()? {
            return Ok(status);
        }
        self.signal(libc::SIGTERM)?;
        let until = Instant::now() + grace;
        loop {
            if let Some(status) = self.exited()? {
                return Ok(status);
            }
            if Instant::now() >= until {
                return self.kill();
            }
            std::thread::sleep(POLL);
        }
    }

    /// SIGKILL and reap (no grace); its status. A child that has already exited just gives
    /// its status.
    pub fn kill(&mut self) -> Result<ExitStatus, HarnessError> {
        if let Some(status) = self.exited()? {
            return Ok(status);
        }
        let wait_err = |name: &str, source| HarnessError::Wait {
            name: name.to_string(),
            source,
        };
        // Child::kill is SIGKILL to the pid, refused by std once reaped (as above).
        self.child.kill().map_err(|e| wait_err(&self.name, e))?;
        let status = self.child.wait().map_err(|e| wait_err(&self.name, e))?;
        self.reaped(status);
        Ok(status)
    }

    /// Everything the stream said so far: the file's text, or the kept lines; empty when it
    /// went nowhere readable.
    pub fn text(&self, stream: Stream) -> String {
        self.sink(stream).text()
    }

    /// Its log: what it wrote to stderr so far.
    pub fn log_text(&self) -> String {
        self.text(Stream::Stderr)
    }

    /// The last `lines` non-empty lines of its log.
    pub fn log_tail(&self, lines: usize) -> String {
        tail(&self.log_text(), lines)
    }

    /// The file its stderr goes to, if it goes to one.
    pub fn log_path(&self) -> Option<&Path> {
        match &self.stderr {
            Sink::File(p) => Some(p),
            _ => None,
        }
    }

    /// The kept lines of a stream ([`Output::Lines`]) with their arrival times; empty for
    /// a stream that is not kept.
    pub fn lines(&self, stream: Stream) -> Vec<(Instant, String)> {
        match self.sink(stream) {
            Sink::Kept(k) => k.snapshot(),
            _ => Vec::new(),
        }
    }

    /// Waits until the stream has a line containing `pattern` (a log file or kept lines),
    /// at most `limit`; that line. The child is left running either way.
    pub fn wait_for_line(
        &self,
        stream: Stream,
        pattern: &str,
        limit: Duration,
    ) -> Result<String, HarnessError> {
        let until = Instant::now() + limit;
        loop {
            let text = self.text(stream);
            if let Some(line) = text.lines().find(|l| l.contains(pattern)) {
                return Ok(line.to_string());
            }
            if Instant::now() >= until {
                return Err(self.never_said(pattern, limit, &text));
            }
            std::thread::sleep(POLL);
        }
    }

    /// The first kept line (stream [`Output::Lines`]) that arrived at or after `since` and
    /// contains `pattern`, waiting at most `limit`; with its arrival time.
    pub fn wait_for_line_after(
        &self,
        stream: Stream,
        pattern: &str,
        since: Instant,
        limit: Duration,
    ) -> Result<(Instant, String), HarnessError> {
        let Sink::Kept(kept) = self.sink(stream) else {
            return Err(HarnessError::NotCaptured {
                name: self.name.clone(),
                stream,
            });
        };
        let until = Instant::now() + limit;
        loop {
            let lines = kept.snapshot();
            if let Some(hit) = lines
                .iter()
                .find(|(t, l)| *t >= since && l.contains(pattern))
            {
                return Ok(hit.clone());
            }
            if Instant::now() >= until {
                return Err(self.never_said(pattern, limit, &kept.text()));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    fn never_said(&self, pattern: &str, limit: Duration, text: &str) -> HarnessError {
        HarnessError::NeverSaid {
            name: self.name.clone(),
            pattern: pattern.to_string(),
            limit,
            tail: tail(text, TAIL_LINES),
        }
    }

    fn sink(&self, stream: Stream) -> &Sink {
        match stream {
            Stream::Stdout => &self.stdout,
            Stream::Stderr => &self.stderr,
        }
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        // However the owner leaves: never a running orphan, never a zombie.
        let _ = self.kill();
    }
}

/// How a group of processes ended ([`wait_all`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum GroupEnd {
    /// Every one exited with status 0.
    Succeeded,
    /// These (indices into the slice) exited unsuccessfully, found in the same look;
    /// the others may still run.
    Failed(Vec<usize>),
    /// The deadline passed with some still running (they are left running: the caller
    /// drops or kills them).
    TimedOut,
}

/// Waits until every process of `procs` has exited, one has failed, or `deadline` has
/// passed — the watchdog of a loop of processes that must all end well.
pub fn wait_all(procs: &mut [Process], deadline: Instant) -> Result<GroupEnd, HarnessError> {
    loop {
        let mut running = false;
        let mut failed = Vec::new();
        for (i, p) in procs.iter_mut().enumerate() {
            match p.exited()? {
                None => running = true,
                Some(s) if !s.success() => failed.push(i),
                Some(_) => {}
            }
        }
        if !failed.is_empty() {
            return Ok(GroupEnd::Failed(failed));
        }
        if !running {
            return Ok(GroupEnd::Succeeded);
        }
        if Instant::now() >= deadline {
            return Ok(GroupEnd::TimedOut);
        }
        std::thread::sleep(POLL);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::process::ExitStatusExt as _;

    fn sh(script: &str) -> Command {
        let mut c = Command::new("sh");
        c.args(["-c", script]);
        c
    }

    /// Whether `pid` still names a process (a zombie counts).
    fn alive(pid: u32) -> bool {
        std::path::Path::new(&format!("/proc/{pid}")).exists()
    }

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("teleop-harness-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d.join(name)
    }

    #[test]
    fn a_child_that_exits_gives_its_status_and_its_log() {
        let log = scratch("exits.log");
        let mut p =
            Process::logged("exits", sh("echo one >&2; echo two >&2; exit 3"), &log).unwrap();
        let status = p.wait_for(Duration::from_secs(10)).unwrap();
        assert_eq!(status.code(), Some(3));
        assert_eq!(p.log_text(), "one\ntwo\n");
        assert_eq!(p.log_tail(1), "two");
        assert_eq!(p.log_path(), Some(log.as_path()));
        assert!(!p.is_running());
    }

    #[test]
    fn a_child_over_its_deadline_is_killed_reaped_and_quoted() {
        let mut p = Process::spawn(
            "sleeper",
            sh("echo about to sleep >&2; exec sleep 30"),
            Output::Null,
            Output::Lines,
        )
        .unwrap();
        let pid = p.pid();
        p.wait_for_line(Stream::Stderr, "about to", Duration::from_secs(10))
            .unwrap();
        let began = Instant::now();
        let e = p.wait_for(Duration::from_millis(200)).unwrap_err();
        assert!(began.elapsed() < Duration::from_secs(5));
        let msg = e.to_string();
        assert!(
            msg.starts_with("watchdog: sleeper did not exit within 200ms"),
            "{msg}"
        );
        assert!(msg.ends_with("about to sleep"), "{msg}");
        // Reaped: no zombie left, and the pid is never signalled again.
        assert!(!alive(pid));
        assert!(matches!(
            p.signal(libc::SIGTERM),
            Err(HarnessError::Reaped { .. })
        ));
    }

    #[test]
    fn terminate_sends_sigterm_first_and_sigkill_after_the_grace() {
        // Ends on SIGTERM.
        let mut polite =
            Process::spawn("polite", sh("exec sleep 30"), Output::Null, Output::Null).unwrap();
        let s = polite.terminate(Duration::from_secs(10)).unwrap();
        assert_eq!(s.signal(), Some(libc::SIGTERM));
        // Ignores SIGTERM: killed after the grace.
        let mut stubborn = Process::spawn(
            "stubborn",
            sh("trap '' TERM; echo trapped; while :; do sleep 0.05; done"),
            Output::Lines,
            Output::Null,
        )
        .unwrap();
        stubborn
            .wait_for_line(Stream::Stdout, "trapped", Duration::from_secs(10))
            .unwrap();
        let began = Instant::now();
        let s = stubborn.terminate(Duration::from_millis(300)).unwrap();
        assert_eq!(s.signal(), Some(libc::SIGKILL));
        assert!(began.elapsed() >= Duration::from_millis(300));
    }

    #[test]
    fn a_dropped_guard_kills_and_reaps_its_child() {
        let p = Process::spawn("dropped", sh("exec sleep 30"), Output::Null, Output::Null).unwrap();
        let pid = p.pid();
        assert!(alive(pid));
        drop(p);
        assert!(!alive(pid), "no process, not even a zombie, after the drop");
    }

    #[test]
    fn kept_lines_carry_arrival_times_and_every_last_line() {
        let mut p = Process::spawn(
            "talker",
            sh("echo first; sleep 0.3; echo second; printf 'no newline'"),
            Output::Lines,
            Output::Null,
        )
        .unwrap();
        let since = Instant::now() + Duration::from_millis(100);
        let (t, line) = p
            .wait_for_line_after(Stream::Stdout, "", since, Duration::from_secs(10))
            .unwrap();
        assert_eq!(line, "second", "the line before `since` is skipped");
        assert!(t >= since);
        assert!(p.wait_for(Duration::from_secs(10)).unwrap().success());
        // After the exit every line has arrived, the unterminated last one too.
        let lines: Vec<String> = p.lines(Stream::Stdout).into_iter().map(|l| l.1).collect();
        assert_eq!(lines, ["first", "second", "no newline"]);
        assert!(matches!(
            p.wait_for_line_after(Stream::Stderr, "x", since, Duration::ZERO),
            Err(HarnessError::NotCaptured { .. })
        ));
    }

    #[test]
    fn a_line_that_never_comes_is_a_watchdog_error_with_the_tail() {
        let p = Process::spawn(
            "mute",
            sh("echo hello; exec sleep 30"),
            Output::Lines,
            Output::Null,
        )
        .unwrap();
        let e = p
            .wait_for_line(Stream::Stdout, "goodbye", Duration::from_millis(200))
            .unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("mute did not say \"goodbye\" within 200ms"),
            "{msg}"
        );
        assert!(msg.ends_with("hello"), "{msg}");
    }

    #[test]
    fn a_missing_program_or_log_folder_is_an_error_naming_it() {
        let e = Process::logged(
            "ghost",
            Command::new("/nonexistent/ghost"),
            scratch("g.log"),
        )
        .err()
        .unwrap();
        assert!(e.to_string().starts_with("cannot start ghost: "), "{e}");
        let e = Process::logged("x", sh("true"), "/nonexistent/dir/x.log")
            .err()
            .unwrap();
        assert!(
            e.to_string()
                .starts_with("cannot create /nonexistent/dir/x.log"),
            "{e}"
        );
    }

    #[test]
    fn a_group_ends_at_the_first_failure_or_when_all_succeeded() {
        let quick = |s: &str| Process::spawn(s, sh(s), Output::Null, Output::Null).unwrap();
        let mut all_good = [quick("exit 0"), quick("sleep 0.1")];
        let end = wait_all(&mut all_good, Instant::now() + Duration::from_secs(10)).unwrap();
        assert_eq!(end, GroupEnd::Succeeded);

        let mut one_bad = [quick("exec sleep 30"), quick("sleep 0.1; exit 4")];
        let end = wait_all(&mut one_bad, Instant::now() + Duration::from_secs(10)).unwrap();
        assert_eq!(end, GroupEnd::Failed(vec![1]));
        assert!(one_bad[0].is_running(), "the others are left to the caller");

        let mut slow = [quick("exec sleep 30")];
        let end = wait_all(&mut slow, Instant::now() + Duration::from_millis(100)).unwrap();
        assert_eq!(end, GroupEnd::TimedOut);
    }

    #[test]
    fn signals_reach_the_child_by_pid() {
        let mut p = Process::spawn(
            "usr1",
            sh("trap 'echo got usr1; exit 7' USR1; echo armed; while :; do sleep 0.05; done"),
            Output::Lines,
            Output::Null,
        )
        .unwrap();
        p.wait_for_line(Stream::Stdout, "armed", Duration::from_secs(10))
            .unwrap();
        p.signal(libc::SIGUSR1).unwrap();
        let s = p.wait_for(Duration::from_secs(10)).unwrap();
        assert_eq!(s.code(), Some(7));
        assert!(p.text(Stream::Stdout).contains("got usr1"));
    }
}
