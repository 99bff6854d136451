//! Station settings (`config/station.example.toml`) and the swarm roster (`config/swarm.toml`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use mochi_proto::ids::{Mac, RadioId, SwarmId, is_blimp_id};
use serde::{Deserialize, Serialize};

/// Errors reading or writing configuration files.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// The file is not valid TOML of the expected shape.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// File.
        path: String,
        /// 1-based line of the error.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The roster is inconsistent (duplicate id, MAC or name; bad id).
    #[error("{path}: {message}")]
    Roster {
        /// File.
        path: String,
        /// What is wrong.
        message: String,
    },
}

fn toml_error(path: &str, text: &str, e: &toml::de::Error) -> ConfigError {
    let line = e
        .span()
        .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1)
        .unwrap_or(1);
    ConfigError::Parse {
        path: path.into(),
        line,
        message: e.message().to_string(),
    }
}

/// Timing and sizing of the station core (all in milliseconds unless said otherwise).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct Timing {
    /// A blimp not heard for this long is shown offline.
    pub offline_ms: u64,
    /// Manual lease renewal period (50 ms = 20 Hz; the issue asks ≥ 20 Hz).
    pub lease_renew_ms: u64,
    /// Lease length granted by each Control frame.
    pub lease_ms: u16,
    /// First retry delay of a confirmed command.
    pub retry_ms: u64,
    /// Largest retry delay (exponential backoff cap).
    pub retry_max_ms: u64,
    /// A confirmed command that is not confirmed in this time fails.
    pub command_deadline_ms: u64,
    /// Broadcast frames in an e-stop burst.
    pub estop_burst: u32,
    /// E-stop: a blimp that has not confirmed after this is reported unreachable.
    pub estop_deadline_ms: u64,
    /// Parameter request timeout before a retry.
    pub param_timeout_ms: u64,
    /// Parameter request attempts before the blimp is reported failed.
    pub param_attempts: u32,
    /// Wait for a heartbeat confirming the stored hash after a commit.
    pub param_confirm_ms: u64,
    /// Time-series points kept per blimp (ring buffer).
    pub series_len: usize,
    /// Events kept for `swarm.events`.
    pub events_len: usize,
    /// Dongle `Stats` poll period.
    pub stats_ms: u64,
}

impl Default for Timing {
    fn default() -> Self {
        Self {
            offline_ms: 2000,
            lease_renew_ms: 40,
            lease_ms: 500,
            retry_ms: 80,
            retry_max_ms: 800,
            command_deadline_ms: 3000,
            estop_burst: 15,
            estop_deadline_ms: 5000,
            param_timeout_ms: 250,
            param_attempts: 12,
            param_confirm_ms: 4000,
            series_len: 600,
            events_len: 500,
            stats_ms: 1000,
        }
    }
}

/// The station's settings file. Every field is optional; see `config/station.example.toml`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(default, deny_unknown_fields)]
pub struct StationConfig {
    /// Serial port of the dongle (`--port`).
    pub port: Option<PathBuf>,
    /// Baud rate (ignored by USB CDC and ptys).
    pub baud: Option<u32>,
    /// API socket (`--socket`); default `$XDG_RUNTIME_DIR/mochi/station.sock`.
    pub socket: Option<PathBuf>,
    /// Roster file; default `config/swarm.toml`.
    pub roster: Option<PathBuf>,
    /// Swarm key file; default `~/.config/mochi/swarm.key`.
    pub key_file: Option<PathBuf>,
    /// State directory (epoch); default `$XDG_STATE_HOME/mochi`.
    pub state_dir: Option<PathBuf>,
    /// Log file; default `<state dir>/station.log`.
    pub log_file: Option<PathBuf>,
    /// Log filter (tracing env-filter syntax), overridden by `MOCHI_LOG`.
    pub log_filter: Option<String>,
    /// Reconnect backoff cap, ms.
    pub reconnect_max_ms: Option<u64>,
    /// Core timing.
    pub timing: Timing,
    /// The airtime plan (`[airtime]`: capacity, threshold, floor; `docs/airtime.md`).
    pub airtime: crate::airtime::AirtimeConfig,
}

