//! The workspace's binaries, found next to the running executable.
//!
//! Cargo puts every binary of a workspace in one folder, `target/<profile>/`; a test or
//! bench binary lives one level deeper, in `target/<profile>/deps/`. So the loop's
//! processes are the running executable's siblings, whoever runs them.

use crate::HarnessError;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// `name` with the platform's executable suffix.
pub fn exe_name(name: &str) -> String {
    format!("{name}{}", std::env::consts::EXE_SUFFIX)
}

/// The folder of the workspace's binaries as seen from `exe`: its folder, or that folder's
/// parent when `exe` is a test or bench binary in `deps/`.
pub fn bin_dir_of(exe: &Path) -> Option<PathBuf> {
    let dir = exe.parent()?;
    Some(if dir.file_name().is_some_and(|n| n == "deps") {
        dir.parent()?.to_path_buf()
    } else {
        dir.to_path_buf()
    })
}

/// The folder of the workspace's binaries, from the running executable ([`bin_dir_of`]).
pub fn bin_dir() -> Result<PathBuf, HarnessError> {
    let me = std::env::current_exe().map_err(HarnessError::OwnExecutable)?;
    bin_dir_of(&me).ok_or_else(|| HarnessError::Missing { path: me.clone() })
}

/// The sibling binary `name` in `dir` ([`bin_dir`] for the running executable's), which
/// must exist.
pub fn sibling(dir: &Path, name: &str) -> Result<PathBuf, HarnessError> {
    let path = dir.join(exe_name(name));
    if path.exists() {
        Ok(path)
    } else {
        Err(HarnessError::Missing { path })
    }
}

/// Builds `packages` with cargo (`$CARGO`, else `cargo` on the PATH) in the profile of
/// `dir` (`--release` when it is a `release` folder), so that their binaries land in `dir`;
/// cargo's report goes to stderr (`quiet`: only its errors). Blocks until cargo is done.
///
/// Not from inside `cargo test` (cargo holds the build folder's lock while tests run): a
/// test calls this only for binaries that are missing, which a workspace build never leaves.
pub fn cargo_build(dir: &Path, packages: &[&str], quiet: bool) -> Result<(), HarnessError> {
    let list = packages.join(" ");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.arg("build");
    if quiet {
        cmd.arg("-q");
    }
    for p in packages {
        cmd.args(["-p", p]);
    }
    if dir.file_name().is_some_and(|n| n == "release") {
        cmd.arg("--release");
    }
    let status = cmd
        .stdout(Stdio::null())
        .status()
        .map_err(|e| HarnessError::Build {
            packages: list.clone(),
            why: format!("cannot run cargo: {e}"),
        })?;
    if status.success() {
        Ok(())
    } else {
        Err(HarnessError::Build {
            packages: list,
            why: format!("cargo {status} (see its output)"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_test_binary_in_deps_finds_the_binaries_one_folder_up() {
        assert_eq!(
            bin_dir_of(Path::new("/t/target/release/deps/faults-0123abcd")),
            Some(PathBuf::from("/t/target/release"))
        );
        assert_eq!(
            bin_dir_of(Path::new("/t/target/release/controller")),
            Some(PathBuf::from("/t/target/release"))
        );
        // This very test binary runs from deps/.
        let here = bin_dir().unwrap();
        assert!(!here.ends_with("deps"), "{}", here.display());
        assert!(here.is_dir());
    }

    #[test]
    fn a_missing_sibling_names_where_it_was_looked_for() {
        let e = sibling(Path::new("/nonexistent"), "plant-sim").unwrap_err();
        assert_eq!(e.to_string(), "/nonexistent/plant-sim not found");
        // `sh` is a sibling of itself in /bin.
        assert_eq!(
            sibling(Path::new("/bin"), "sh").unwrap(),
            PathBuf::from("/bin/sh")
        );
    }
}
