//! The API socket's place on disk: its folder created (0700) or checked, a stale socket of
//! the user removed, and nothing else ever removed.
//!
//! Rules ([`bind`]):
//! - A missing folder is created with mode 0700.
//! - The default socket folder (`$XDG_RUNTIME_DIR/mochi`, or `<tmp>/mochi-<user>` when
//!   `XDG_RUNTIME_DIR` is unset), and any folder [`bind`] has just created, must be a real
//!   directory (not a symbolic link) owned by the user with no access for group or others
//!   (0700), or the station refuses to start. It is never repaired silently: whoever made
//!   it may already have put something in it.
//! - Any other folder is used as it is, unless group or others may write into it without
//!   the sticky bit (they could swap the socket): refused.
//! - Something at the socket path is removed only when it is a socket owned by the user on
//!   which no station answers (left by a station that died). A running station, a regular
//!   file, a folder, a symbolic link or another user's socket is refused and left alone.
//! - The socket itself gets mode 0600.

use std::io::ErrorKind;
use std::os::unix::fs::{DirBuilderExt, FileTypeExt, MetadataExt, PermissionsExt};
use std::path::Path;

use tokio::net::{UnixListener, UnixStream};

/// Why the API socket could not be bound.
#[derive(Debug, thiserror::Error)]
pub enum BindError {
    /// Another station answers on this socket.
    #[error("a station is already running on {0}")]
    InUse(String),
    /// Something other than a socket is at the path (it is left alone).
    #[error("{path} exists and is not a socket ({kind}): not removing it; choose another --socket")]
    NotASocket {
        /// Path.
        path: String,
        /// What it is: regular file, folder, symbolic link, …
        kind: &'static str,
    },
    /// A socket of another user is at the path (it is left alone).
    #[error("{path} is a socket of uid {owner}, not yours (uid {uid}): not removing it")]
    Foreign {
        /// Path.
        path: String,
        /// Its owner.
        owner: u32,
        /// This process's effective uid.
        uid: u32,
    },
    /// The socket's folder could let other users in.
    #[error(
        "the socket folder {path} is not safe: {why}; it must be a folder of yours with mode 0700 \
         (fix it, or remove it and let the station create it)"
    )]
    UnsafeFolder {
        /// Folder.
        path: String,
        /// What is wrong.
        why: String,
    },
    /// The socket or its folder could not be created.
    #[error("cannot create the API socket {path}: {source}")]
    Io {
        /// Path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> BindError + '_ {
    move |source| BindError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// This process's effective uid: the owner of what it creates.
fn uid() -> u32 {
    nix::unistd::geteuid().as_raw()
}

fn kind_of(t: std::fs::FileType) -> &'static str {
    if t.is_file() {
        "a regular file"
    } else if t.is_dir() {
        "a folder"
    } else if t.is_symlink() {
        "a symbolic link"
    } else if t.is_fifo() {
        "a named pipe"
    } else if t.is_block_device() || t.is_char_device() {
        "a device"
    } else {
        "not a socket"
    }
}

/// True for the default socket folder (`mochi_api::default_socket_path`'s).
fn is_default_folder(dir: &Path) -> bool {
    let canon = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let default = mochi_api::default_socket_path();
    default.parent().is_some_and(|d| canon(d) == canon(dir))
}

/// Checks that `dir` is a folder of this user that nobody else can enter.
fn check_private(dir: &Path) -> Result<(), BindError> {
    let unsafe_folder = |why: String| BindError::UnsafeFolder {
        path: dir.display().to_string(),
        why,
    };
    let m = std::fs::symlink_metadata(dir).map_err(io_err(dir))?;
    if !m.file_type().is_dir() {
        return Err(unsafe_folder(format!("it is {}", kind_of(m.file_type()))));
    }
    let me = uid();
    if m.uid() != me {
        return Err(unsafe_folder(format!(
            "it belongs to uid {}, not to you (uid {me})",
            m.uid()
        )));
    }
    let mode = m.mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(unsafe_folder(format!("its mode is {mode:04o}")));
    }
    Ok(())
}

