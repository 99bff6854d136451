//! Running a whole station: settings → roster, epoch, key, link, API socket, until shutdown.
//! `mochi station` is a thin wrapper around [`serve`].

use std::future::Future;
use std::path::{Path, PathBuf};

use mochi_proto::auth::Key;

use crate::config::{ConfigError, Roster, StationConfig, default_state_dir, next_epoch};
use crate::link::Link;
use crate::native::{NativeLink, NativeOptions};
use crate::recorder::RecordConfig;
use crate::server;
use crate::socket::{self, BindError};
use crate::station::{Station, StationOptions};

/// Errors starting a station.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    /// A settings or roster file is wrong.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The key file is missing or wrong.
    #[error("swarm key: {0} (create one with `mochi keygen`)")]
    Key(String),
    /// The API socket could not be served.
    #[error(transparent)]
    Serve(#[from] BindError),
    /// Nothing to talk to.
    #[error("no dongle: pass --port PATH (or --sim N), or set `port` in the settings file")]
    NoPort,
}

/// Everything resolved for a run.
#[derive(Debug, Clone)]
pub struct Resolved {
    /// Settings.
    pub config: StationConfig,
    /// Roster.
    pub roster: Roster,
    /// Roster file (saved on `roster.add`).
    pub roster_path: Option<PathBuf>,
    /// Socket path.
    pub socket: PathBuf,
    /// State dir.
    pub state_dir: PathBuf,
    /// The epoch of this run (bumped and persisted).
    pub epoch: u32,
    /// Record the run (`None`: no recording; `mochi station` records unless `--no-record`).
    pub record: Option<RecordConfig>,
}

/// Read the settings, the roster, bump the epoch. `roster_override`/`socket_override` come
/// from the command line.
pub fn resolve(
    config_path: Option<&Path>,
    roster_override: Option<&Path>,
    socket_override: Option<&Path>,
    state_override: Option<&Path>,
) -> Result<Resolved, AppError> {
    let config = match config_path {
        Some(p) => StationConfig::load(p)?,
        None => StationConfig::default(),
    };
    let roster_path = roster_override
        .map(Path::to_path_buf)
        .or_else(|| config.roster.clone())
        .or_else(|| Some(PathBuf::from("config/swarm.toml")).filter(|p| p.exists()));
    let roster = match &roster_path {
        Some(p) => Roster::load(p).map_err(ConfigError::from)?,
        None => Roster::empty(1),
    };
    let socket = socket_override
        .map(Path::to_path_buf)
        .or_else(|| config.socket.clone())
        .unwrap_or_else(mochi_api::default_socket_path);
    let state_dir = state_override
        .map(Path::to_path_buf)
        .or_else(|| config.state_dir.clone())
        .unwrap_or_else(default_state_dir);
    let epoch = next_epoch(&state_dir)?;
    Ok(Resolved {
        config,
        roster,
        roster_path,
        socket,
        state_dir,
        epoch,
        record: None,
    })
}

/// Load the swarm key from the settings' `key_file` or the default path.
pub fn load_key(config: &StationConfig) -> Result<Key, AppError> {
    let path = match &config.key_file {
        Some(p) => p.clone(),
        None => mochi_link::keyfile::default_path().map_err(|e| AppError::Key(e.to_string()))?,
    };
    mochi_link::keyfile::load(&path).map_err(|e| AppError::Key(format!("{}: {e}", path.display())))
}

/// The native driver on a serial port from the settings or the command line.
pub fn serial_link(r: &Resolved, port: Option<&Path>, key: Key) -> Result<NativeLink, AppError> {
    let port = port
        .map(Path::to_path_buf)
        .or_else(|| r.config.port.clone())
        .ok_or(AppError::NoPort)?;
    let baud = r.config.baud.unwrap_or(mochi_link::DEFAULT_BAUD);
    let mut opts = NativeOptions::default();
    if let Some(ms) = r.config.reconnect_max_ms {
        opts.backoff_max = std::time::Duration::from_millis(ms);
    }
    opts.stats_every = std::time::Duration::from_millis(r.config.timing.stats_ms.max(100));
    opts.tap_frames = r.record.is_some();
    // A blimp reboot starts a new station epoch, persisted beside this run's (so it can never
    // go below a stored value): see docs/protocol.md, "Residual risks".
    Ok(
        NativeLink::serial(port, baud, key, r.roster.swarm, r.epoch, opts)
            .with_epoch_dir(r.state_dir.clone()),
    )
}

/// Serve the API on `r.socket` with `link` until `shutdown` resolves.
pub async fn serve(
    r: Resolved,
    link: Box<dyn Link>,
    shutdown: impl Future<Output = ()>,
) -> Result<(), AppError> {
    serve_links(r, vec![link], shutdown).await
}

/// Serve the API on `r.socket` with several links (dongles) until `shutdown` resolves.
pub async fn serve_links(
    r: Resolved,
    links: Vec<Box<dyn Link>>,
    shutdown: impl Future<Output = ()>,
) -> Result<(), AppError> {
    serve_links_with(r, links, shutdown, |_| {}).await
}

/// [`serve_links`], calling `on_start` with the running station's handle first (an embedder
/// adds its own recording channels there: `handle.recorder`). On shutdown the recording is
/// finished (summary written) before this returns.
pub async fn serve_links_with(
    r: Resolved,
    links: Vec<Box<dyn Link>>,
    shutdown: impl Future<Output = ()>,
    on_start: impl FnOnce(&crate::StationHandle),
) -> Result<(), AppError> {
    let station = Station::spawn_links(options(&r), links);
    serve_station(r, station, shutdown, on_start).await
}

/// Serve the API on `r.socket` with a replay driver (its controls serve `replay.*`) until
/// `shutdown` resolves.
pub async fn serve_replay(
    r: Resolved,
    link: crate::replay::ReplayLink,
    shutdown: impl Future<Output = ()>,
) -> Result<(), AppError> {
    let station = Station::spawn_replay(options(&r), link);
    serve_station(r, station, shutdown, |_| {}).await
}

/// The station's options out of the resolved settings.
fn options(r: &Resolved) -> StationOptions {
    let mut opts = StationOptions::new(r.roster.clone(), r.epoch);
    opts.roster_path = r.roster_path.clone();
    opts.timing = r.config.timing.clone();
    opts.airtime = r.config.airtime;
    opts.record = r.record.clone();
    opts
}

async fn serve_station(
    r: Resolved,
    station: Station,
    shutdown: impl Future<Output = ()>,
    on_start: impl FnOnce(&crate::StationHandle),
) -> Result<(), AppError> {
    on_start(&station.handle);
    let listener = socket::bind(&r.socket).await?;
    tracing::info!(socket = %r.socket.display(), epoch = r.epoch, blimps = r.roster.members.len(), "station serving");
    let srv = server::serve(station.handle.clone(), listener, r.socket.clone());
    shutdown.await;
    tracing::info!("station shutting down");
    srv.abort();
    if let Some(st) = station.finish().await {
        tracing::info!(path = %st.path, bytes = st.bytes, messages = st.messages, state = %st.state, "recording closed");
        // For the operator at the terminal, as `mochi console --sim` prints it.
        eprintln!("{}", mochi_api::text::recording_closed(&st));
    }
    let _ = std::fs::remove_file(&r.socket);
    Ok(())
}
