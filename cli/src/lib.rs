//! `teleop-cli`: what every command of the workspace does with its options before any
//! work starts.
//!
//! A command checks every option up front — finite, in range, a tick rate the simulated
//! sensor can serve, counts of at least one, output folders writable, input files
//! readable — so that a bad option costs one line and leaves nothing behind (no training
//! run, no log, no half-written folder). The checks return an [`OptionError`] that names
//! the option, the value and the rule:
//!
//! ```
//! use teleop_cli::{seconds, sim_tick_rate};
//! let e = sim_tick_rate("--rate", 999.0).unwrap_err();
//! assert!(e.to_string().starts_with("--rate 999: must divide the JR3's 8000 Hz"));
//! assert!(e.to_string().contains("1000, 800, 500"));
//! assert!(sim_tick_rate("--rate", 2000.0).is_ok());
//! assert!(seconds("--timeout", f64::NAN).is_err()); // Duration::from_secs_f64 would panic
//! assert!(seconds("--duration", 1e20).is_err());
//! ```
//!
//! [`parse`] parses a clap command with negative numbers accepted as values everywhere
//! (`--duration -1` then reaches the check and gets its real message, instead of clap's
//! "unexpected argument '-1'"); [`finish`] prints a failure as one line,
//! `<command>: error: <message>`, without the chained prefixes of a child's own error;
//! [`Verbosity`] is the `-q` / `-v` pair for progress on stderr (results go to stdout).

pub mod operator;

use std::fmt::Display;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

/// An option that cannot work: which, the value given, and the rule it breaks.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{option} {value}: {rule}")]
pub struct OptionError {
    /// The option, e.g. `--rate`.
    pub option: String,
    /// The value given, as the user wrote it (or as parsed).
    pub value: String,
    /// What a valid value is.
    pub rule: String,
}

impl OptionError {
    /// An error of `option` with `value`, breaking `rule`.
    pub fn new(option: &str, value: impl Display, rule: impl Into<String>) -> OptionError {
        OptionError {
            option: option.into(),
            value: value.to_string(),
            rule: rule.into(),
        }
    }
}

/// A finite number (no NaN, no ±∞).
pub fn finite(option: &str, v: f64) -> Result<f64, OptionError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(OptionError::new(option, v, "must be a finite number"))
    }
}

/// A finite number > 0.
pub fn positive(option: &str, v: f64) -> Result<f64, OptionError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(OptionError::new(option, v, "must be a finite number > 0"))
    }
}

/// A finite number ≥ 0.
pub fn non_negative(option: &str, v: f64) -> Result<f64, OptionError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(OptionError::new(option, v, "must be a finite number ≥ 0"))
    }
}

/// A finite number within `lo` … `hi` (both included).
pub fn within(option: &str, v: f64, lo: f64, hi: f64) -> Result<f64, OptionError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(OptionError::new(
            option,
            v,
            format!("must be within {lo} … {hi}"),
        ))
    }
}

/// A count of at least one (runs, samples, trials, blocks: zero would do no work and
/// report as if it had).
pub fn count(option: &str, n: usize) -> Result<usize, OptionError> {
    if n >= 1 {
        Ok(n)
    } else {
        Err(OptionError::new(option, n, "must be at least 1"))
    }
}

/// The longest duration or timeout any command accepts, s (about 11.6 days; far above
/// any run, far below what `Duration` or a tick counter could not hold).
pub const MAX_SECONDS: f64 = 1e6;

/// A duration in seconds: finite, > 0, at most [`MAX_SECONDS`].
pub fn seconds(option: &str, v: f64) -> Result<Duration, OptionError> {
    if v.is_finite() && v > 0.0 && v <= MAX_SECONDS {
        Ok(Duration::from_secs_f64(v))
    } else {
        Err(OptionError::new(
            option,
            v,
            format!("must be a number of seconds in (0, {MAX_SECONDS:e}]"),
        ))
    }
}

/// The simulated JR3's sample rate, Hz: the plant's step holds a whole number of samples.
pub const SENSOR_RATE_HZ: f64 = 8000.0;
/// The lowest tick rate the loop is built and tested for, Hz.
pub const MIN_RATE_HZ: f64 = 100.0;

