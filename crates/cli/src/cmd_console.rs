//! `mochi console`: the operator console (mochi-tui) on a running station's socket, or on an
//! embedded station with simulated blimps (`--sim N`). Logs go to a file, never the screen.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::Context;

/// Arguments of `mochi console`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ConsoleArgs {
    /// The station's socket (default: $XDG_RUNTIME_DIR/mochi/station.sock). With --sim, where
    /// the embedded station serves (default: a fresh temporary folder).
    #[arg(long, env = "MOCHI_SOCKET", value_name = "PATH")]
    pub socket: Option<PathBuf>,
    /// Start an embedded station on N simulated blimps (1-254) and open the console on it.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u8).range(1..=254))]
    pub sim: Option<u8>,
    /// With --sim: the swarm key file the twin and the embedded station use (default: a fresh
    /// random key for the run).
    #[arg(long, value_name = "FILE", requires = "sim")]
    pub key: Option<PathBuf>,
    /// With --sim: folder of the run's MCAP recording (default `recordings/`; see
    /// docs/recording.md). Replay it with `mochi replay FILE`.
    #[arg(long, value_name = "DIR", requires = "sim")]
    pub record_dir: Option<PathBuf>,
    /// With --sim: do not record the run.
    #[arg(long, conflicts_with = "record_dir")]
    pub no_record: bool,
    /// With --sim: how the simulated cameras see (geometric projection, or rendered images
    /// run through the real detectors).
    #[arg(long, value_name = "KIND", default_value = "geometric")]
    pub camera: mochi_sim::CameraKind,
    /// Log file (default: mochi-console.log in the temporary folder).
    #[arg(long, value_name = "FILE")]
    pub log: Option<PathBuf>,
    /// The name other clients see as the holder of a Manual lease (default console@HOST#PID).
    #[arg(long, value_name = "NAME")]
    pub name: Option<String>,
    /// Drive with a gamepad (Xbox wired or Bluetooth, or any pad a layout reads; on Linux
    /// through /dev/input). Problems (no pad, no permission) show on screen.
    #[arg(long)]
    pub gamepad: bool,
    /// The console's config file, with its `[gamepad]` table of layouts (default:
    /// $XDG_CONFIG_HOME/mochi/console.toml when it exists; see config/console.example.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Measure the redraw rate and CPU use on this terminal with a fake swarm of N blimps.
    #[arg(long, hide = true, value_name = "N")]
    pub bench_frames: Option<usize>,
    /// Length of the measurement, seconds.
    #[arg(long, hide = true, default_value_t = 10.0)]
    pub bench_seconds: f64,
    /// With --bench-frames: measure the grid layout instead of the table.
    #[arg(long, hide = true, requires = "bench_frames")]
    pub bench_grid: bool,
}

/// Run the console until the operator quits.
pub fn run(args: ConsoleArgs) -> anyhow::Result<()> {
    let log = args
        .log
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join("mochi-console.log"));
    init_file_log(&log)?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    rt.block_on(async move {
        if let Some(n) = args.bench_frames {
            let r = mochi_tui::bench(n, args.bench_seconds, args.bench_grid).await?;
            println!(
                "console bench: {} blimps, {:.1} s, {} frames, {:.1} frames/s, CPU {:.2} s = {:.1} % of one core, {:.1} KB/s to the terminal",
                r.blimps, r.seconds, r.frames, r.fps, r.cpu_seconds, r.cpu_percent, r.bytes_per_s / 1000.0
            );
            return Ok(());
        }
        let name = args.name.clone().unwrap_or_else(default_name);
        let mut sim = None;
        let socket = match args.sim {
            Some(n) => {
                let record = (!args.no_record).then(|| {
                    args.record_dir
                        .clone()
                        .unwrap_or_else(|| PathBuf::from(mochi_station::recorder::DEFAULT_DIR))
                });
                let key = crate::twin_station::twin_key(args.key.as_deref())?;
                let spec = crate::twin_station::TwinSpec {
                    camera: args.camera,
                    tap_frames: record.is_some(),
                    ..crate::twin_station::TwinSpec::new(n)
                };
                let s = embedded::start(&spec, &key, args.socket.as_deref(), record).await?;
                let path = s.socket.clone();
                sim = Some(s);
                path
            }
            None => args.socket.clone().unwrap_or_else(mochi_api::default_socket_path),
        };
        tracing::info!(socket = %socket.display(), %name, "console starting");
        let mut opts = mochi_tui::ConsoleOptions::new(socket, name);
        opts.gamepad = args.gamepad;
        opts.pad = pad_settings(args.config.as_deref())?;
        let console = mochi_tui::run(opts);
        tokio::pin!(console);
        let r = match &sim {
            // The twin's ground truth goes into the recording beside the console.
            Some(s) => tokio::select! {
                r = &mut console => r,
                _ = s.scene() => console.await,
            },
            None => console.await,
        };
        if let Some(s) = sim
            && let Some(status) = s.stop().await
        {
            eprintln!("{}", mochi_api::text::recording_closed(&status));
        }
        r.map_err(anyhow::Error::from)
    })
}