/// The text of the file at `path`, and the path as errors show it.
fn read_text(path: &Path) -> Result<(String, String), ConfigError> {
    let p = path.display().to_string();
    match std::fs::read_to_string(path) {
        Ok(text) => Ok((p, text)),
        Err(source) => Err(ConfigError::Io { path: p, source }),
    }
}

impl StationConfig {
    /// Read a settings file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let (p, text) = read_text(path)?;
        Self::parse(&p, &text)
    }

    /// Parse settings text (`path` is used in errors).
    pub fn parse(path: &str, text: &str) -> Result<Self, ConfigError> {
        toml::from_str(text).map_err(|e| toml_error(path, text, &e))
    }
}

/// One blimp of the roster.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RosterBlimp {
    /// Name shown to the operator.
    pub name: String,
    /// Radio id (1–254).
    pub id: RadioId,
    /// MAC (`aa:bb:cc:dd:ee:ff`).
    pub mac: String,
    /// Wi-Fi channel of the dongle serving it.
    #[serde(default = "default_channel")]
    pub channel: u8,
}

fn default_channel() -> u8 {
    1
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RosterFile {
    #[serde(default = "default_swarm")]
    swarm: SwarmId,
    #[serde(default, rename = "blimp")]
    blimps: Vec<RosterBlimp>,
}

fn default_swarm() -> SwarmId {
    1
}

/// A checked roster entry.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Member {
    /// Name.
    pub name: String,
    /// Radio id.
    pub id: RadioId,
    /// MAC.
    pub mac: Mac,
    /// Channel.
    pub channel: u8,
}

/// The swarm roster: who is who. Names, ids and MACs are unique.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Roster {
    /// Swarm id carried in every radio header.
    pub swarm: SwarmId,
    /// Members in file order.
    pub members: Vec<Member>,
}

impl Roster {
    /// An empty roster of swarm `swarm`.
    pub fn empty(swarm: SwarmId) -> Self {
        Self {
            swarm,
            members: Vec::new(),
        }
    }

    /// Read a roster file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let (p, text) = read_text(path)?;
        Self::parse(&p, &text)
    }

    /// Parse roster text (`path` is used in errors).
    pub fn parse(path: &str, text: &str) -> Result<Self, ConfigError> {
        let f: RosterFile = toml::from_str(text).map_err(|e| toml_error(path, text, &e))?;
        let mut r = Roster::empty(f.swarm);
        for b in f.blimps {
            let mac: Mac = b.mac.parse().map_err(|e| ConfigError::Roster {
                path: path.into(),
                message: format!("blimp {:?}: MAC {:?}: {e}", b.name, b.mac),
            })?;
            r.add(Member {
                name: b.name,
                id: b.id,
                mac,
                channel: b.channel,
            })
            .map_err(|message| ConfigError::Roster {
                path: path.into(),
                message,
            })?;
        }
        Ok(r)
    }

    /// Add a member, checking uniqueness.
    pub fn add(&mut self, m: Member) -> Result<(), String> {
        if !is_blimp_id(m.id) {
            return Err(format!("blimp {:?}: id {} is not in 1..=254", m.name, m.id));
        }
        if m.name.is_empty() {
            return Err("a blimp needs a name".into());
        }
        for o in &self.members {
            if o.name == m.name {
                return Err(format!("name {:?} used twice", m.name));
            }
            if o.id == m.id {
                return Err(format!("id {} used by {:?} and {:?}", m.id, o.name, m.name));
            }
            if o.mac == m.mac {
                return Err(format!(
                    "MAC {} used by {:?} and {:?}",
                    m.mac, o.name, m.name
                ));
            }
        }
        self.members.push(m);
        Ok(())
    }

    /// The lowest radio id not in use.
    pub fn free_id(&self) -> Option<RadioId> {
        (1..=254u8).find(|id| self.members.iter().all(|m| m.id != *id))
    }

    /// Member by MAC.
    pub fn by_mac(&self, mac: &Mac) -> Option<&Member> {
        self.members.iter().find(|m| m.mac == *mac)
    }

    /// The roster as TOML text.
    pub fn to_toml(&self) -> String {
        let mut s = String::from(
            "# mochi swarm roster: one [[blimp]] per blimp (name, radio id 1-254, MAC, channel).\n",
        );
        s.push_str(&format!("swarm = {}\n", self.swarm));
        for m in &self.members {
            s.push_str(&format!(
                "\n[[blimp]]\nname = {:?}\nid = {}\nmac = \"{}\"\nchannel = {}\n",
                m.name, m.id, m.mac, m.channel
            ));
        }
        s
    }

    /// Write the roster to `path` (atomically: a temp file renamed over it).
    pub fn save(&self, path: &Path) -> Result<(), ConfigError> {
        let p = path.display().to_string();
        let tmp = path.with_extension("toml.tmp");
        std::fs::write(&tmp, self.to_toml())
            .and_then(|_| std::fs::rename(&tmp, path))
            .map_err(|source| ConfigError::Io { path: p, source })
    }

    /// Channels in use, with their members' count.
    pub fn channels(&self) -> BTreeMap<u8, usize> {
        let mut m = BTreeMap::new();
        for b in &self.members {
            *m.entry(b.channel).or_insert(0) += 1;
        }
        m
    }
}

