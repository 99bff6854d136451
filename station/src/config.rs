//! Station settings (`config/station.example.toml`); the swarm roster (`config/swarm.toml`)
//! is the driver contract's ([`mochi_link::roster`], re-exported here).

use std::path::{Path, PathBuf};

pub use mochi_link::roster::{
    CHANNELS, MAX_NAME, Member, Roster, RosterBlimp, RosterError, check_name,
};
use mochi_link::roster::{Seg, line_of};
use mochi_proto::peer::Backoff;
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
    /// A value is outside its documented range (`config/station.example.toml`).
    #[error("{path}:{line}: {key}: {message}")]
    Range {
        /// File.
        path: String,
        /// 1-based line of the value.
        line: usize,
        /// The key, e.g. `timing.estop_burst`.
        key: String,
        /// What is wrong and the range.
        message: String,
    },
    /// The roster is inconsistent (duplicate id, MAC or name; bad id, name or channel).
    #[error("{path}:{line}: {message}")]
    Roster {
        /// File.
        path: String,
        /// 1-based line of the offending value.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

fn toml_error(path: &str, text: &str, e: &toml::de::Error) -> ConfigError {
    let (path, line, message) = mochi_link::roster::toml_error(path, text, e);
    ConfigError::Parse {
        path,
        line,
        message,
    }
}

impl From<RosterError> for ConfigError {
    fn from(e: RosterError) -> Self {
        match e {
            RosterError::Io { path, source } => ConfigError::Io { path, source },
            RosterError::Parse {
                path,
                line,
                message,
            } => ConfigError::Parse {
                path,
                line,
                message,
            },
            RosterError::Roster {
                path,
                line,
                message,
            } => ConfigError::Roster {
                path,
                line,
                message,
            },
        }
    }
}

/// An inclusive range of an integer setting.
type IntRange = (&'static str, u64, u64, u64);

/// An inclusive range of a real setting.
type RealRange = (&'static str, f64, f64, f64);

/// The first value outside its range, as (key, message).
fn first_outside(ints: &[IntRange], reals: &[RealRange]) -> Result<(), (&'static str, String)> {
    for &(key, v, lo, hi) in ints {
        if !(lo..=hi).contains(&v) {
            return Err((key, format!("{v} is outside {lo}..={hi}")));
        }
    }
    for &(key, v, lo, hi) in reals {
        if v.is_nan() {
            return Err((key, format!("NaN is not a number (range {lo}..={hi})")));
        }
        if !(lo..=hi).contains(&v) {
            return Err((key, format!("{v} is outside {lo}..={hi}")));
        }
    }
    Ok(())
}

fn wide(v: usize) -> u64 {
    u64::try_from(v).unwrap_or(u64::MAX)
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
    /// Deadline of a batched push to one blimp (set and verify, protocol 1.2), from its
    /// start; a push not verified by then is undone.
    pub param_deadline_ms: u64,
    /// Time-series points kept per blimp (ring buffer).
    pub series_len: usize,
    /// Events kept for `swarm.events`.
    pub events_len: usize,
    /// Dongle `Stats` poll period.
    pub stats_ms: u64,
    /// Sliding window of the per-blimp link loss figures (`LinkHealth.rx_loss`, `tx_loss`).
    pub link_window_ms: u64,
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
            param_deadline_ms: 5000,
            series_len: 600,
            events_len: 500,
            stats_ms: 1000,
            link_window_ms: 10_000,
        }
    }
}

/// A retry backoff of the station: `base_ms` doubling up to `max_ms`, attempts bounded by
/// the caller's deadline ([`Backoff::max_attempts`] is not used).
pub fn retry_backoff(base_ms: u64, max_ms: u64) -> Backoff {
    Backoff {
        base_ms: base_ms.max(1),
        max_ms: max_ms.max(1),
        max_attempts: u8::MAX,
    }
}

impl Timing {
    /// Retries of a confirmed command and of an e-stop: `retry_ms` doubling up to
    /// `retry_max_ms`.
    pub fn command_backoff(&self) -> Backoff {
        retry_backoff(self.retry_ms, self.retry_max_ms)
    }

    /// Retries of a parameter request: `param_timeout_ms` doubling three times at most, and
    /// never above `retry_max_ms` (or the timeout itself, when that is longer).
    pub fn param_backoff(&self) -> Backoff {
        let base = self.param_timeout_ms.max(1);
        retry_backoff(
            base,
            base.saturating_mul(8)
                .min(self.retry_max_ms.max(self.param_timeout_ms)),
        )
    }

    /// Every value against its range (listed in `config/station.example.toml`): the first
    /// one outside, as (key, message). Outside them the station misbehaves: a huge
    /// `estop_burst` never ends, a zero `estop_deadline_ms` gives up on every blimp at once,
    /// a `lease_renew_ms` at or above `lease_ms` lets the lease lapse between renewals.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        first_outside(
            &[
                ("offline_ms", self.offline_ms, 200, 60_000),
                ("lease_renew_ms", self.lease_renew_ms, 10, 1000),
                // What a blimp accepts (its `lease_ms` parameter).
                ("lease_ms", u64::from(self.lease_ms), 50, 10_000),
                ("retry_ms", self.retry_ms, 10, 10_000),
                ("retry_max_ms", self.retry_max_ms, 10, 60_000),
                (
                    "command_deadline_ms",
                    self.command_deadline_ms,
                    100,
                    600_000,
                ),
                ("estop_burst", u64::from(self.estop_burst), 1, 100),
                ("estop_deadline_ms", self.estop_deadline_ms, 500, 600_000),
                ("param_timeout_ms", self.param_timeout_ms, 10, 10_000),
                ("param_attempts", u64::from(self.param_attempts), 1, 100),
                ("param_confirm_ms", self.param_confirm_ms, 100, 600_000),
                ("param_deadline_ms", self.param_deadline_ms, 200, 600_000),
                ("series_len", wide(self.series_len), 1, 36_000),
                ("events_len", wide(self.events_len), 1, 100_000),
                ("stats_ms", self.stats_ms, 100, 60_000),
                ("link_window_ms", self.link_window_ms, 1000, 600_000),
            ],
            &[],
        )?;
        if self.lease_renew_ms >= u64::from(self.lease_ms) {
            return Err((
                "lease_renew_ms",
                format!(
                    "{} must be below lease_ms ({}): the lease would lapse between renewals",
                    self.lease_renew_ms, self.lease_ms
                ),
            ));
        }
        if self.retry_max_ms < self.retry_ms {
            return Err((
                "retry_max_ms",
                format!(
                    "{} is below retry_ms ({}): the backoff cap must not be below its start",
                    self.retry_max_ms, self.retry_ms
                ),
            ));
        }
        Ok(())
    }
}

