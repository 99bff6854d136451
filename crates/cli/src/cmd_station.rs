//! `mochi station`: the ground station daemon in the foreground; and the helpers every
//! station client command shares (runtime, socket connection, output).

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use mochi_api::Client;
use mochi_station::app;

/// Run the ground station: talk to a dongle, serve the local API.
#[derive(clap::Args, Debug)]
pub struct StationArgs {
    /// Serial port of a dongle (e.g. /dev/ttyACM0, or the twin's pty symlink). Repeat it for
    /// several dongles: each blimp is reached through the dongle on its roster channel.
    #[arg(long, value_name = "PATH")]
    pub port: Vec<PathBuf>,
    /// Run on the digital twin with N blimps (1-254), in-process (an in-memory duplex to the
    /// twin's simulated dongle: the real serial framing and authenticated radio frames).
    #[arg(long, value_name = "N", conflicts_with = "port", value_parser = clap::value_parser!(u8).range(1..=254))]
    pub sim: Option<u8>,
    /// With --sim: D simulated dongles (1-13) on channels 1, 6, 11, 2, 7, … (blimp i on the
    /// channel of dongle i mod D).
    #[arg(long, value_name = "D", default_value_t = 1, requires = "sim", value_parser = parse_dongles)]
    pub dongles: usize,
    /// With --sim: how the simulated cameras see (geometric projection, or rendered images
    /// run through the real detectors).
    #[arg(long, value_name = "KIND", default_value = "geometric")]
    pub camera: mochi_sim::CameraKind,
    /// With --sim: simulated-time speed factor, above 0 and at most 100 (1 = real time).
    #[arg(long, default_value_t = 1.0, requires = "sim", allow_hyphen_values = true, value_parser = parse_sim_speed)]
    pub speed: f64,
    /// Run on N fake blimps (1-254) in-process (a protocol-exact test double without physics).
    #[arg(long, value_name = "N", conflicts_with_all = ["port", "sim"], value_parser = clap::value_parser!(u8).range(1..=254))]
    pub fake: Option<u8>,
    /// The dongle on --port is an original MochiSwarm transceiver (BaseTranseiver sketch,
    /// 115200 baud) driving blimps with the original Arduino firmware (docs/legacy.md).
    #[arg(long, requires = "port")]
    pub legacy: bool,
    /// With --legacy: the parameter-name mapping (default config/legacy.toml, else built in).
    #[arg(long, value_name = "FILE", requires = "legacy")]
    pub legacy_config: Option<PathBuf>,
    /// API socket (default $XDG_RUNTIME_DIR/mochi/station.sock).
    #[arg(long, value_name = "PATH")]
    pub socket: Option<PathBuf>,
    /// Settings file (see config/station.example.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Roster file (default config/swarm.toml when it exists).
    #[arg(long, value_name = "FILE")]
    pub roster: Option<PathBuf>,
    /// Swarm key file (default ~/.config/mochi/swarm.key; `mochi keygen` makes one). With
    /// --sim: the twin's key (default: a fresh random key for the run).
    #[arg(long, value_name = "FILE")]
    pub key: Option<PathBuf>,
    /// State directory for the epoch and the log (default $XDG_STATE_HOME/mochi).
    #[arg(long, value_name = "DIR")]
    pub state_dir: Option<PathBuf>,
    /// Log file (default <state dir>/station.log).
    #[arg(long, value_name = "FILE")]
    pub log_file: Option<PathBuf>,
    /// Folder of the run's MCAP recording, `mochi-YYYYmmdd-HHMMSS.mcap` (default
    /// `recordings/`; see docs/recording.md).
    #[arg(long, value_name = "DIR")]
    pub record_dir: Option<PathBuf>,
    /// Do not record this run.
    #[arg(long, conflicts_with = "record_dir")]
    pub no_record: bool,
    /// Serve a recording instead of a dongle (the replay driver: pause, speed and seek
    /// through the API's `replay.*` methods; nothing is transmitted, nothing recorded).
    #[arg(long, value_name = "FILE.mcap", conflicts_with_all = ["port", "sim", "fake", "legacy"])]
    pub replay: Option<PathBuf>,
    /// With --replay: serve a damaged recording anyway (its damaged chunks skipped).
    #[arg(long, requires = "replay")]
    pub allow_damaged: bool,
    /// Serve the live view to Foxglove (its WebSocket protocol, read-only) on ADDR (default
    /// 127.0.0.1:8765): the channels and messages of the recording (docs/recording.md).
    #[arg(long, value_name = "ADDR", num_args = 0..=1,
          default_missing_value = mochi_station::foxglove::DEFAULT_ADDR)]
    pub foxglove: Option<SocketAddr>,
}

