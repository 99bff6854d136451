//! `mochi sim experiment pickup|mapd`: the paper's experiments on the digital twin, many
//! seeds spread over all cores, CSV and an SVG figure out (see `docs/experiments.md`).

use anyhow::{Context, bail};
use mochi_sim::CameraKind;
use mochi_sim::experiment::{
    Kind, MAPD_CONFIGS, mapd_grid, pickup_grid, run_profiled_with_progress_bar,
    run_with_progress_bar, summary_table, write_outputs,
};
use mochi_sim::wind::WindModel;
use std::path::PathBuf;

/// Run the paper's experiments on the digital twin.
#[derive(Debug, clap::Args)]
pub struct ExperimentArgs {
    /// Which experiment.
    #[command(subcommand)]
    pub which: Which,
}

/// Options every experiment takes.
#[derive(Debug, clap::Args)]
pub struct Common {
    /// Seeds per configuration (runs 1..=N).
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// First seed.
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    /// Simulated seconds of task per run (after boot and the mode command).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Worker threads (0: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Directory for `<experiment>.csv` and `<experiment>.svg`.
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    /// Blimp cameras: `geometric` (projected geometry, fast) or `rendered` (each image
    /// rasterised and run through the real mochi-perception detectors; about 20× slower).
    #[arg(long, default_value = "geometric", value_name = "geometric|rendered")]
    pub camera: CameraKind,
    /// Print where the simulation time went (world physics, air, dongles, sensors,
    /// camera/render, brains), summed over all runs.
    #[arg(long)]
    pub profile: bool,
    /// The hall's air: `ac[:JET[:AMBIENT]]` (the AC units' jets at JET m/s over ambient
    /// turbulence of AMBIENT m/s RMS; default 1.0 and 0.1), `hall[:RMS]` (turbulence of RMS
    /// m/s everywhere, default 0.3) or `calm`.
    #[arg(long, default_value = "ac", value_name = "MODEL")]
    pub wind: WindModel,
    /// Diameter of the blimps' net openings, m.
    #[arg(long = "net", default_value_t = mochi_sim::world::NET_DIAMETER, value_name = "METRES")]
    pub net_diameter: f64,
}

/// The experiments.
#[derive(Debug, clap::Subcommand)]
pub enum Which {
    /// Pickup test: 1–4 blimps × 1–8 balloons, attempts and successful pickups.
    Pickup {
        /// Swarm sizes (comma separated).
        #[arg(long, value_delimiter = ',', default_values_t = [1usize, 2, 3, 4])]
        blimps: Vec<usize>,
        /// Balloon counts (comma separated).
        #[arg(long, value_delimiter = ',', default_values_t = [1usize, 2, 3, 4, 5, 6, 7, 8])]
        balloons: Vec<usize>,
        /// Options.
        #[command(flatten)]
        common: Common,
    },
    /// Pickup and delivery: 4 blimps/8 balloons, 4/12, 8/12, five minutes each.
    Mapd {
        /// Options.
        #[command(flatten)]
        common: Common,
    },
}

/// Runs the experiment, prints the summary table and where the files went.
pub fn run(args: ExperimentArgs) -> anyhow::Result<()> {
    let (kind, mut specs, common) = match args.which {
        Which::Pickup {
            blimps,
            balloons,
            common,
        } => {
            if blimps.iter().chain(&balloons).any(|&n| n == 0 || n > 64) {
                bail!("blimp and balloon counts must be between 1 and 64");
            }
            let d = common.duration.unwrap_or(300.0);
            let s = pickup_grid(&blimps, &balloons, common.seeds, common.first_seed, d);
            (Kind::Pickup, s, common)
        }
        Which::Mapd { common } => {
            let d = common.duration.unwrap_or(300.0);
            let s = mapd_grid(&MAPD_CONFIGS, common.seeds, common.first_seed, d);
            (Kind::Mapd, s, common)
        }
    };
    if common.seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    if specs
        .iter()
        .any(|s| !s.duration_s.is_finite() || s.duration_s < 0.0)
    {
        bail!("--duration must be a non-negative number of seconds");
    }
    let assumptions = crate::cmd_sim::assumptions(common.wind, common.net_diameter)?;
    for s in &mut specs {
        s.camera = common.camera;
        s.assumptions = assumptions;
    }
    let started = std::time::Instant::now();
    let (results, profile) = if common.profile {
        let (r, p) = run_profiled_with_progress_bar(&specs, common.threads, kind.name());
        (r, Some(p))
    } else {
        (
            run_with_progress_bar(&specs, common.threads, kind.name()),
            None,
        )
    };
    let written = write_outputs(kind, &results, &common.out)
        .with_context(|| format!("writing results to {}", common.out.display()))?;
    print!("{}", summary_table(kind, &written.cells));
    let sim_s: f64 = results.iter().map(|r| r.spec.duration_s).sum();
    println!(
        "{} runs, {sim_s:.0} s of task simulated in {:.1} s; wrote {} and {}",
        results.len(),
        started.elapsed().as_secs_f64(),
        written.csv.display(),
        written.figure.display()
    );
    if let Some(p) = profile {
        print!(
            "where the time went ({} camera, all runs, one thread's view):\n{}",
            common.camera,
            p.table()
        );
    }
    Ok(())
}
