//! The swarm key file: 32 random bytes in hex, readable only by its owner (mode 0600).
//!
//! Default location: `$XDG_CONFIG_HOME/mochi/swarm.key` (`~/.config/mochi/swarm.key`). The
//! station, the twin and `mochi provision` read the same file; the key never appears in
//! recordings or logs.

use std::fs;
use std::io::Write;
use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

use mochi_proto::auth::Key;

/// Errors reading or writing the key file.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    /// No key file at the path.
    #[error("no swarm key at {0} (create one with `mochi keygen`)")]
    Missing(PathBuf),
    /// The file can be read by others than its owner.
    #[error(
        "swarm key {path} has mode {mode:o}, which lets others read it; fix with `chmod 600 {path}`",
        path = .path.display()
    )]
    LoosePermissions {
        /// The key file.
        path: PathBuf,
        /// Its permission bits.
        mode: u32,
    },
    /// The contents are not 64 hex digits.
    #[error("swarm key {0} is malformed: expected 64 hex digits (32 bytes)")]
    Malformed(PathBuf),
    /// Refusing to overwrite an existing key.
    #[error(
        "swarm key {0} already exists; pass --force to replace it (every blimp must then be provisioned again)"
    )]
    Exists(PathBuf),
    /// No place for the default path (no HOME and no XDG_CONFIG_HOME).
    #[error("cannot find a config directory: set XDG_CONFIG_HOME or HOME, or pass --key")]
    NoConfigDir,
    /// The operating system's random source failed.
    #[error("random source failed: {0}")]
    Random(String),
    /// Other I/O error.
    #[error("swarm key {path}: {source}", path = .0.display(), source = .1)]
    Io(PathBuf, #[source] std::io::Error),
}

/// `$XDG_CONFIG_HOME/mochi/swarm.key`, falling back to `$HOME/.config/mochi/swarm.key`.
pub fn default_path() -> Result<PathBuf, KeyError> {
    config_dir().map(|d| d.join("mochi").join("swarm.key"))
}

fn config_dir() -> Result<PathBuf, KeyError> {
    if let Some(x) = std::env::var_os("XDG_CONFIG_HOME").filter(|v| !v.is_empty()) {
        return Ok(PathBuf::from(x));
    }
    std::env::var_os("HOME")
        .filter(|v| !v.is_empty())
        .map(|h| PathBuf::from(h).join(".config"))
        .ok_or(KeyError::NoConfigDir)
}

/// Reads the key, refusing a file whose mode is looser than 0600.
pub fn load(path: &Path) -> Result<Key, KeyError> {
    let meta = match fs::metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(KeyError::Missing(path.to_path_buf()));
        }
        Err(e) => return Err(KeyError::Io(path.to_path_buf(), e)),
    };
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(KeyError::LoosePermissions {
            path: path.to_path_buf(),
            mode,
        });
    }
    let text = fs::read_to_string(path).map_err(|e| KeyError::Io(path.to_path_buf(), e))?;
    parse(text.trim()).ok_or_else(|| KeyError::Malformed(path.to_path_buf()))
}

fn parse(hex_text: &str) -> Option<Key> {
    let bytes = hex::decode(hex_text).ok()?;
    let arr: [u8; 32] = bytes.try_into().ok()?;
    Some(Key(arr))
}

/// Creates a new random key at `path` (mode 0600; parent folders 0700). Refuses to replace an
/// existing file unless `force`.
pub fn generate(path: &Path, force: bool) -> Result<Key, KeyError> {
    let key = fresh()?;
    write(path, &key.0, force)?;
    Ok(key)
}

/// A fresh random key from the operating system's random source (a key for one run, e.g.
/// an embedded twin's). A source that fails is an error, never a weak key.
pub fn fresh() -> Result<Key, KeyError> {
    fresh_from(getrandom::fill)
}