/// Fastest simulated-time factor of the twin (`--speed`). The twin is stepped every 5 ms of
/// wall time up to `elapsed × factor`: a factor beyond what the machine computes leaves a
/// growing backlog, and a step that never ends keeps the station from stopping on SIGINT.
pub const MAX_SIM_SPEED: f64 = 100.0;

/// `--speed` of the twin: a finite number above 0, at most [`MAX_SIM_SPEED`].
pub(crate) fn parse_sim_speed(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a number"))?;
    if v.is_nan() {
        return Err("NaN is not a speed".into());
    }
    if !(v > 0.0 && v <= MAX_SIM_SPEED) {
        return Err(format!(
            "{v} is not a speed: above 0 and at most {MAX_SIM_SPEED} (1 = real time)"
        ));
    }
    Ok(v)
}

/// `--dongles`: 1 to 13, one Wi-Fi channel each.
fn parse_dongles(s: &str) -> Result<usize, String> {
    let channels = mochi_station::config::CHANNELS;
    match s.trim().parse::<usize>() {
        Ok(n) if (1..=usize::from(*channels.end())).contains(&n) => Ok(n),
        _ => Err(format!(
            "{s:?} dongles: give 1 to {} (one Wi-Fi channel each)",
            channels.end()
        )),
    }
}

/// Start the live Foxglove view on `addr` and make it a sink of the recorder (`record`
/// becomes a live-only recorder when there is no file). Warns when `addr` is not loopback.
pub(crate) async fn start_foxglove(
    addr: SocketAddr,
    record: &mut Option<mochi_station::recorder::RecordConfig>,
) -> anyhow::Result<mochi_station::foxglove::FoxgloveServer> {
    use mochi_station::foxglove::{FoxgloveServer, ServerOptions};
    if !addr.ip().is_loopback() {
        let msg = format!(
            "the Foxglove view listens on {addr}, not loopback: anyone who reaches it sees the \
             swarm's telemetry, events and commands (it is read-only)"
        );
        eprintln!("warning: {msg}");
        tracing::warn!("{msg}");
    }
    let srv = FoxgloveServer::start(addr, ServerOptions::default())
        .await
        .with_context(|| format!("cannot serve the Foxglove view on {addr}"))?;
    tracing::info!(addr = %srv.local_addr(), "foxglove live view serving");
    let live = srv.live();
    *record = Some(match record.take() {
        Some(mut c) => {
            c.live = Some(live);
            c
        }
        None => mochi_station::recorder::RecordConfig::live_only(live),
    });
    Ok(srv)
}

/// A multi-threaded runtime for a command.
pub(crate) fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")
}

/// Connect to the station's socket (default path unless given).
pub(crate) async fn connect(
    socket: Option<&Path>,
    name: &str,
) -> anyhow::Result<(Client, mochi_api::Notifications)> {
    let path = socket
        .map(Path::to_path_buf)
        .unwrap_or_else(mochi_api::default_socket_path);
    let (c, n) = Client::connect(&path).await?;
    c.hello(&format!("{name}@{}", mochi_api::user_name()))
        .await?;
    Ok((c, n))
}

