//! The loop's own iceoryx2 domain: the root folder and shared-memory prefix of this user
//! alone, the configuration set in code, node creation and the clean-up of dead nodes.

use super::{ice, ChannelError};
use iceoryx2::prelude::*;

/// An iceoryx2 node of the loop (inter-process, no signal handling).
pub type LoopNode = Node<ipc::Service>;

/// Environment variable that overrides the loop's iceoryx2 root folder (see
/// [`loop_config`]); it must name a folder of this user's with mode 0700 (created if
/// missing).
pub const ROOT_ENV: &str = "TELEOP_ICEORYX2_ROOT";

/// Where the loop's iceoryx2 files live and what its shared memory is called: this user's
/// alone (see [`loop_config`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LocalDomain {
    /// iceoryx2's root path (node and service folders, event sockets): a folder of this
    /// user's, mode 0700, with a trailing `/`.
    pub root: String,
    /// The prefix of every shared-memory object (`/dev/shm/<prefix>…`), `teleop_u<uid>_`.
    pub prefix: String,
}

/// Why the loop's iceoryx2 domain cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DomainError {
    /// The root folder is not this user's alone (another user could delete the loop's
    /// files there): owner, mode or type wrong.
    #[error(
        "iceoryx2 root folder {path}: {why} (it must be a folder of uid {uid} with mode \
         0700; remove it, or set {ROOT_ENV} to another folder)"
    )]
    Root {
        /// The folder.
        path: String,
        /// What is wrong with it.
        why: String,
        /// This process's user.
        uid: u32,
    },
    /// A shared-memory object with the loop's prefix belongs to another user (pre-created
    /// to catch the loop's processes).
    #[error(
        "shared memory {path} belongs to uid {owner}, not to this user (uid {uid}); \
         another user created it under the loop's prefix — remove it (as root) before \
         starting the loop"
    )]
    ForeignSharedMemory {
        /// The object under /dev/shm.
        path: String,
        /// Its owner.
        owner: u32,
        /// This process's user.
        uid: u32,
    },
}

fn euid() -> u32 {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() }
}

/// The folder `path` exists (created 0700 if missing), is a real folder (not a link), is
/// owned by this user and has no group or other permissions.
fn ensure_private_folder(path: &str) -> Result<(), DomainError> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
    let uid = euid();
    let refuse = |why: String| DomainError::Root {
        path: path.to_string(),
        why,
        uid,
    };
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            std::fs::DirBuilder::new()
                .mode(0o700)
                .create(path)
                .map_err(|e| refuse(format!("cannot create it: {e}")))?;
        }
        Err(e) => return Err(refuse(format!("cannot read it: {e}"))),
        Ok(_) => {}
    }
    let meta =
        std::fs::symlink_metadata(path).map_err(|e| refuse(format!("cannot read it: {e}")))?;
    if !meta.file_type().is_dir() {
        return Err(refuse("not a folder (a link or a file)".into()));
    }
    if meta.uid() != uid {
        return Err(refuse(format!("owned by uid {}", meta.uid())));
    }
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        // Ours: make it private (a umask may have widened nothing here, but an older
        // version of the loop or a user may have).
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o700))
            .map_err(|e| refuse(format!("mode {mode:o}, and cannot chmod it: {e}")))?;
    }
    Ok(())
}

/// The loop's local domain: `$TELEOP_ICEORYX2_ROOT`, else `$XDG_RUNTIME_DIR/teleop-iceoryx2`
/// (when that runtime folder is this user's), else `/tmp/teleop-iceoryx2-<uid>`; the
/// shared-memory prefix `teleop_u<uid>_`. Pure: nothing is created.
pub fn local_domain() -> LocalDomain {
    let uid = euid();
    let runtime = std::env::var("XDG_RUNTIME_DIR").ok().filter(|d| {
        use std::os::unix::fs::MetadataExt;
        d.starts_with('/')
            && std::fs::symlink_metadata(d).is_ok_and(|m| m.is_dir() && m.uid() == uid)
    });
    let root = match (
        std::env::var(ROOT_ENV).ok().filter(|r| !r.is_empty()),
        runtime,
    ) {
        (Some(root), _) => root,
        (None, Some(run)) => format!("{}/teleop-iceoryx2", run.trim_end_matches('/')),
        (None, None) => format!("/tmp/teleop-iceoryx2-{uid}"),
    };
    LocalDomain {
        root: format!("{}/", root.trim_end_matches('/')),
        prefix: format!("teleop_u{uid}_"),
    }
}

/// The iceoryx2 configuration every process of the loop uses — set in code, no file to
/// install: iceoryx2's defaults with the root path and the shared-memory prefix of
/// [`local_domain`]. The root folder is created 0700 (and refused when it is another
/// user's, a link, or cannot be made private). Why: with iceoryx2's defaults the root
/// `/tmp/iceoryx2` and the global segment `/dev/shm/iox2_…global_mgmt` are shared by every
/// user on the machine, the segment 0666 — another local user who truncated it made every
/// new node hang, and one who pre-created the root folder could delete the loop's service
/// files. A driver in another language must use the same two settings
/// (docs/DRIVER.md, "The iceoryx2 domain").
pub fn loop_config() -> Result<&'static Config, DomainError> {
    static CONFIG: std::sync::OnceLock<Result<Config, DomainError>> = std::sync::OnceLock::new();
    CONFIG
        .get_or_init(build_loop_config)
        .as_ref()
        .map_err(Clone::clone)
}

