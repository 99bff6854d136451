//! What the console remembers between runs: the fields the focus chart plots. One small
//! JSON file, `console-view.json` in the state directory ([`mochi_api::default_state_dir`]),
//! written whole to a temporary file and renamed over the old one, so a crash leaves either
//! the old file or the new one. A file the console cannot read (corrupt, or of another
//! format) is moved aside to `<file>.bak`, never overwritten; the console starts from the
//! defaults and says so in its status line.

use std::io::Write;
use std::path::{Path, PathBuf};

use mochi_api::SeriesField;
use serde::{Deserialize, Serialize};

/// The format this build writes and reads.
pub const FORMAT: u32 = 1;

/// The remembered settings.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Prefs {
    /// File format ([`FORMAT`]).
    pub format: u32,
    /// The fields the focus chart plots, in legend order.
    pub plot: Vec<SeriesField>,
}

/// Where the settings live, and whether the console may write there.
#[derive(Debug, Clone, PartialEq)]
pub struct Store {
    /// The file.
    pub path: PathBuf,
    /// `false` when an unreadable file could not be moved aside: it is left alone.
    pub writable: bool,
}

impl Store {
    /// The store at the default path.
    pub fn default_path() -> PathBuf {
        mochi_api::default_state_dir().join("console-view.json")
    }

    /// Read the settings at `path`: the defaults when there is no file; the defaults and a
    /// warning (for the status line) when it cannot be read, after moving it to `.bak`.
    pub fn load(path: &Path) -> (Store, Prefs, Option<String>) {
        let mut store = Store {
            path: path.to_path_buf(),
            writable: true,
        };
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return (store, Prefs::default(), None);
            }
            Err(e) => {
                store.writable = false;
                let w = format!("{}: {e}; plot picks are not remembered", path.display());
                return (store, Prefs::default(), Some(w));
            }
        };
        let why = match serde_json::from_str::<Prefs>(&text) {
            Ok(p) if p.format == FORMAT && !p.plot.contains(&SeriesField::Unknown) => {
                return (store, p, None);
            }
            Ok(p) if p.format != FORMAT => {
                format!("format {} (this console reads {FORMAT})", p.format)
            }
            Ok(_) => "a field this console does not know".to_string(),
            Err(e) => e.to_string(),
        };
        let bak = bak_path(path);
        let kept = match std::fs::rename(path, &bak) {
            Ok(()) => format!("kept as {}", bak.display()),
            Err(e) => {
                store.writable = false;
                format!("left in place ({e}); plot picks are not remembered")
            }
        };
        let w = format!("{}: {why}; default view, the file {kept}", path.display());
        (store, Prefs::default(), Some(w))
    }

    /// Write `prefs` (temporary file in the same directory, then rename).
    pub fn save(&self, prefs: &Prefs) -> std::io::Result<()> {
        if !self.writable {
            return Ok(());
        }
        let dir = self.path.parent().unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir)?;
        let mut tmp = tempfile::NamedTempFile::new_in(dir)?;
        let text = serde_json::to_string_pretty(prefs).map_err(std::io::Error::other)?;
        tmp.write_all(text.as_bytes())?;
        tmp.write_all(b"\n")?;
        tmp.as_file().sync_all()?;
        tmp.persist(&self.path).map_err(|e| e.error)?;
        Ok(())
    }
}

fn bak_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".bak");
    PathBuf::from(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn picks() -> Prefs {
        Prefs {
            format: FORMAT,
            plot: vec![SeriesField::Vz, SeriesField::Height],
        }
    }

    #[test]
    fn picks_saved_are_read_back_and_no_file_means_the_defaults() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub").join("console-view.json");
        let (store, p, w) = Store::load(&path);
        assert_eq!((p, w), (Prefs::default(), None));
        store.save(&picks()).unwrap();
        let (_, p, w) = Store::load(&path);
        assert_eq!((p, w), (picks(), None));
        // Saved again over itself: still one file, no temporary left behind.
        store
            .save(&Prefs {
                plot: vec![SeriesField::BatteryV],
                ..picks()
            })
            .unwrap();
        let names: Vec<_> = std::fs::read_dir(path.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["console-view.json"]);
        assert_eq!(Store::load(&path).1.plot, [SeriesField::BatteryV]);
    }

    #[test]
    fn a_corrupt_or_unknown_file_gives_the_defaults_a_warning_and_is_kept_as_bak() {
        for (text, says) in [
            ("{\"format\": 1, \"plot\": [\"height\"", "EOF"),
            ("{\"format\": 7, \"plot\": []}", "format 7"),
            ("{\"format\": 1, \"plot\": [\"warp\"]}", "does not know"),
            (
                "{\"format\": 1, \"plot\": [], \"colour\": 3}",
                "unknown field",
            ),
        ] {
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("console-view.json");
            std::fs::write(&path, text).unwrap();
            let (store, p, w) = Store::load(&path);
            assert_eq!(p, Prefs::default(), "{text}");
            let w = w.unwrap_or_else(|| panic!("no warning for {text}"));
            assert!(w.contains(says) && w.contains(".bak"), "{text}: {w}");
            // The unreadable file is kept, byte for byte; saving writes beside it.
            let bak = dir.path().join("console-view.json.bak");
            assert_eq!(std::fs::read_to_string(&bak).unwrap(), text);
            store.save(&picks()).unwrap();
            assert_eq!(std::fs::read_to_string(&bak).unwrap(), text);
            assert_eq!(Store::load(&path).1, picks());
        }
    }
}