/// Print `v` as pretty JSON.
pub(crate) fn print_json<T: serde::Serialize>(v: &T) -> anyhow::Result<()> {
    crate::out::json(v) // quiet on a closed pipe (`| head`)
}

fn init_logs(filter: &str, file: &Path) -> anyhow::Result<()> {
    use tracing_subscriber::layer::SubscriberExt;
    use tracing_subscriber::util::SubscriberInitExt;
    if let Some(d) = file.parent() {
        std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    let f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(file)
        .with_context(|| format!("cannot open the log file {}", file.display()))?;
    let env = std::env::var("MOCHI_LOG").unwrap_or_else(|_| filter.to_string());
    let filter = tracing_subscriber::EnvFilter::try_new(&env)
        .with_context(|| format!("bad log filter {env:?}"))?;
    tracing_subscriber::registry()
        .with(filter)
        .with(
            tracing_subscriber::fmt::layer()
                // Colour only for a terminal: a pipe or a file gets plain text.
                .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
                .with_writer(std::io::stderr),
        )
        .with(
            tracing_subscriber::fmt::layer()
                .with_ansi(false)
                .with_writer(std::sync::Mutex::new(f)),
        )
        .try_init()
        .ok();
    Ok(())
}

pub(crate) async fn shutdown_signal() {
    let mut term = match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
        Ok(t) => t,
        Err(_) => {
            let _ = tokio::signal::ctrl_c().await;
            return;
        }
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = term.recv() => {}
    }
}

/// `mochi station`.
pub fn run(args: StationArgs) -> anyhow::Result<ExitCode> {
    let mut r = app::resolve(
        args.config.as_deref(),
        args.roster.as_deref(),
        args.socket.as_deref(),
        args.state_dir.as_deref(),
    )?;
    if let Some(k) = &args.key {
        r.config.key_file = Some(k.clone());
    }
    let log = args
        .log_file
        .clone()
        .or_else(|| r.config.log_file.clone())
        .unwrap_or_else(|| r.state_dir.join("station.log"));
    init_logs(r.config.log_filter.as_deref().unwrap_or("info"), &log)?;
    if let Some(file) = &args.replay {
        return crate::cmd_replay::serve_station(r, file, 1.0, args.allow_damaged, args.foxglove);
    }
    if !args.no_record {
        let dir = args
            .record_dir
            .clone()
            .unwrap_or_else(|| PathBuf::from(mochi_station::recorder::DEFAULT_DIR));
        r.record = Some(mochi_station::recorder::RecordConfig::in_dir(dir));
    }
    let tap = r.record.is_some() || args.foxglove.is_some();
    let rt = runtime()?;
    rt.block_on(async move {
        let mut r = r;
        let _foxglove = match args.foxglove {
            Some(addr) => Some(start_foxglove(addr, &mut r.record).await?),
            None => None,
        };
        if args.sim.is_some() {
            let (twin, r2) = sim_station(&args, &r, tap)?;
            let crate::twin_station::TwinStation {
                twin: handle,
                links,
                ..
            } = twin;
            // The twin's ground truth goes into the recording as a 3D scene.
            let (scene_tx, scene_rx) = tokio::sync::oneshot::channel();
            let serve = app::serve_links_with(r2, links, shutdown_signal(), move |h| {
                if let Some(rec) = &h.recorder {
                    let _ = scene_tx.send(crate::scene::channel(rec));
                }
            });
            tokio::pin!(serve);
            let scene = async {
                match scene_rx.await {
                    Ok(ch) => crate::scene::run(&handle, ch).await,
                    Err(_) => std::future::pending().await,
                }
            };
            let res = tokio::select! {
                r = &mut serve => r,
                _ = scene => serve.await,
            }
            .map_err(anyhow::Error::from);
            handle.stop().await;
            return res;
        }
        let link: Box<dyn mochi_station::Link> = match args.fake {
            Some(n) => {
                // In-process only: the key never leaves this process.
                let key = mochi_proto::auth::Key::new([0x5a; 32]);
                let (make, swarm) = mochi_station::fake::fake_dongle_factory(
                    n,
                    key.clone(),
                    mochi_station::fake::FakeOptions::default(),
                );
                let mut r2 = r.clone();
                if r2.roster.members.is_empty() {
                    r2.roster = fake_roster(&swarm);
                }
                let link = mochi_station::native::NativeLink::from_streams(
                    format!("fake:{n}"),
                    make,
                    key,
                    r2.roster.swarm,
                    r2.epoch,
                    mochi_station::native::NativeOptions {
                        tap_frames: tap,
                        ..Default::default()
                    },
                );
                return app::serve(r2, Box::new(link), shutdown_signal())
                    .await
                    .map_err(anyhow::Error::from);
            }
            None if args.legacy => {
                // No key: the original protocol is not authenticated.
                if args.port.len() > 1 {
                    anyhow::bail!("--legacy drives one original transceiver: give one --port");
                }
                let port = args
                    .port
                    .first()
                    .cloned()
                    .context("--legacy needs --port")?;
                let cfg = args.legacy_config.clone().or_else(|| {
                    let p = PathBuf::from("config/legacy.toml");
                    p.exists().then_some(p)
                });
                let opts = mochi_legacy::LegacyOptions::load(cfg.as_deref(), r.roster.swarm)
                    .context("reading the legacy parameter mapping")?;
                let blimps = mochi_legacy::blimps_from_roster(&r.roster);
                Box::new(mochi_legacy::LegacyLink::serial(port, blimps, opts))
            }
            None if args.port.len() > 1 => {
                let key = app::load_key(&r.config)?;
                let mut links: Vec<Box<dyn mochi_station::Link>> = Vec::new();
                for p in &args.port {
                    links.push(Box::new(app::serial_link(&r, Some(p), key.clone())?));
                }
                return app::serve_links(r, links, shutdown_signal())
                    .await
                    .map_err(anyhow::Error::from);
            }
            None => {
                let key = app::load_key(&r.config)?;
                Box::new(app::serial_link(
                    &r,
                    args.port.first().map(PathBuf::as_path),
                    key,
                )?)
            }
        };
        app::serve(r, link, shutdown_signal())
            .await
            .map_err(anyhow::Error::from)
    })?;
    Ok(ExitCode::SUCCESS)
}