/// The whole-Hz tick rates the simulated plant can run at: 8000 Hz divided by a whole
/// number, from 8000 down to [`MIN_RATE_HZ`] (8000, 4000, 2000, 1600, 1000, …, 100).
pub fn sim_rates() -> Vec<u32> {
    let max = SENSOR_RATE_HZ as u32;
    (1..=max / MIN_RATE_HZ as u32)
        .filter(|n| max % n == 0)
        .map(|n| max / n)
        .collect()
}

/// A tick rate of the simulated plant: within 100 … 8000 Hz and 8000 Hz divided by a
/// whole number (each step holds a whole number of sensor samples; the plant refuses
/// anything else, so a launcher checks it before it starts anything). The error lists
/// the whole-Hz rates that work.
pub fn sim_tick_rate(option: &str, hz: f64) -> Result<f64, OptionError> {
    let samples = SENSOR_RATE_HZ / hz;
    if hz.is_finite()
        && (MIN_RATE_HZ..=SENSOR_RATE_HZ).contains(&hz)
        && (samples - samples.round()).abs() < 1e-6
    {
        Ok(hz)
    } else {
        let list: Vec<String> = sim_rates().iter().map(|r| r.to_string()).collect();
        Err(OptionError::new(
            option,
            hz,
            format!(
                "must divide the JR3's {SENSOR_RATE_HZ} Hz by a whole number, within \
                 {MIN_RATE_HZ} … {SENSOR_RATE_HZ} Hz: {} Hz",
                list.join(", ")
            ),
        ))
    }
}

/// The folder `path` can be written: it is a folder, or does not exist yet and its
/// nearest existing ancestor is a folder this process can create files in. Checked by
/// creating (and removing) a probe file, so that read-only mounts, `/proc` and missing
/// permissions are all caught before a run whose records would be lost. Creates nothing
/// that stays.
pub fn out_dir(option: &str, path: &Path) -> Result<(), OptionError> {
    let shown = path.display().to_string();
    let mut existing: &Path = path;
    loop {
        if existing.as_os_str().is_empty() {
            existing = Path::new(".");
        }
        match std::fs::metadata(existing) {
            Ok(m) if m.is_dir() => break,
            Ok(_) => {
                return Err(OptionError::new(
                    option,
                    &shown,
                    format!("{} is a file, not a folder", existing.display()),
                ))
            }
            Err(_) => match existing.parent() {
                Some(p) => existing = p,
                None => return Err(OptionError::new(option, &shown, "has no existing ancestor")),
            },
        }
    }
    probe(existing).map_err(|e| {
        OptionError::new(
            option,
            &shown,
            format!("cannot write in {}: {e}", existing.display()),
        )
    })
}

/// The file `path` can be written (`-` is stdout and always can): not a folder, in a
/// writable folder (created if missing, see [`out_dir`]).
pub fn out_file(option: &str, path: &Path) -> Result<(), OptionError> {
    if path.as_os_str() == "-" {
        return Ok(());
    }
    if path.is_dir() {
        return Err(OptionError::new(
            option,
            path.display(),
            "is a folder, not a file",
        ));
    }
    let parent = path.parent().unwrap_or(Path::new("."));
    out_dir(option, parent).map_err(|e| OptionError {
        value: path.display().to_string(),
        ..e
    })
}

/// The file `path` exists and can be read.
pub fn in_file(option: &str, path: &Path) -> Result<(), OptionError> {
    if path.is_dir() {
        return Err(OptionError::new(
            option,
            path.display(),
            "is a folder, not a file",
        ));
    }
    std::fs::File::open(path)
        .map(|_| ())
        .map_err(|e| OptionError::new(option, path.display(), format!("cannot read: {e}")))
}