/// The gamepad's settings from the console config: `--config FILE` (which must exist), or
/// the default file when there is one, or the built-in layouts.
fn pad_settings(path: Option<&Path>) -> anyhow::Result<mochi_tui::gamepad::Settings> {
    let default = mochi_link::keyfile::default_path()
        .ok()
        .map(|p| p.with_file_name("console.toml"))
        .filter(|p| p.exists());
    match path.map(Path::to_path_buf).or(default) {
        Some(p) => Ok(mochi_tui::gamepad::Settings::load(&p)?),
        None => Ok(mochi_tui::gamepad::Settings::default()),
    }
}

fn default_name() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|_| "host".into());
    format!("console@{host}#{}", std::process::id())
}

/// Logs to `path` (appended), never to the terminal the console owns; `MOCHI_LOG` filters.
pub(crate) fn init_file_log(path: &Path) -> anyhow::Result<()> {
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening the log file {}", path.display()))?;
    let filter = tracing_subscriber::EnvFilter::try_from_env("MOCHI_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    // Ignore "already set": whoever set it must not write to the terminal the console owns.
    let _ = tracing_subscriber::fmt()
        .with_writer(Mutex::new(file))
        .with_ansi(false)
        .with_env_filter(filter)
        .try_init();
    Ok(())
}

/// Serve the API of an in-process `station` on `socket`, or on `station.sock` in a fresh
/// folder `mochi-<what>-<pid>` of the temporary folder (returned, to remove at the end).
pub(crate) async fn serve_embedded(
    station: &mochi_station::Station,
    socket: Option<&Path>,
    what: &str,
) -> anyhow::Result<(PathBuf, Option<PathBuf>, tokio::task::JoinHandle<()>)> {
    let (socket, dir) = match socket {
        Some(p) => (p.to_path_buf(), None),
        None => {
            let d = std::env::temp_dir().join(format!("mochi-{what}-{}", std::process::id()));
            (d.join("station.sock"), Some(d))
        }
    };
    let listener = mochi_station::socket::bind(&socket)
        .await
        .with_context(|| format!("serving the {what}'s station on {}", socket.display()))?;
    let server = mochi_station::server::serve(station.handle.clone(), listener, socket.clone());
    Ok((socket, dir, server))
}

/// An embedded station on simulated blimps, serving the API on a socket.
mod embedded {
    use std::path::{Path, PathBuf};

    use mochi_proto::auth::Key;
    use mochi_station::{Station, StationOptions};

    use crate::twin_station::{TwinSpec, TwinStation};

    /// A running embedded station.
    pub struct Embedded {
        /// Its socket.
        pub socket: PathBuf,
        station: Station,
        server: tokio::task::JoinHandle<()>,
        twin: Option<mochi_sim::stream::TwinHandle>,
        scene: Option<mochi_station::recorder::ExtraChannel>,
        dir: Option<PathBuf>,
    }

    impl Embedded {
        /// Publish the twin's ground truth into the recording until it stops (never returns
        /// when there is no recording).
        pub async fn scene(&self) {
            match (&self.twin, &self.scene) {
                (Some(t), Some(ch)) => crate::scene::run(t, ch.clone()).await,
                _ => std::future::pending().await,
            }
        }

        /// Stop it, finish its recording and remove its socket; the recording's final status.
        pub async fn stop(mut self) -> Option<mochi_api::RecordingStatus> {
            self.server.abort();
            let status = self.station.finish().await;
            if let Some(t) = self.twin.take() {
                t.stop().await;
            }
            let _ = std::fs::remove_file(&self.socket);
            if let Some(d) = self.dir {
                let _ = std::fs::remove_dir(d);
            }
            status
        }
    }

    /// Start a station on the blimps of the digital twin of `spec` ([`crate::twin_station`]):
    /// the twin's simulated dongle speaks the real serial protocol to the station's native
    /// driver over an in-memory stream, and each blimp runs the real brain on simulated
    /// physics in real time.
    pub async fn start(
        spec: &TwinSpec,
        key: &Key,
        socket: Option<&Path>,
        record: Option<PathBuf>,
    ) -> anyhow::Result<Embedded> {
        let n = spec.blimps;
        let TwinStation {
            twin,
            links,
            roster,
        } = crate::twin_station::start(spec, key, None, 1)?;
        let names: Vec<String> = roster.members.iter().map(|m| m.name.clone()).collect();
        let mut so = StationOptions::new(roster, 1);
        so.record = record.map(mochi_station::recorder::RecordConfig::in_dir);
        let station = Station::spawn_links(so, links);
        let scene = station.handle.recorder.as_ref().map(crate::scene::channel);
        // Like an operator's first command: every simulated blimp goes autonomous (it enters
        // its random walk as soon as it has calibrated and armed).
        let (notes, _) = tokio::sync::mpsc::channel(1);
        let me = station.handle.register(notes).await;
        for blimp in names {
            let h = station.handle.clone();
            tokio::spawn(async move {
                // Until the blimp has been heard and confirms (it boots for a few seconds).
                for _ in 0..60 {
                    let cmd = mochi_station::swarm::Command::SetMode {
                        blimp: blimp.clone(),
                        mode: mochi_proto::radio::Mode::Auto,
                    };
                    match h.request(me, cmd).await {
                        Ok(_) => return,
                        Err(e) => tracing::debug!(%blimp, error = ?e, "autostart: retrying"),
                    }
                    tokio::time::sleep(std::time::Duration::from_millis(500)).await;
                }
                tracing::warn!(%blimp, "autostart of a simulated blimp gave up");
            });
        }
        let (socket, dir, server) = super::serve_embedded(&station, socket, "console").await?;
        tracing::info!(socket = %socket.display(), blimps = n, "embedded station serving");
        Ok(Embedded {
            socket,
            station,
            server,
            twin: Some(twin),
            scene,
            dir,
        })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Station {
        #[command(flatten)]
        args: crate::cmd_station::StationArgs,
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn the_console_and_the_station_name_twin_blimps_alike() {
        let dir = tempfile::tempdir().unwrap();
        // `mochi console --sim 3`, as clients of its socket see it.
        let socket = dir.path().join("console.sock");
        let key = crate::twin_station::twin_key(None).unwrap();
        let spec = crate::twin_station::TwinSpec::new(3);
        let console = embedded::start(&spec, &key, Some(&socket), None)
            .await
            .unwrap();
        let (c, _n) = crate::cmd_station::connect(Some(&socket), "test")
            .await
            .unwrap();
        let listed = c
            .call::<mochi_api::methods::RosterList>(&mochi_api::methods::NoParams {})
            .await
            .unwrap();
        let console_names: Vec<String> = listed.into_iter().map(|e| e.name).collect();
        drop(c);
        console.stop().await;
        // `mochi station --sim 3` without a roster file.
        let args = Station::try_parse_from(["station", "--sim", "3"])
            .unwrap()
            .args;
        let r = mochi_station::app::resolve(
            None,
            None,
            Some(&dir.path().join("station.sock")),
            Some(&dir.path().join("state")),
        )
        .unwrap();
        assert!(r.roster.members.is_empty(), "no roster file here");
        let (twin, r2) = crate::cmd_station::sim_station(&args, &r, false).unwrap();
        twin.twin.stop().await;
        let station_names: Vec<String> = r2.roster.members.iter().map(|m| m.name.clone()).collect();
        assert_eq!(console_names, ["mochi-01", "mochi-02", "mochi-03"]);
        assert_eq!(station_names, console_names);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn station_sim_seals_with_the_key_file_given() {
        let dir = tempfile::tempdir().unwrap();
        let key = dir.path().join("swarm.key");
        mochi_link::keyfile::write(&key, &[7; 32], false).unwrap();
        let r = mochi_station::app::resolve(
            None,
            None,
            Some(&dir.path().join("station.sock")),
            Some(&dir.path().join("state")),
        )
        .unwrap();
        let key_arg = key.to_str().unwrap();
        let args = Station::try_parse_from(["station", "--sim", "2", "--key", key_arg])
            .unwrap()
            .args;
        let (twin, _) = crate::cmd_station::sim_station(&args, &r, false).unwrap();
        let used = twin.twin.twin().config().key;
        twin.twin.stop().await;
        assert_eq!(used, Some([7; 32]), "--key FILE is the twin's key");
        // Without --key: a fresh key for each run, never a fixed or zero one.
        let args = Station::try_parse_from(["station", "--sim", "2"])
            .unwrap()
            .args;
        let mut keys = Vec::new();
        for _ in 0..2 {
            let (twin, _) = crate::cmd_station::sim_station(&args, &r, false).unwrap();
            keys.push(twin.twin.twin().config().key.unwrap());
            twin.twin.stop().await;
        }
        assert_ne!(keys[0], keys[1]);
        assert!(keys.iter().all(|k| *k != [0; 32] && *k != [0x5a; 32]));
    }
}
