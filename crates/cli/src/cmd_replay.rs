//! `mochi replay FILE.mcap`: a recording served by an in-process station on the replay
//! driver, with the console on it; `mochi export FILE.mcap --csv DIR`: the recording as CSV
//! files; and `mochi station --replay FILE.mcap` (the replay served on the API socket only).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use mochi_record::read::{Damage, Recording};
use mochi_station::replay::{MAX_SPEED, MIN_SPEED, ReplayLink, ReplayOptions};
use mochi_station::{Station, StationOptions, app};

/// Replay a recording in the console (pause, speed, seek); nothing is ever transmitted.
#[derive(clap::Args, Debug, Clone)]
pub struct ReplayArgs {
    /// The recording: an MCAP file written by `mochi station` (a file whose writer was killed
    /// replays up to its last complete chunk).
    #[arg(value_name = "FILE.mcap")]
    pub file: PathBuf,
    /// Speed factor, 0.1 to 64 (1 = the recorded pace).
    #[arg(long, default_value_t = 1.0, value_parser = parse_speed)]
    pub speed: f32,
    /// Start paused.
    #[arg(long)]
    pub paused: bool,
    /// Where the in-process station serves its API (default: a fresh temporary folder), so
    /// other clients (`mochi blimp status`, scripts) can watch the replay too.
    #[arg(long, value_name = "PATH")]
    pub socket: Option<PathBuf>,
    /// Log file (default: mochi-replay.log in the temporary folder).
    #[arg(long, value_name = "FILE")]
    pub log: Option<PathBuf>,
    /// No console: print the replay's position and the swarm once a second on stdout, and
    /// exit at the end of the recording.
    #[arg(long)]
    pub print: bool,
    /// Replay a damaged recording anyway (its damaged chunks skipped); without it a damaged
    /// recording is listed and refused.
    #[arg(long)]
    pub allow_damaged: bool,
    /// Serve the replay to Foxglove (WebSocket, read-only) on ADDR (default 127.0.0.1:8765),
    /// at the replay's speed, following pause and seek.
    #[arg(long, value_name = "ADDR", num_args = 0..=1,
          default_missing_value = mochi_station::foxglove::DEFAULT_ADDR)]
    pub foxglove: Option<std::net::SocketAddr>,
}

/// Export a recording as CSV: one file per blimp and channel.
#[derive(clap::Args, Debug, Clone)]
pub struct ExportArgs {
    /// The recording (MCAP).
    #[arg(value_name = "FILE.mcap")]
    pub file: PathBuf,
    /// Folder of the CSV files (`<blimp>_<channel>.csv`; created if missing).
    #[arg(long, value_name = "DIR")]
    pub csv: PathBuf,
    /// No progress on stderr.
    #[arg(long, short)]
    pub quiet: bool,
    /// Exit 0 even when damaged chunks were skipped (their rows are missing).
    #[arg(long)]
    pub allow_damaged: bool,
}

/// Reports each damaged part of `file` on stderr, prefixed by `who`; `Err` when some were
/// found and `allow` is not set.
fn judge_damage(who: &str, file: &Path, damage: &[Damage], allow: bool) -> anyhow::Result<()> {
    for d in damage {
        eprintln!("{who}: {}: damaged, skipped: {d}", file.display());
    }
    if damage.is_empty() || allow {
        return Ok(());
    }
    anyhow::bail!(
        "{}: {} damaged part(s), their messages lost (pass --allow-damaged to accept)",
        file.display(),
        damage.len()
    )
}

/// Reads all of `file` once and judges its damage (replays look before they start).
fn check_recording(file: &Path, allow: bool) -> anyhow::Result<()> {
    let mut rec = Recording::open(file).context("cannot replay")?;
    let damage = rec.check().context("cannot replay")?.to_vec();
    judge_damage("replay", file, &damage, allow)
}

fn parse_speed(s: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|_| format!("{s:?} is not a number"))?;
    if (MIN_SPEED..=MAX_SPEED).contains(&v) {
        Ok(v)
    } else {
        Err(format!("speed {v} is outside {MIN_SPEED}..={MAX_SPEED}"))
    }
}

fn open(file: &Path, speed: f32, paused: bool) -> anyhow::Result<ReplayLink> {
    let opts = ReplayOptions {
        speed,
        paused,
        ..Default::default()
    };
    ReplayLink::open(file, opts).context("cannot replay")
}