/// The `[airtime]` values against their ranges (`config/station.example.toml`).
fn check_airtime(a: &crate::airtime::AirtimeConfig) -> Result<(), (&'static str, String)> {
    first_outside(
        &[("period_ms", a.period_ms, 100, 60_000)],
        &[
            ("capacity_fps", f64::from(a.capacity_fps), 10.0, 100_000.0),
            ("threshold", f64::from(a.threshold), 0.05, 1.0),
            ("restore_below", f64::from(a.restore_below), 0.0, 1.0),
            ("floor_hz", f64::from(a.floor_hz), 0.1, 50.0),
            ("raise_margin", f64::from(a.raise_margin), 0.0, 0.5),
        ],
    )?;
    if a.restore_below > a.threshold {
        return Err((
            "restore_below",
            format!(
                "{} must not be above threshold ({}): the plan would throttle and restore a \
                 channel in turn",
                a.restore_below, a.threshold
            ),
        ));
    }
    Ok(())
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

    /// Parse settings text (`path` is used in errors); every value with a range is checked
    /// ([`Timing::check`], `[airtime]`, `reconnect_max_ms`).
    pub fn parse(path: &str, text: &str) -> Result<Self, ConfigError> {
        let c: StationConfig = toml::from_str(text).map_err(|e| toml_error(path, text, &e))?;
        let range = |section: Option<&str>, (key, message): (&str, String)| {
            let at: Vec<Seg<'_>> = section
                .map(Seg::Key)
                .into_iter()
                .chain([Seg::Key(key)])
                .collect();
            ConfigError::Range {
                path: path.into(),
                line: line_of(text, &at),
                key: section.map_or_else(|| key.to_string(), |s| format!("{s}.{key}")),
                message,
            }
        };
        if let Some(ms) = c.reconnect_max_ms {
            first_outside(&[("reconnect_max_ms", ms, 50, 600_000)], &[])
                .map_err(|e| range(None, e))?;
        }
        c.timing.check().map_err(|e| range(Some("timing"), e))?;
        check_airtime(&c.airtime).map_err(|e| range(Some("airtime"), e))?;
        Ok(c)
    }
}

