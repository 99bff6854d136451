//! `mochi station`: the ground station daemon in the foreground; and the helpers every
//! station client command shares (runtime, socket connection, output).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use mochi_api::Client;
use mochi_station::app;

/// Run the ground station: talk to a dongle, serve the local API.
#[derive(clap::Args, Debug)]
pub struct StationArgs {
    /// Serial port of the dongle (e.g. /dev/ttyACM0, or the twin's pty symlink).
    #[arg(long, value_name = "PATH")]
    pub port: Option<PathBuf>,
    /// Run on the digital twin with N blimps, in-process (an in-memory duplex to the twin's
    /// simulated dongle: the real serial framing and authenticated radio frames).
    #[arg(long, value_name = "N", conflicts_with = "port")]
    pub sim: Option<u8>,
    /// With --sim: simulated-time speed factor (1 = real time).
    #[arg(long, default_value_t = 1.0, requires = "sim")]
    pub speed: f64,
    /// Run on N fake blimps in-process (a protocol-exact test double without physics).
    #[arg(long, value_name = "N", conflicts_with_all = ["port", "sim"])]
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
    /// Swarm key file (default ~/.config/mochi/swarm.key; `mochi keygen` makes one).
    #[arg(long, value_name = "FILE")]
    pub key: Option<PathBuf>,
    /// State directory for the epoch and the log (default $XDG_STATE_HOME/mochi).
    #[arg(long, value_name = "DIR")]
    pub state_dir: Option<PathBuf>,
    /// Log file (default <state dir>/station.log).
    #[arg(long, value_name = "FILE")]
    pub log_file: Option<PathBuf>,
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
    println!("{}", serde_json::to_string_pretty(v)?);
    Ok(())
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
        .with(tracing_subscriber::fmt::layer().with_writer(std::io::stderr))
        .with(
            tracing_subscriber::fmt::layer()
                .with_ansi(false)
                .with_writer(std::sync::Mutex::new(f)),
        )
        .try_init()
        .ok();
    Ok(())
}

async fn shutdown_signal() {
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
    let rt = runtime()?;
    rt.block_on(async move {
        if let Some(n) = args.sim {
            // In-process only: the key never leaves this process.
            let key = [0x5a; 32];
            let mut r2 = r.clone();
            if r2.roster.members.is_empty() {
                r2.roster = fake_roster(n);
            }
            let cfg = mochi_sim::TwinConfig {
                blimps: usize::from(n),
                key: Some(key),
                swarm: r2.roster.swarm,
                ..Default::default()
            };
            let twin = mochi_sim::Twin::new(cfg);
            let mut handle = mochi_sim::stream::TwinHandle::spawn(
                twin,
                mochi_sim::stream::Pace::RealTime(args.speed),
            );
            let mut stream = handle.take_stream(0);
            let link = mochi_station::native::NativeLink::from_streams(
                format!("sim:{n}"),
                move || stream.take(),
                mochi_proto::auth::Key::new(key),
                r2.roster.swarm,
                r2.epoch,
                Default::default(),
            );
            let res = app::serve(r2, Box::new(link), shutdown_signal())
                .await
                .map_err(anyhow::Error::from);
            handle.stop().await;
            return res;
        }
        let link: Box<dyn mochi_station::Link> = match args.fake {
            Some(n) => {
                // In-process only: the key never leaves this process.
                let key = mochi_proto::auth::Key::new([0x5a; 32]);
                let (make, _swarm) = mochi_station::fake::fake_dongle_factory(
                    n,
                    key.clone(),
                    mochi_station::fake::FakeOptions::default(),
                );
                let mut r2 = r.clone();
                if r2.roster.members.is_empty() {
                    r2.roster = fake_roster(n);
                }
                let link = mochi_station::native::NativeLink::from_streams(
                    format!("fake:{n}"),
                    make,
                    key,
                    r2.roster.swarm,
                    r2.epoch,
                    Default::default(),
                );
                return app::serve(r2, Box::new(link), shutdown_signal())
                    .await
                    .map_err(anyhow::Error::from);
            }
            None if args.legacy => {
                // No key: the original protocol is not authenticated.
                let port = args.port.clone().context("--legacy needs --port")?;
                let cfg = args.legacy_config.clone().or_else(|| {
                    let p = PathBuf::from("config/legacy.toml");
                    p.exists().then_some(p)
                });
                let opts = mochi_legacy::LegacyOptions::load(cfg.as_deref(), r.roster.swarm)
                    .context("reading the legacy parameter mapping")?;
                let blimps = mochi_legacy::blimps_from_roster(&r.roster);
                Box::new(mochi_legacy::LegacyLink::serial(port, blimps, opts))
            }
            None => {
                let key = app::load_key(&r.config)?;
                Box::new(app::serial_link(&r, args.port.as_deref(), key)?)
            }
        };
        app::serve(r, link, shutdown_signal())
            .await
            .map_err(anyhow::Error::from)
    })?;
    Ok(ExitCode::SUCCESS)
}

/// A roster for `n` blimps with the MACs of the fake swarm and the twin (`02:00:00:00:00:nn`).
pub(crate) fn fake_roster(n: u8) -> mochi_station::config::Roster {
    let mut r = mochi_station::config::Roster::empty(1);
    for k in 1..=n {
        let _ = r.add(mochi_station::config::Member {
            name: format!("mochi-{k:02}"),
            id: k,
            mac: mochi_station::fake::fake_mac(k),
            channel: 1,
        });
    }
    r
}