/// Where the station keeps its state: `$XDG_STATE_HOME/mochi`, else `~/.local/state/mochi`,
/// else a folder under the temp dir.
pub fn default_state_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("XDG_STATE_HOME").filter(|d| !d.is_empty()) {
        return PathBuf::from(d).join("mochi");
    }
    if let Some(h) = std::env::var_os("HOME").filter(|d| !d.is_empty()) {
        return PathBuf::from(h).join(".local").join("state").join("mochi");
    }
    std::env::temp_dir()
        .join(format!("mochi-{}", mochi_api::user_name()))
        .join("state")
}

/// Read, bump and persist the station's epoch (`<dir>/station.epoch`), before any frame is
/// sealed: the new epoch is `max(stored + 1, seconds since the Unix epoch)`, written before
/// it is returned. At each start, and again whenever the native driver sees a blimp reboot
/// (docs/protocol.md, "Residual risks"). The clock term keeps epochs above every earlier
/// one even if the file is lost (at fewer than one bump per second on average); the
/// stored term keeps them rising when the clock is wrong. Calls within one process are
/// serialised. A missing file counts as 0.
pub fn next_epoch(dir: &Path) -> Result<u32, ConfigError> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _guard = LOCK
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let path = dir.join("station.epoch");
    let p = path.display().to_string();
    std::fs::create_dir_all(dir).map_err(|source| ConfigError::Io {
        path: p.clone(),
        source,
    })?;
    let old = match std::fs::read_to_string(&path) {
        Ok(t) => t.trim().parse::<u32>().map_err(|_| ConfigError::Parse {
            path: p.clone(),
            line: 1,
            message: "the epoch file must hold one number".into(),
        })?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => 0,
        Err(source) => return Err(ConfigError::Io { path: p, source }),
    };
    let unix = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| u32::try_from(d.as_secs()).unwrap_or(u32::MAX))
        .unwrap_or(0);
    let new = old
        .checked_add(1)
        .ok_or_else(|| ConfigError::Parse {
            path: p.clone(),
            line: 1,
            message: "epoch exhausted".into(),
        })?
        .max(unix);
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, format!("{new}\n"))
        .and_then(|_| std::fs::rename(&tmp, &path))
        .map_err(|source| ConfigError::Io { path: p, source })?;
    Ok(new)
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROSTER: &str = r#"
swarm = 7
[[blimp]]
name = "alpha"
id = 1
mac = "02:00:00:00:00:01"
channel = 6