/// A Zenoh key prefix that is also a ROS 2 namespace through the Zenoh–ROS 2 DDS bridge
/// (whose topic is `/` + the key): `/`-separated names of `A–Z a–z 0–9 _`, none empty,
/// none starting with a digit. A run prefix such as `demo-1234-5678` has `-`, which ROS 2
/// names forbid.
///
/// ```
/// use teleop_cli::ros_namespace;
/// assert!(ros_namespace("--namespace", "teleop/cell_1").is_ok());
/// let e = ros_namespace("--namespace", "teleop/demo-12").unwrap_err();
/// assert!(e.to_string().starts_with("--namespace teleop/demo-12: not a ROS 2 namespace"));
/// ```
pub fn ros_namespace<'a>(option: &str, ns: &'a str) -> Result<&'a str, OptionError> {
    let ok = !ns.is_empty()
        && ns.split('/').all(|t| {
            !t.is_empty()
                && !t.starts_with(|c: char| c.is_ascii_digit())
                && t.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        });
    if ok {
        Ok(ns)
    } else {
        Err(OptionError::new(
            option,
            ns,
            "not a ROS 2 namespace: names of A-Z a-z 0-9 _ separated by single /, none \
             starting with a digit, no leading or trailing / (e.g. teleop/cell1)",
        ))
    }
}

fn probe(dir: &Path) -> std::io::Result<()> {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let file: PathBuf = dir.join(format!(".teleop-probe-{}-{nanos}", std::process::id()));
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&file)?;
    std::fs::remove_file(&file)
}

/// How much progress a command prints on stderr (`-q` / `-v`); results go to stdout
/// whatever the level, errors to stderr always.
#[derive(clap::Args, Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Verbosity {
    /// Quiet: no progress on stderr, only errors (results still on stdout).
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    pub quiet: bool,
    /// Verbose: every step of a long job on stderr.
    #[arg(short, long, global = true)]
    pub verbose: bool,
}

/// [`Verbosity`] as a level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// Errors only.
    Quiet,
    /// A line per stage of the work.
    Normal,
    /// Every step.
    Verbose,
}

impl Verbosity {
    /// The level the flags ask for.
    pub fn level(&self) -> Level {
        match (self.quiet, self.verbose) {
            (true, _) => Level::Quiet,
            (false, true) => Level::Verbose,
            (false, false) => Level::Normal,
        }
    }
}

/// Parses the command line as `T`, with negative numbers accepted as option values in
/// every subcommand (`--duration -1` reaches the option's check). Exits like clap on a
/// parse error (status 2, clap's message) and on `--help` / `--version`.
pub fn parse<T: clap::Parser>() -> T {
    parse_from(std::env::args_os())
}

/// Lets a command whose results are piped into a reader that stops early
/// (`recognizer eval --json | head`) end quietly, as Unix tools do, instead of panicking in
/// `println!` ("failed printing to stdout: Broken pipe").
///
/// Rust's runtime ignores SIGPIPE so that a write to a closed socket returns `EPIPE`; this
/// restores the default action (the process ends on SIGPIPE). Safe for the loop's commands:
/// iceoryx2 signals over datagram sockets (no SIGPIPE) and sends on its socket pairs with
/// `MSG_NOSIGNAL`. A process that serves TCP (`teleop-view`, `teleop-bridge`) must not call
/// it: a client that disconnects would end the process.
pub fn end_quietly_on_closed_stdout() {
    // SAFETY: signal(2) with SIG_DFL installs no handler; called at the start of `main`,
    // before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// [`parse`] of an explicit argument list (its first item is the program name).
pub fn parse_from<T, I, A>(args: I) -> T
where
    T: clap::Parser,
    I: IntoIterator<Item = A>,
    A: Into<std::ffi::OsString> + Clone,
{
    let mut command = allow_negative_numbers(T::command());
    let matches = command.clone().get_matches_from(args);
    T::from_arg_matches(&matches).unwrap_or_else(|e| e.format(&mut command).exit())
}

fn allow_negative_numbers(command: clap::Command) -> clap::Command {
    command
        .allow_negative_numbers(true)
        .mut_subcommands(allow_negative_numbers)
}

/// The exit of a command: on an error, one line `<bin>: error: <message>` on stderr and
/// status 1. A message that already carries the prefix (a child's error passed on) is not
/// prefixed twice; a message of several lines is joined into one.
pub fn finish<E: Display>(bin: &str, result: Result<(), E>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{bin}: error: {}", one_line(bin, &e.to_string()));
            ExitCode::FAILURE
        }
    }
}