/// Checks that nobody else can replace what is in `dir` (no group or other write without
/// the sticky bit).
fn check_not_open(dir: &Path) -> Result<(), BindError> {
    let m = std::fs::metadata(dir).map_err(io_err(dir))?;
    let mode = m.mode() & 0o7777;
    if mode & 0o022 != 0 && mode & 0o1000 == 0 {
        return Err(BindError::UnsafeFolder {
            path: dir.display().to_string(),
            why: format!("its mode is {mode:04o}: others may write into it"),
        });
    }
    Ok(())
}

/// Creates the socket's folder (0700) when missing; checks it by the module's rules.
fn prepare_folder(dir: &Path, private: bool) -> Result<(), BindError> {
    match std::fs::symlink_metadata(dir) {
        Err(e) if e.kind() == ErrorKind::NotFound => {
            if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(parent).map_err(io_err(parent))?;
            }
            match std::fs::DirBuilder::new().mode(0o700).create(dir) {
                // Someone made it in between: it must then pass the same check.
                Err(e) if e.kind() != ErrorKind::AlreadyExists => return Err(io_err(dir)(e)),
                _ => {}
            }
            check_private(dir)
        }
        Err(e) => Err(io_err(dir)(e)),
        Ok(_) if private => check_private(dir),
        Ok(_) => check_not_open(dir),
    }
}

/// Removes what is at `path` only when it is a stale socket of this user.
async fn remove_stale(path: &Path) -> Result<(), BindError> {
    let shown = || path.display().to_string();
    let m = match std::fs::symlink_metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(io_err(path)(e)),
    };
    if !m.file_type().is_socket() {
        return Err(BindError::NotASocket {
            path: shown(),
            kind: kind_of(m.file_type()),
        });
    }
    let me = uid();
    if m.uid() != me {
        return Err(BindError::Foreign {
            path: shown(),
            owner: m.uid(),
            uid: me,
        });
    }
    match UnixStream::connect(path).await {
        Ok(_) => Err(BindError::InUse(shown())),
        Err(e) if e.kind() == ErrorKind::ConnectionRefused => {
            std::fs::remove_file(path).map_err(io_err(path))
        }
        Err(e) => Err(io_err(path)(e)),
    }
}