/// The twin of `mochi station --sim N` ([`crate::twin_station`]): the key file of `--key`
/// (else a fresh key), the configured roster when it has members (else the twin's), and the
/// settings `r` with that roster.
pub(crate) fn sim_station(
    args: &StationArgs,
    r: &app::Resolved,
    tap: bool,
) -> anyhow::Result<(crate::twin_station::TwinStation, app::Resolved)> {
    let n = args.sim.context("--sim N")?;
    let key = crate::twin_station::twin_key(args.key.as_deref())?;
    let spec = crate::twin_station::TwinSpec {
        dongles: args.dongles,
        camera: args.camera,
        speed: args.speed,
        tap_frames: tap,
        ..crate::twin_station::TwinSpec::new(n)
    };
    let twin = crate::twin_station::start(&spec, &key, Some(r.roster.clone()), r.epoch)?;
    let mut r2 = r.clone();
    r2.roster = twin.roster.clone();
    Ok((twin, r2))
}

/// A roster for the fake swarm's blimps (`mochi-kk`, radio id k, the fake blimp's MAC).
fn fake_roster(swarm: &mochi_station::fake::FakeSwarm) -> mochi_station::config::Roster {
    let mut r = mochi_station::config::Roster::empty(1);
    let blimps = swarm
        .blimps
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    for (k, b) in (1u8..).zip(blimps.iter()) {
        let _ = r.add(mochi_station::config::Member {
            name: format!("mochi-{k:02}"),
            id: k,
            mac: b.mac,
            channel: 1,
        });
    }
    r
}
