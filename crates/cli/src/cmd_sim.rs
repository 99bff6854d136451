//! `mochi sim`: the digital twin on pseudo-terminals, one simulated dongle per pty.

use anyhow::{Context, bail};
use mochi_sim::air::AirConfig;
use mochi_sim::pty::{PtyControl, PtyDevice, PtyServer};
use mochi_sim::scenario::Assumptions;
use mochi_sim::wind::WindModel;
use mochi_sim::{CameraKind, Twin, TwinConfig};
use std::path::PathBuf;

/// Run the digital twin and serve its simulated dongles on pseudo-terminals.
#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SimArgs {
    /// Experiments on the twin instead of serving it (`mochi sim experiment pickup|mapd|sweep`).
    #[command(subcommand)]
    pub command: Option<SimCommand>,
    /// Serve each simulated dongle on a pseudo-terminal (the only mode for now).
    #[arg(long)]
    pub pty: bool,
    /// Stable symlink to a dongle's pty (repeat: one per dongle, in order).
    #[arg(long = "link", value_name = "PATH")]
    pub links: Vec<PathBuf>,
    /// Number of simulated blimps.
    #[arg(long, default_value_t = 8)]
    pub blimps: usize,
    /// Number of simulated dongles (each on its own Wi-Fi channel).
    #[arg(long, default_value_t = 1)]
    pub dongles: usize,
    /// Probability that a receiver misses a radio frame.
    #[arg(long, default_value_t = 0.0)]
    pub loss: f64,
    /// Probability that a radio frame is delivered twice.
    #[arg(long, default_value_t = 0.0)]
    pub dup: f64,
    /// Probability that a radio frame is delayed past later ones.
    #[arg(long, default_value_t = 0.0)]
    pub reorder: f64,
    /// Seed: the same seed gives the same run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Swarm key file (default `$XDG_CONFIG_HOME/mochi/swarm.key`; created 0600 if missing).
    #[arg(long, value_name = "FILE")]
    pub key: Option<PathBuf>,
    /// Simulated seconds per real second, above 0 and at most 100.
    #[arg(long, default_value_t = 1.0, value_parser = crate::cmd_station::parse_sim_speed)]
    pub speed: f64,
    /// Blimp cameras: `geometric` (projected geometry, fast) or `rendered` (each image
    /// rasterised and run through the real mochi-perception detectors).
    #[arg(long, default_value = "geometric", value_name = "geometric|rendered")]
    pub camera: CameraKind,
    /// The hall's air: `ac[:JET[:AMBIENT]]` (the AC units' jets at JET m/s over ambient
    /// turbulence of AMBIENT m/s RMS; default 1.0 and 0.1), `hall[:RMS]` (turbulence of RMS
    /// m/s everywhere, default 0.3) or `calm`.
    #[arg(long, default_value = "ac", value_name = "MODEL")]
    pub wind: WindModel,
    /// Diameter of the blimps' net openings, m.
    #[arg(long = "net", default_value_t = mochi_sim::world::NET_DIAMETER, value_name = "METRES")]
    pub net_diameter: f64,
}

/// The hall assumptions of `--wind` and `--net`, checked.
pub fn assumptions(wind: WindModel, net_diameter: f64) -> anyhow::Result<Assumptions> {
    if !(net_diameter.is_finite() && net_diameter > 0.0 && net_diameter <= 3.0) {
        bail!("--net must be a diameter between 0 and 3 m, got {net_diameter}");
    }
    Ok(Assumptions { wind, net_diameter })
}

/// Subcommands of `mochi sim`.
#[derive(Debug, clap::Subcommand)]
pub enum SimCommand {
    /// The paper's experiments (pickup, pickup and delivery) and the sweep of the hall's
    /// assumptions over many seeds: CSV and SVG plots.
    Experiment(crate::cmd_experiment::ExperimentArgs),
}

fn print_devices(devs: &[PtyDevice]) {
    for d in devs {
        match &d.link {
            Some(l) => println!(
                "dongle {}: {} (link {})",
                d.dongle,
                d.path.display(),
                l.display()
            ),
            None => println!("dongle {}: {}", d.dongle, d.path.display()),
        }
    }
}

fn check_probability(name: &str, p: f64) -> anyhow::Result<()> {
    if !(0.0..=1.0).contains(&p) {
        bail!("--{name} must be between 0 and 1, got {p}");
    }
    Ok(())
}

/// Runs `mochi sim`.
pub fn run(args: SimArgs) -> anyhow::Result<()> {
    if let Some(SimCommand::Experiment(e)) = args.command {
        return crate::cmd_experiment::run(e);
    }
    if !args.pty {
        bail!(
            "mochi sim needs --pty (the in-process twin is reached through `--sim` of other commands)"
        );
    }
    check_probability("loss", args.loss)?;
    check_probability("dup", args.dup)?;
    check_probability("reorder", args.reorder)?;
    if args.blimps == 0 || args.blimps > 254 {
        bail!("--blimps must be 1..=254");
    }
    if args.dongles == 0 || args.dongles > 13 {
        bail!("--dongles must be 1..=13 (one Wi-Fi channel each)");
    }
    if args.links.len() > args.dongles {
        bail!(
            "{} --link paths for {} dongles",
            args.links.len(),
            args.dongles
        );
    }
    let key_path = match args.key.clone() {
        Some(p) => p,
        None => mochi_link::keyfile::default_path().context("finding the swarm key file")?,
    };
    let (key, created) =
        mochi_link::keyfile::load_or_create(&key_path).context("loading the swarm key")?;
    if created {
        println!(
            "created a new swarm key at {} (mode 0600)",
            key_path.display()
        );
    }
    let mut arena = mochi_sim::world::ArenaConfig::default();
    assumptions(args.wind, args.net_diameter)?.apply(&mut arena);
    let cfg = TwinConfig {
        arena,
        seed: args.seed,
        blimps: args.blimps,
        dongles: args.dongles,
        key: Some(key.0),
        air: AirConfig {
            loss: args.loss,
            dup: args.dup,
            reorder: args.reorder,
            ..AirConfig::default()
        },
        camera_kind: args.camera,
        ..TwinConfig::default()
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let mut server = PtyServer::new(Twin::new(cfg), &args.links)?;
        server.speed = args.speed;
        println!(
            "mochi sim: {} blimps, {} dongle(s), seed {}, {} camera, wind {}, net {} m; SIGUSR1 unplugs, Ctrl-C ends",
            args.blimps, args.dongles, args.seed, args.camera, args.wind, args.net_diameter
        );
        print_devices(&server.devices());
        let (ctl, rx) = tokio::sync::mpsc::channel(8);
        let c1 = ctl.clone();
        let mut usr1 =
            tokio::signal::unix::signal(tokio::signal::unix::SignalKind::user_defined1())?;
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
        tokio::spawn(async move {
            while usr1.recv().await.is_some() {
                println!("unplug");
                if c1.send(PtyControl::Unplug(None)).await.is_err() {
                    break;
                }
            }
        });
        tokio::spawn(async move {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term.recv() => {}
            }
            let _ = ctl.send(PtyControl::Stop).await;
        });
        let twin = server.serve(rx, print_devices).await?;
        println!(
            "mochi sim: stopped after {:.1} s simulated",
            twin.now_us() as f64 * 1e-6
        );
        Ok::<_, anyhow::Error>(())
    })
}