/// A fresh key from `fill` (a random source writing 32 bytes); its failure is
/// [`KeyError::Random`].
pub fn fresh_from<E: std::fmt::Display>(
    fill: impl FnOnce(&mut [u8]) -> Result<(), E>,
) -> Result<Key, KeyError> {
    let mut bytes = [0u8; 32];
    fill(&mut bytes).map_err(|e| KeyError::Random(e.to_string()))?;
    Ok(Key(bytes))
}

/// Writes `bytes` as a key file at `path` (mode 0600), refusing to overwrite unless `force`.
pub fn write(path: &Path, bytes: &[u8; 32], force: bool) -> Result<(), KeyError> {
    let io = |e| KeyError::Io(path.to_path_buf(), e);
    if let Some(parent) = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty() && !p.exists())
    {
        fs::DirBuilder::new()
            .recursive(true)
            .mode(0o700)
            .create(parent)
            .map_err(io)?;
    }
    if path.exists() && !force {
        return Err(KeyError::Exists(path.to_path_buf()));
    }
    // Write to a temporary file beside it, then rename: never a half-written key.
    let tmp = path.with_extension("key.tmp");
    let mut f = fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(&tmp)
        .map_err(io)?;
    fs::set_permissions(&tmp, fs::Permissions::from_mode(0o600)).map_err(io)?;
    writeln!(f, "{}", hex::encode(bytes)).map_err(io)?;
    f.sync_all().map_err(io)?;
    fs::rename(&tmp, path).map_err(io)?;
    Ok(())
}

/// Loads the key at `path`, or creates one when none exists. Returns the key and whether it
/// was created (so the caller can say so).
pub fn load_or_create(path: &Path) -> Result<(Key, bool), KeyError> {
    match load(path) {
        Ok(k) => Ok((k, false)),
        Err(KeyError::Missing(_)) => generate(path, false).map(|k| (k, true)),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generate_then_load_roundtrips_with_mode_0600() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub").join("swarm.key");
        let k = generate(&p, false).unwrap();
        let mode = fs::metadata(&p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        let parent_mode = fs::metadata(p.parent().unwrap())
            .unwrap()
            .permissions()
            .mode()
            & 0o777;
        assert_eq!(parent_mode, 0o700);
        assert_eq!(load(&p).unwrap().0, k.0);
    }

    #[test]
    fn refuses_overwrite_without_force() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("swarm.key");
        let k1 = generate(&p, false).unwrap();
        assert!(matches!(generate(&p, false), Err(KeyError::Exists(_))));
        assert_eq!(load(&p).unwrap().0, k1.0);
        let k2 = generate(&p, true).unwrap();
        assert_ne!(k1.0, k2.0);
        assert_eq!(load(&p).unwrap().0, k2.0);
    }

    #[test]
    fn loose_permissions_are_refused_with_the_fix() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("swarm.key");
        generate(&p, false).unwrap();
        fs::set_permissions(&p, fs::Permissions::from_mode(0o644)).unwrap();
        let err = load(&p).unwrap_err();
        assert!(matches!(
            err,
            KeyError::LoosePermissions { mode: 0o644, .. }
        ));
        assert!(err.to_string().contains("chmod 600"));
    }

    #[test]
    fn malformed_and_missing_keys_are_typed_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("swarm.key");
        assert!(matches!(load(&p), Err(KeyError::Missing(_))));
        write(&p, &[7; 32], false).unwrap();
        fs::write(&p, "not hex at all\n").unwrap();
        assert!(matches!(load(&p), Err(KeyError::Malformed(_))));
        fs::write(&p, "abcd\n").unwrap();
        assert!(matches!(load(&p), Err(KeyError::Malformed(_))));
    }

    #[test]
    fn load_or_create_says_when_it_created() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("swarm.key");
        let (k1, created) = load_or_create(&p).unwrap();
        assert!(created);
        let (k2, created) = load_or_create(&p).unwrap();
        assert!(!created);
        assert_eq!(k1.0, k2.0);
    }
}