/// Where the station keeps its state ([`mochi_api::default_state_dir`]).
pub fn default_state_dir() -> PathBuf {
    mochi_api::default_state_dir()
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
    // Private (0700), like the socket folder it may share a parent with
    // (`<tmp>/mochi-<user>`, which the socket's checks require to be 0700).
    {
        use std::os::unix::fs::DirBuilderExt;
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o700)
            .create(dir)
            .map_err(|source| ConfigError::Io {
                path: p.clone(),
                source,
            })?;
    }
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
            StationConfig::parse("s.toml", "baud = 115200\n[timing]\noffline_ms = 5000\n").unwrap();
        assert_eq!(ok.timing.offline_ms, 5000);
        assert_eq!(ok.timing.lease_ms, 500);
        match StationConfig::parse("s.toml", "baud = 1\nbogus = 2\n").unwrap_err() {
            ConfigError::Parse { line, .. } => assert_eq!(line, 2),
            e => panic!("{e}"),
        }
    }

    /// The line and key of a range error, or a panic naming what came back.
    fn range_error(text: &str) -> (usize, String, String) {
        match StationConfig::parse("s.toml", text) {
            Err(ConfigError::Range {
                line, key, message, ..
            }) => (line, key, message),
            other => panic!("{text}: {other:?}"),
        }
    }

    #[test]
    fn timing_values_outside_their_ranges_are_refused_with_their_line() {
        // The values that hung the station (a burst of four billion frames) or made every
        // blimp unreachable (a zero deadline).
        let (line, key, msg) = range_error("baud = 9600\n[timing]\nestop_burst = 4000000000\n");
        assert_eq!((line, key.as_str()), (3, "timing.estop_burst"), "{msg}");
        assert!(msg.contains("1..=100"), "{msg}");
        let (line, key, _) = range_error("[timing]\noffline_ms = 3000\nestop_deadline_ms = 0\n");
        assert_eq!((line, key.as_str()), (3, "timing.estop_deadline_ms"));
        for bad in [
            "offline_ms = 0",
            "lease_ms = 10",
            "retry_ms = 0",
            "command_deadline_ms = 0",
            "param_timeout_ms = 0",
            "param_attempts = 0",
            "param_confirm_ms = 0",
            "series_len = 0",
            "series_len = 100000000",
            "events_len = 0",
            "stats_ms = 0",
            "link_window_ms = 999",
            "link_window_ms = 600001",
            // Renewals slower than the lease: it lapses between them.
            "lease_renew_ms = 500",
            // A backoff cap below its start.
            "retry_max_ms = 20",
        ] {
            let key = bad.split(' ').next().unwrap();
            let (line, k, msg) = range_error(&format!("[timing]\n{bad}\n"));
            assert_eq!((line, k), (2, format!("timing.{key}")), "{bad}: {msg}");
        }
        let (line, key, _) = range_error("reconnect_max_ms = 0\n");
        assert_eq!((line, key.as_str()), (1, "reconnect_max_ms"));
        // NaN is named as NaN.
        let (line, key, msg) = range_error("[airtime]\n\nthreshold = nan\n");
        assert_eq!((line, key.as_str()), (3, "airtime.threshold"));
        assert!(msg.starts_with("NaN"), "{msg}");
        let (_, key, _) = range_error("[airtime]\nrestore_below = 0.7\n");
        assert_eq!(key, "airtime.restore_below");
        // Positive control: the ends of every range load.
        let ok = StationConfig::parse(
            "s.toml",
            "reconnect_max_ms = 50\n[timing]\nestop_burst = 100\nestop_deadline_ms = 500\n\
             lease_renew_ms = 10\nlease_ms = 10000\nseries_len = 36000\nlink_window_ms = 1000\n\
             [airtime]\nthreshold = 1.0\nrestore_below = 0.0\n",
        )
        .unwrap();
        assert_eq!(ok.timing.estop_burst, 100);
        assert_eq!(ok.timing.estop_deadline_ms, 500);
        assert_eq!(Timing::default().check(), Ok(()));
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
