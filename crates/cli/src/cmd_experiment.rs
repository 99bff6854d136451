//! `mochi sim experiment pickup|mapd|sweep`: the paper's experiments on the digital twin
//! (`mochi-experiments`), many seeds spread over all cores, CSV files and SVG figures out
//! (see `docs/experiments.md`).

use anyhow::{Context, bail};
use mochi_experiments::output::{Figure, summary_table, write_outputs};
use mochi_experiments::progress::run_with_progress_bar;
use mochi_experiments::run::{DEFAULT_DURATION_S, MAPD_CONFIGS, RunSpec, mapd_grid, pickup_grid};
use mochi_experiments::sweep::{
    DEFAULT_NETS, DEFAULT_SEEDS, assumption_grid, combined_mapd, default_winds, sweep_specs,
};
use mochi_sim::CameraKind;
use mochi_sim::wind::WindModel;
use std::path::PathBuf;

/// Seeds per configuration of `pickup` and `mapd` unless told otherwise.
const EXPERIMENT_SEEDS: u64 = 3;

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
    /// Seeds per configuration (default 3; 50 for `sweep`).
    #[arg(long)]
    pub seeds: Option<u64>,
    /// First seed: runs use seeds FIRST..FIRST+N.
    #[arg(long, default_value_t = 1, value_name = "FIRST")]
    pub first_seed: u64,
    /// Simulated seconds of task per run (after boot and the mode command).
    #[arg(long, value_name = "SECONDS", default_value_t = DEFAULT_DURATION_S)]
    pub duration: f64,
    /// Worker threads (0: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Directory for the CSV files and figures (created if missing).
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
}

/// The hall of a single experiment.
#[derive(Debug, clap::Args)]
pub struct Hall {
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
    /// Pickup test: 1–4 blimps × 1–8 balloons, attempts, captures and the capture funnel.
    Pickup {
        /// Swarm sizes (comma separated).
        #[arg(long, value_delimiter = ',', default_values_t = [1usize, 2, 3, 4])]
        blimps: Vec<usize>,
        /// Balloon counts (comma separated).
        #[arg(long, value_delimiter = ',', default_values_t = [1usize, 2, 3, 4, 5, 6, 7, 8])]
        balloons: Vec<usize>,
        /// The hall.
        #[command(flatten)]
        hall: Hall,
        /// Options.
        #[command(flatten)]
        common: Common,
    },
    /// Pickup and delivery: 4 blimps/8 balloons, 4/12, 8/12, deliveries and the funnel.
    Mapd {
        /// The hall.
        #[command(flatten)]
        hall: Hall,
        /// Options.
        #[command(flatten)]
        common: Common,
    },
    /// The assumptions swept: every (wind, net) cell over the three MAPD configurations and
    /// a pickup test of 4 blimps against 1, 4 and 8 balloons.
    Sweep {
        /// Wind models of the cells (comma separated; default calm, hall:0.3, ac:0.5:0.05,
        /// ac:1:0.1, ac:2:0.2).
        #[arg(long = "wind", value_delimiter = ',', value_name = "MODELS")]
        winds: Vec<WindModel>,
        /// Net openings of the cells, m (comma separated; default 0.45, 0.6, 0.75).
        #[arg(long = "net", value_delimiter = ',', value_name = "METRES")]
        nets: Vec<f64>,
        /// Options.
        #[command(flatten)]
        common: Common,
    },
}

fn check_counts(what: &str, v: &[usize]) -> anyhow::Result<()> {
    if v.is_empty() || v.iter().any(|&n| n == 0 || n > 64) {
        bail!("--{what} must list counts between 1 and 64");
    }
    Ok(())
}

/// Runs the experiment, prints the summary table and where the files went.
pub fn run(args: ExperimentArgs) -> anyhow::Result<()> {
    let (figure, specs, common) = match args.which {
        Which::Pickup {
            blimps,
            balloons,
            hall,
            common,
        } => {
            check_counts("blimps", &blimps)?;
            check_counts("balloons", &balloons)?;
            let seeds = seeds(&common, EXPERIMENT_SEEDS)?;
            let mut s = pickup_grid(&blimps, &balloons, seeds, common.first_seed, 0.0);
            let a = crate::cmd_sim::assumptions(hall.wind, hall.net_diameter)?;
            s.iter_mut().for_each(|s| s.assumptions = a);
            (Figure::Pickup, s, common)
        }
        Which::Mapd { hall, common } => {
            let seeds = seeds(&common, EXPERIMENT_SEEDS)?;
            let mut s = mapd_grid(&MAPD_CONFIGS, seeds, common.first_seed, 0.0);
            let a = crate::cmd_sim::assumptions(hall.wind, hall.net_diameter)?;
            s.iter_mut().for_each(|s| s.assumptions = a);
            (Figure::Mapd, s, common)
        }
        Which::Sweep {
            winds,
            nets,
            common,
        } => {
            let seeds = seeds(&common, DEFAULT_SEEDS)?;
            let winds = if winds.is_empty() {
                default_winds()
            } else {
                winds
            };
            let nets = if nets.is_empty() {
                DEFAULT_NETS.to_vec()
            } else {
                nets
            };
            for &n in &nets {
                crate::cmd_sim::assumptions(WindModel::Calm, n)?;
            }
            let cells = assumption_grid(&winds, &nets);
            let s = sweep_specs(&cells, seeds, common.first_seed, 0.0);
            (Figure::Sweep, s, common)
        }
    };
    if !common.duration.is_finite() || common.duration < 0.0 {
        bail!(
            "--duration must be a non-negative number of seconds, got {}",
            common.duration
        );
    }
    let specs: Vec<RunSpec> = specs
        .into_iter()
        .map(|mut s| {
            s.duration_s = common.duration;
            s.camera = common.camera;
            s
        })
        .collect();
    let started = std::time::Instant::now();
    let (results, profile) =
        run_with_progress_bar(&specs, common.threads, figure.name(), common.profile);
    let written = write_outputs(figure, &results, &common.out)
        .with_context(|| format!("writing results to {}", common.out.display()))?;
    print!("{}", summary_table(&written.cells));
    if figure != Figure::Pickup {
        for a in mochi_experiments::sweep::assumption_cells(&written.cells) {
            if let Some((total, se)) = combined_mapd(&written.cells, &a) {
                println!(
                    "{a}: MAPD deliveries of the three configurations together {total:.2} ± {se:.2} (paper 10)"
                );
            }
        }
    }
    let sim_s: f64 = results.iter().map(|r| r.spec.duration_s).sum();
    println!(
        "{} runs, {sim_s:.0} s of task simulated in {:.1} s; wrote {}",
        results.len(),
        started.elapsed().as_secs_f64(),
        written
            .files
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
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

fn seeds(common: &Common, default: u64) -> anyhow::Result<u64> {
    let n = common.seeds.unwrap_or(default);
    if n == 0 {
        bail!("--seeds must be at least 1");
    }
    Ok(n)
}