fn build_loop_config() -> Result<Config, DomainError> {
    let domain = local_domain();
    let bad = |why: String| DomainError::Root {
        path: domain.root.clone(),
        why,
        uid: euid(),
    };
    ensure_private_folder(domain.root.trim_end_matches('/'))?;
    let mut config = Config::default();
    config.global.set_root_path(
        &iceoryx2::prelude::Path::new(domain.root.as_bytes())
            .map_err(|e| bad(format!("not a valid iceoryx2 path: {e:?}")))?,
    );
    config.global.prefix = FileName::new(domain.prefix.as_bytes())
        .map_err(|e| bad(format!("prefix {}: {e:?}", domain.prefix)))?;
    Ok(config)
}

/// Makes every shared-memory object of the loop's prefix private and checks that none
/// belongs to another user: iceoryx2 creates its global management segment 0666 (for
/// every user of a shared domain); in this user's own domain nobody else needs it.
fn secure_shared_memory(domain: &LocalDomain) -> Result<(), DomainError> {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let uid = euid();
    let Ok(entries) = std::fs::read_dir("/dev/shm") else {
        return Ok(());
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        if !name.to_string_lossy().starts_with(&domain.prefix) {
            continue;
        }
        let Ok(meta) = entry.path().symlink_metadata() else {
            continue; // removed meanwhile
        };
        if meta.uid() != uid {
            return Err(DomainError::ForeignSharedMemory {
                path: entry.path().display().to_string(),
                owner: meta.uid(),
                uid,
            });
        }
        if meta.permissions().mode() & 0o077 != 0 {
            let _ = std::fs::set_permissions(entry.path(), std::fs::Permissions::from_mode(0o600));
        }
    }
    Ok(())
}

/// Creates a node named `name` (e.g. `plant`) in the loop's own iceoryx2 domain
/// ([`loop_config`]), after removing what dead nodes left behind; then makes the domain's
/// shared memory private (refusing objects of another user).
pub fn node(name: &str) -> Result<LoopNode, ChannelError> {
    let domain_error = |e: DomainError| ChannelError::Iceoryx {
        what: format!("node {name}"),
        detail: e.to_string(),
    };
    let config = loop_config().map_err(domain_error)?;
    // Before the node opens anything: a segment pre-created by another user is refused.
    secure_shared_memory(&local_domain()).map_err(domain_error)?;
    cleanup_dead_nodes();
    let node_name = NodeName::new(name).map_err(ice(format!("node name {name}")))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(ice(format!("node {name}")))?;
    secure_shared_memory(&local_domain()).map_err(domain_error)?;
    Ok(node)
}

/// Removes the stale resources of every dead node on the machine; returns how many nodes
/// were cleaned up.
pub fn cleanup_dead_nodes() -> usize {
    // iceoryx2 warns that no config file exists (its defaults are what the loop wants).
    iceoryx2::prelude::set_log_level(LogLevel::Error);
    let mut cleaned = 0;
    let Ok(config) = loop_config() else {
        return 0;
    };
    let _ = Node::<ipc::Service>::list(config, |state| {
        if let NodeState::<ipc::Service>::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_loop_runs_in_a_domain_of_its_user_alone() {
        use std::os::unix::fs::{MetadataExt, PermissionsExt};
        let _node = node("unit-domain").unwrap();
        let domain = local_domain();
        // SAFETY: geteuid has no preconditions.
        let uid = unsafe { libc::geteuid() };
        assert!(domain.prefix.contains(&format!("u{uid}_")), "{domain:?}");
        let root = std::fs::symlink_metadata(domain.root.trim_end_matches('/')).unwrap();
        assert!(root.is_dir());
        assert_eq!(root.uid(), uid);
        assert_eq!(root.permissions().mode() & 0o777, 0o700, "{domain:?}");
        let mut ours = 0;
        for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
            if e.file_name().to_string_lossy().starts_with(&domain.prefix) {
                let m = e.metadata().unwrap();
                assert_eq!(m.uid(), uid, "{:?}", e.path());
                assert_eq!(
                    m.permissions().mode() & 0o077,
                    0,
                    "{:?} is not private",
                    e.path()
                );
                ours += 1;
            }
        }
        assert!(ours >= 1, "the global segment lives under the prefix");
    }

    #[test]
    fn a_root_folder_that_is_not_private_and_ours_is_refused_or_repaired() {
        use std::os::unix::fs::PermissionsExt;
        let base = std::env::temp_dir().join(format!("domain-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        std::fs::create_dir_all(&base).unwrap();
        // Missing: created 0700.
        let fresh = base.join("fresh");
        ensure_private_folder(fresh.to_str().unwrap()).unwrap();
        let mode = std::fs::metadata(&fresh).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o700);
        // Ours but open to others: made private.
        let open = base.join("open");
        std::fs::create_dir(&open).unwrap();
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o777)).unwrap();
        ensure_private_folder(open.to_str().unwrap()).unwrap();
        let mode = std::fs::metadata(&open).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o700);
        // A link (someone else's folder behind it): refused, with the reason.
        let link = base.join("link");
        std::os::unix::fs::symlink(&open, &link).unwrap();
        let err = ensure_private_folder(link.to_str().unwrap()).unwrap_err();
        assert!(err.to_string().contains("not a folder"), "{err}");
        assert!(err.to_string().contains(ROOT_ENV), "{err}");
        let _ = std::fs::remove_dir_all(&base);
    }
}