/// `mochi replay`.
pub fn run_replay(args: ReplayArgs) -> anyhow::Result<()> {
    // Open first: a bad file is reported before anything takes the terminal.
    check_recording(&args.file, args.allow_damaged)?;
    let link = open(&args.file, args.speed, args.paused)?;
    let log = args
        .log
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join("mochi-replay.log"));
    crate::cmd_console::init_file_log(&log)?;
    let rt = crate::cmd_station::runtime()?;
    rt.block_on(async move {
        let roster = link
            .roster()
            .unwrap_or_else(|| mochi_station::config::Roster::empty(1));
        let status = link.status();
        let mut opts = StationOptions::new(roster, 1);
        let _foxglove = match args.foxglove {
            Some(addr) => Some(crate::cmd_station::start_foxglove(addr, &mut opts.record).await?),
            None => None,
        };
        let station = Station::spawn_replay(opts, link);
        let (socket, dir, srv) =
            crate::cmd_console::serve_embedded(&station, args.socket.as_deref(), "replay").await?;
        tracing::info!(file = %status.file, socket = %socket.display(), "replay serving");
        let res = if args.print {
            print_until_end(&station).await
        } else {
            let opts = mochi_tui::ConsoleOptions::new(
                socket.clone(),
                format!("replay@{}", std::process::id()),
            );
            mochi_tui::run(opts).await.map_err(anyhow::Error::from)
        };
        srv.abort();
        station.shutdown();
        let _ = std::fs::remove_file(&socket);
        if let Some(d) = dir {
            let _ = std::fs::remove_dir(d);
        }
        res
    })
}

/// One line a second: position, blimps online and their modes; returns at the end.
async fn print_until_end(station: &Station) -> anyhow::Result<()> {
    let ctl = station
        .handle
        .replay
        .clone()
        .context("the station has no replay")?;
    let s = ctl.status();
    println!(
        "replay {}: {:.1} s{}, speed {}x",
        s.file,
        s.duration_ms as f64 / 1000.0,
        if s.indexed {
            ""
        } else {
            " (never finished: index from a linear scan)"
        },
        s.speed
    );
    let _watch = station.handle.watch();
    loop {
        tokio::time::sleep(Duration::from_millis(1000)).await;
        let snap = station.handle.latest();
        let st = ctl.status();
        let modes: Vec<String> = snap
            .blimps
            .iter()
            .map(|b| {
                format!(
                    "{}={}",
                    b.name.clone().unwrap_or_else(|| b.mac.clone()),
                    b.mode.map(|m| m.as_str()).unwrap_or("-")
                )
            })
            .collect();
        let online = snap.blimps.iter().filter(|b| b.online).count();
        println!(
            "t={:.1}s online={online} {}",
            st.position_ms as f64 / 1000.0,
            modes.join(" ")
        );
        if st.ended {
            println!("end of the recording");
            return Ok(());
        }
    }
}

/// `mochi station --replay FILE`: the replay served on the API socket (and with `foxglove`
/// to Foxglove) until SIGINT/SIGTERM (never recorded again).
pub fn serve_station(
    mut r: app::Resolved,
    file: &Path,
    speed: f32,
    allow_damaged: bool,
    foxglove: Option<std::net::SocketAddr>,
) -> anyhow::Result<ExitCode> {
    check_recording(file, allow_damaged)?;
    let link = open(file, speed, false)?;
    if let Some(roster) = link.roster() {
        r.roster = roster;
    }
    r.roster_path = None;
    r.record = None;
    let rt = crate::cmd_station::runtime()?;
    rt.block_on(async move {
        let _foxglove = match foxglove {
            Some(addr) => Some(crate::cmd_station::start_foxglove(addr, &mut r.record).await?),
            None => None,
        };
        app::serve_replay(r, link, crate::cmd_station::shutdown_signal())
            .await
            .map_err(anyhow::Error::from)
    })?;
    Ok(ExitCode::SUCCESS)
}

/// `mochi export`.
pub fn run_export(args: ExportArgs) -> anyhow::Result<()> {
    let quiet = args.quiet;
    let mut last = std::time::Instant::now();
    let mut progress = |p: mochi_record::export::Progress| {
        if quiet || last.elapsed() < Duration::from_millis(500) {
            return;
        }
        last = std::time::Instant::now();
        let pct = if p.total_ns == 0 {
            100.0
        } else {
            p.done_ns as f64 * 100.0 / p.total_ns as f64
        };
        let what = if p.pass == 1 { "columns" } else { "rows" };
        eprintln!("export: {what} {pct:.0} %");
    };
    let r = mochi_record::export::export_csv(&args.file, &args.csv, &mut progress)
        .context("cannot export")?;
    if let Some(why) = &r.torn {
        eprintln!(
            "export: the recording was never finished ({why}); exported up to its last complete chunk"
        );
    }
    for f in &r.files {
        println!("{}\t{} rows", f.path.display(), f.rows);
    }
    if r.skipped > 0 {
        eprintln!(
            "export: {} messages were not valid JSON and were skipped",
            r.skipped
        );
    }
    if r.files.is_empty() {
        eprintln!(
            "export: no per-blimp JSON channels in {}",
            args.file.display()
        );
    }
    judge_damage("export", &args.file, &r.damaged, args.allow_damaged)
}
