//! `mochi colors`: colour-family tools — train families from labelled images
//! (`mochi colors train`), write a synthesised labelled sample set (`mochi colors sample`),
//! and print a colour file (`mochi colors show`). The work is in `mochi_perception::train`.

use std::path::PathBuf;

use anyhow::Context;
use mochi_perception::config::ColorSet;
use mochi_perception::train::{self, TrainOptions};

/// Arguments of `mochi colors`.
#[derive(clap::Args, Debug)]
pub struct ColorsArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: ColorsCommand,
}

/// Subcommands of `mochi colors`.
#[derive(clap::Subcommand, Debug)]
pub enum ColorsCommand {
    /// Fit one Gaussian per colour family from labelled images, write <out-dir>/<name>.toml
    /// and report hit and false-positive rates on the held-out images.
    Train(TrainArgs),
    /// Write a synthesised, labelled balloon sample set (PNG images, masks, labels.toml).
    Sample(SampleArgs),
    /// Print the families of a colour file.
    Show {
        /// A colour file, e.g. config/colors/red.toml.
        file: PathBuf,
    },
}

/// Arguments of `mochi colors train`.
#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// Label file (format: docs/perception.md, "Colour training").
    #[arg(long)]
    pub labels: PathBuf,
    /// Name of the colour set; the output is <out-dir>/<name>.toml.
    #[arg(long)]
    pub name: String,
    /// Output directory.
    #[arg(long, default_value = "config/colors")]
    pub out_dir: PathBuf,
    /// Mahalanobis threshold written into the families.
    #[arg(long, default_value_t = 3.0)]
    pub max_distance: f32,
    /// Drop training cells with |a*| and |b*| both at most this (near-neutral highlights).
    #[arg(long, default_value_t = 5.0)]
    pub min_chroma: f32,
    /// Print the report as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `mochi colors sample`.
#[derive(clap::Args, Debug)]
pub struct SampleArgs {
    /// Directory to write into (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Number of images.
    #[arg(long, default_value_t = 12)]
    pub images: usize,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// Runs `mochi colors …`.
pub fn run(args: ColorsArgs) -> anyhow::Result<()> {
    match args.command {
        ColorsCommand::Train(a) => {
            let opts = TrainOptions {
                max_distance: a.max_distance,
                min_chroma: a.min_chroma,
                ..TrainOptions::default()
            };
            let (path, _set, report) =
                train::train_to_dir(&a.labels, &a.name, &a.out_dir, &opts)
                    .with_context(|| format!("training colour set {:?}", a.name))?;
            if a.json {
                let v = serde_json::json!({ "written": path, "report": report });
                println!("{}", serde_json::to_string_pretty(&v)?);
            } else {
                print!("{report}");
                println!("wrote {}", path.display());
            }
        }
        ColorsCommand::Sample(a) => {
            let labels = mochi_perception::synth::write_sample_set(&a.out, a.images, a.seed)
                .with_context(|| format!("writing sample set into {}", a.out.display()))?;
            println!("wrote {} images and {}", a.images, labels.display());
        }
        ColorsCommand::Show { file } => {
            let set = ColorSet::load(&file)?;
            println!("colour set {:?} ({})", set.name, file.display());
            for f in &set.families {
                let fam = f.to_family()?;
                println!(
                    "  {:<10} mu = ({:.2}, {:.2})  Sigma^-1 = [[{:.4}, {:.4}], [{:.4}, {:.4}]]  d < {}  L* in [{:.1}, {:.1}]  ({} cells)",
                    f.name,
                    f.mean[0],
                    f.mean[1],
                    fam.inv_cov[0][0],
                    fam.inv_cov[0][1],
                    fam.inv_cov[1][0],
                    fam.inv_cov[1][1],
                    f.max_distance,
                    f.l_range[0],
                    f.l_range[1],
                    f.samples
                );
            }
        }
    }
    Ok(())
}