/// Binds the API socket at `path` by the rules of the module docs.
pub async fn bind(path: &Path) -> Result<UnixListener, BindError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        prepare_folder(dir, is_default_folder(dir))?;
    }
    remove_stale(path).await?;
    let l = UnixListener::bind(path).map_err(io_err(path))?;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600)).map_err(io_err(path))?;
    Ok(l)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mode(p: &Path) -> u32 {
        std::fs::symlink_metadata(p).unwrap().mode() & 0o777
    }

    #[tokio::test]
    async fn a_regular_file_at_the_socket_path_is_refused_and_kept() {
        let d = tempfile::tempdir().unwrap();
        let notes = d.path().join("notes.txt");
        std::fs::write(&notes, "my notes").unwrap();
        let e = bind(&notes).await.unwrap_err();
        assert!(
            matches!(
                e,
                BindError::NotASocket {
                    kind: "a regular file",
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("not removing it"), "{e}");
        assert_eq!(std::fs::read_to_string(&notes).unwrap(), "my notes");
        // A folder and a symbolic link at the path are left alone too.
        let sub = d.path().join("sub");
        std::fs::create_dir(&sub).unwrap();
        assert!(matches!(
            bind(&sub).await,
            Err(BindError::NotASocket { .. })
        ));
        assert!(sub.is_dir());
        let link = d.path().join("link.sock");
        std::os::unix::fs::symlink(&notes, &link).unwrap();
        assert!(matches!(
            bind(&link).await,
            Err(BindError::NotASocket {
                kind: "a symbolic link",
                ..
            })
        ));
        assert_eq!(std::fs::read_to_string(&notes).unwrap(), "my notes");
        // Positive control: a free path in the same folder binds, mode 0600.
        let sock = d.path().join("station.sock");
        let _l = bind(&sock).await.unwrap();
        assert_eq!(mode(&sock), 0o600);
    }

    #[tokio::test]
    async fn a_stale_socket_is_replaced_and_a_live_one_refused() {
        let d = tempfile::tempdir().unwrap();
        let sock = d.path().join("station.sock");
        let live = bind(&sock).await.unwrap();
        assert!(matches!(bind(&sock).await, Err(BindError::InUse(_))));
        drop(live); // the socket file stays: a station that died
        assert!(std::fs::symlink_metadata(&sock).is_ok());
        let _again = bind(&sock).await.unwrap();
        assert!(UnixStream::connect(&sock).await.is_ok());
    }

    #[tokio::test]
    async fn a_folder_open_to_others_is_refused() {
        // A folder in the temp dir that anyone may write into, as `<tmp>/mochi-<user>` was
        // found made by someone else.
        let d = tempfile::Builder::new()
            .prefix("mochi-test-")
            .tempdir_in(std::env::temp_dir())
            .unwrap();
        std::fs::set_permissions(d.path(), std::fs::Permissions::from_mode(0o777)).unwrap();
        let sock = d.path().join("station.sock");
        let e = bind(&sock).await.unwrap_err();
        assert!(
            matches!(&e, BindError::UnsafeFolder { why, .. } if why.contains("0777")),
            "{e}"
        );
        assert!(std::fs::symlink_metadata(&sock).is_err(), "no socket made");
        assert_eq!(mode(d.path()), 0o777, "not repaired silently");
        // The default folder must be private: group access alone is refused, and so is a
        // symbolic link in its place.
        std::fs::set_permissions(d.path(), std::fs::Permissions::from_mode(0o750)).unwrap();
        assert!(matches!(
            prepare_folder(d.path(), true),
            Err(BindError::UnsafeFolder { .. })
        ));
        let target = tempfile::tempdir().unwrap();
        let link = d.path().join("link");
        std::os::unix::fs::symlink(target.path(), &link).unwrap();
        let e = prepare_folder(&link, true).unwrap_err();
        assert!(
            matches!(&e, BindError::UnsafeFolder { why, .. } if why.contains("symbolic link")),
            "{e}"
        );
        // Positive controls: 0750 is fine for a folder of the user's choosing, 0700 for the
        // default one; a sticky world-writable folder (like /tmp itself) is fine too.
        let _l = bind(&sock).await.unwrap();
        std::fs::set_permissions(d.path(), std::fs::Permissions::from_mode(0o700)).unwrap();
        prepare_folder(d.path(), true).unwrap();
        std::fs::set_permissions(d.path(), std::fs::Permissions::from_mode(0o1777)).unwrap();
        prepare_folder(d.path(), false).unwrap();
        std::fs::set_permissions(d.path(), std::fs::Permissions::from_mode(0o700)).unwrap();
    }

    #[tokio::test]
    async fn a_missing_folder_is_created_private_and_a_folder_elsewhere_is_used_as_is() {
        let d = tempfile::tempdir().unwrap();
        let sock = d.path().join("a").join("b").join("station.sock");
        let _l = bind(&sock).await.unwrap();
        assert_eq!(mode(&d.path().join("a").join("b")), 0o700);
        // A folder of the user outside the shared places (a project folder, 0755) is fine.
        let proj = d.path().join("project");
        std::fs::create_dir(&proj).unwrap();
        std::fs::set_permissions(&proj, std::fs::Permissions::from_mode(0o755)).unwrap();
        let _p = bind(&proj.join("station.sock")).await.unwrap();
        assert_eq!(mode(&proj), 0o755);
    }
}