/// `message` without leading `<bin>:` / `error:` prefixes (however often repeated) and
/// on one line.
pub fn one_line(bin: &str, message: &str) -> String {
    let mut m = message.trim();
    loop {
        let before = m;
        for prefix in [format!("{bin}:"), "error:".to_string()] {
            if let Some(rest) = m.strip_prefix(prefix.as_str()) {
                m = rest.trim_start();
            }
        }
        if m == before {
            break;
        }
    }
    m.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_listed_rate_is_accepted_and_its_neighbours_are_not() {
        let rates = sim_rates();
        assert_eq!(
            rates,
            [8000, 4000, 2000, 1600, 1000, 800, 500, 400, 320, 250, 200, 160, 125, 100]
        );
        for r in rates {
            assert!(sim_tick_rate("--rate", r as f64).is_ok(), "{r}");
            assert!(sim_tick_rate("--rate", r as f64 + 1.0).is_err(), "{r}+1");
        }
        assert!(sim_tick_rate("--rate", 8000.0 / 3.0).is_ok(), "8000/3");
        for bad in [f64::NAN, f64::INFINITY, -1000.0, 0.0, 99.0, 16000.0] {
            let e = sim_tick_rate("--rate", bad).unwrap_err();
            assert_eq!(e.option, "--rate");
            assert!(e.rule.contains("1600, 1000"), "{e}");
        }
    }

    #[test]
    fn seconds_refuse_what_duration_cannot_hold() {
        for bad in [f64::NAN, f64::INFINITY, -1.0, 0.0, 1e20, MAX_SECONDS * 1.01] {
            assert!(seconds("--timeout", bad).is_err(), "{bad}");
        }
        assert_eq!(seconds("--t", 1.5).unwrap(), Duration::from_millis(1500));
        assert_eq!(count("--runs", 0).unwrap_err().rule, "must be at least 1");
        assert!(within("--x", 0.5, 0.0, 1.0).is_ok());
        assert!(within("--x", f64::NAN, 0.0, 1.0).is_err());
        assert!(positive("--x", 0.0).is_err());
        assert!(non_negative("--x", 0.0).is_ok());
        assert!(finite("--x", f64::NEG_INFINITY).is_err());
    }

    #[test]
    fn unwritable_output_folders_are_refused_and_nothing_is_left() {
        let base = std::env::temp_dir().join(format!("teleop-cli-test-{}", std::process::id()));
        std::fs::create_dir_all(&base).unwrap();
        let fresh = base.join("a/b/c");
        assert!(out_dir("--out", &fresh).is_ok());
        assert!(!base.join("a").exists(), "the check created nothing");
        assert_eq!(
            std::fs::read_dir(&base).unwrap().count(),
            0,
            "no probe left"
        );
        let file = base.join("f");
        std::fs::write(&file, "x").unwrap();
        let e = out_dir("--out", &file.join("sub")).unwrap_err();
        assert!(e.rule.contains("is a file"), "{e}");
        assert!(out_file("--out", &base).is_err(), "a folder is not a file");
        assert!(out_file("--out", Path::new("-")).is_ok());
        if Path::new("/proc/self").exists() {
            let e = out_dir("--out", Path::new("/proc/x/y")).unwrap_err();
            assert!(e.rule.contains("cannot write in /proc"), "{e}");
        }
        assert!(in_file("--model", &base.join("missing")).is_err());
        assert!(in_file("--model", &file).is_ok());
        std::fs::remove_dir_all(&base).unwrap();
    }

    #[test]
    fn a_chained_error_is_said_once_on_one_line() {
        assert_eq!(
            one_line(
                "controller",
                "controller: error: controller: error: --rate 999: bad\n  more"
            ),
            "--rate 999: bad; more"
        );
        assert_eq!(one_line("plant-sim", "no prefix here"), "no prefix here");
    }

    #[derive(clap::Parser, Debug)]
    struct Demo {
        #[command(subcommand)]
        sub: Sub,
    }
    #[derive(clap::Subcommand, Debug)]
    enum Sub {
        Run {
            #[arg(long)]
            duration: f64,
            #[command(flatten)]
            verbosity: Verbosity,
        },
    }

    #[test]
    fn negative_numbers_parse_in_subcommands() {
        let d: Demo = parse_from(["demo", "run", "--duration", "-1", "-q"]);
        let Sub::Run {
            duration,
            verbosity,
        } = d.sub;
        assert_eq!(duration, -1.0);
        assert_eq!(verbosity.level(), Level::Quiet);
    }
}