[[blimp]]
name = "beta"
id = 2
mac = "02:00:00:00:00:02"
"#;

    #[test]
    fn roster_parses_and_round_trips() {
        let r = Roster::parse("swarm.toml", ROSTER).unwrap();
        assert_eq!(r.swarm, 7);
        assert_eq!(r.members.len(), 2);
        assert_eq!(r.members[0].channel, 6);
        assert_eq!(r.members[1].channel, 1);
        assert_eq!(r.free_id(), Some(3));
        let again = Roster::parse("x", &r.to_toml()).unwrap();
        assert_eq!(again, r);
    }

    #[test]
    fn roster_refuses_duplicates_and_reports_the_line_of_a_typo() {
        let dup = ROSTER.replace("id = 2", "id = 1");
        let e = Roster::parse("swarm.toml", &dup).unwrap_err().to_string();
        assert!(e.contains("id 1 used by"), "{e}");
        let typo = ROSTER.replace("channel = 6", "chanel = 6");
        match Roster::parse("swarm.toml", &typo).unwrap_err() {
            ConfigError::Parse { line, .. } => assert_eq!(line, 7),
            e => panic!("{e}"),
        }
        let bad = ROSTER.replace("02:00:00:00:00:02", "02:00:00:00:02");
        assert!(
            Roster::parse("s", &bad)
                .unwrap_err()
                .to_string()
                .contains("beta")
        );
    }

    #[test]
    fn epoch_grows_across_starts() {
        let unix = || {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_secs() as u32
        };
        let d = tempfile::tempdir().unwrap();
        let before = unix();
        let a = next_epoch(d.path()).unwrap();
        assert!(a >= before && a <= unix(), "first epoch is the clock: {a}");
        // Bumps faster than the clock still rise, and each is persisted before use.
        let b = next_epoch(d.path()).unwrap();
        let c = next_epoch(d.path()).unwrap();
        assert!(a < b && b < c, "{a} {b} {c}");
        let stored = |d: &Path| -> u32 {
            std::fs::read_to_string(d.join("station.epoch"))
                .unwrap()
                .trim()
                .parse()
                .unwrap()
        };
        assert_eq!(stored(d.path()), c);
        // A small stored value (an old file): the clock wins, never below stored + 1.
        std::fs::write(d.path().join("station.epoch"), "41\n").unwrap();
        assert!(next_epoch(d.path()).unwrap() >= before.max(42));
        // A stored value ahead of the clock: stored + 1.
        std::fs::write(d.path().join("station.epoch"), "4000000000\n").unwrap();
        assert_eq!(next_epoch(d.path()).unwrap(), 4_000_000_001);
        assert_eq!(stored(d.path()), 4_000_000_001);
        // Exhausted: an error, nothing written.
        std::fs::write(d.path().join("station.epoch"), format!("{}\n", u32::MAX)).unwrap();
        assert!(next_epoch(d.path()).is_err());
        assert_eq!(stored(d.path()), u32::MAX);
    }

    #[test]
    fn the_example_settings_and_the_roster_in_config_are_valid_and_documented() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config");
        let c = StationConfig::load(&dir.join("station.example.toml")).unwrap();
        // The example shows the defaults.
        assert_eq!(c.timing, Timing::default());
        assert_eq!(c.airtime, crate::airtime::AirtimeConfig::default());
        let text = std::fs::read_to_string(dir.join("station.example.toml")).unwrap();
        for key in [
            "port",
            "baud",
            "socket",
            "roster",
            "key_file",
            "state_dir",
            "log_file",
            "log_filter",
            "reconnect_max_ms",
        ] {
            assert!(text.contains(&format!("# {key} = ")), "{key} undocumented");
        }
        let r = Roster::load(&dir.join("swarm.toml")).unwrap();
        assert_eq!(r.members.len(), 8);
        assert_eq!(r.members[0].mac, crate::fake::fake_mac(1));
    }

    #[test]
    fn settings_reject_unknown_keys_with_line() {
        let ok =
            StationConfig::parse("s.toml", "baud = 115200\n[timing]\noffline_ms = 5\n").unwrap();
        assert_eq!(ok.timing.offline_ms, 5);
        assert_eq!(ok.timing.lease_ms, 500);
        match StationConfig::parse("s.toml", "baud = 1\nbogus = 2\n").unwrap_err() {
            ConfigError::Parse { line, .. } => assert_eq!(line, 2),
            e => panic!("{e}"),
        }
    }

    #[test]
    fn the_airtime_section_tunes_the_plan() {
        let c = StationConfig::parse(
            "s.toml",
            "[airtime]\ncapacity_fps = 400.0\nthreshold = 0.5\n",
        )
        .unwrap();
        assert_eq!(c.airtime.capacity_fps, 400.0);
        assert_eq!(c.airtime.threshold, 0.5);
        assert_eq!(c.airtime.floor_hz, 2.0, "unset keys keep their defaults");
        assert!(StationConfig::parse("s.toml", "[airtime]\ncapacity = 1\n").is_err());
    }
}
