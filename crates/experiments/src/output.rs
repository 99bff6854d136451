//! What an experiment writes: CSV files (one row per run, one per blimp and run, one per
//! configuration), SVG figures, and a plain-text table for the terminal.
//!
//! For an output name `NAME` (`pickup`, `mapd`, `sweep`) in directory `DIR`:
//! `DIR/NAME.csv` (every run), `DIR/NAME-blimps.csv` (every blimp of every run: its funnel
//! and time shares), `DIR/NAME-cells.csv` (every configuration over its seeds),
//! `DIR/NAME.svg` (the experiment's figure) and `DIR/NAME-funnel.svg` (the funnel and the
//! time shares per configuration); a sweep adds `DIR/sweep-cell-K.svg`, the funnel of each
//! assumption cell K.

use crate::funnel::{AutonomyState, Funnel};
use crate::run::{Kind, RunResult, mapd_paper};
use crate::stats::{Cell, Spread, cells};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn share_columns(prefix: &str) -> String {
    AutonomyState::ALL
        .iter()
        .map(|s| format!("{prefix}{}", s.name()))
        .collect::<Vec<_>>()
        .join(",")
}

fn shares(f: &Funnel) -> String {
    f.shares()
        .iter()
        .map(|s| format!("{s:.4}"))
        .collect::<Vec<_>>()
        .join(",")
}

/// Header of [`runs_csv`].
pub fn runs_header() -> String {
    format!(
        "experiment,blimps,balloons,seed,duration_s,attempts,captures,deliveries,blimp_collisions,wall_collisions,wall_s,camera,wind,net_m,approaches,charges,goal_approaches,goal_charges,{}",
        share_columns("share_")
    )
}

/// One row per run: its counts, the run's funnel (all blimps summed) and the share of the
/// blimps' task time in each autonomy state.
pub fn runs_csv(results: &[RunResult]) -> String {
    let mut out = runs_header();
    out.push('\n');
    for r in results {
        let s = &r.spec;
        let f = r.funnel();
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{:.3},{},{},{},{},{},{},{},{}",
            s.kind.name(),
            s.blimps,
            s.balloons,
            s.seed,
            s.duration_s,
            r.attempts,
            r.captures,
            r.deliveries,
            r.blimp_collisions,
            r.wall_collisions,
            r.wall_s,
            s.camera.name(),
            s.assumptions.wind,
            s.assumptions.net_diameter,
            f.approaches,
            f.charges,
            f.goal_approaches,
            f.goal_charges,
            shares(&f)
        );
    }
    out
}

/// Header of [`blimps_csv`].
pub fn blimps_header() -> String {
    format!(
        "experiment,blimps,balloons,seed,wind,net_m,blimp,approaches,charges,captures,deliveries,goal_approaches,goal_charges,{}",
        share_columns("share_")
    )
}

/// One row per blimp and run: the blimp's funnel and time shares.
pub fn blimps_csv(results: &[RunResult]) -> String {
    let mut out = blimps_header();
    out.push('\n');
    for r in results {
        let s = &r.spec;
        for (i, f) in r.funnels.iter().enumerate() {
            let _ = writeln!(
                out,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                s.kind.name(),
                s.blimps,
                s.balloons,
                s.seed,
                s.assumptions.wind,
                s.assumptions.net_diameter,
                i,
                f.approaches,
                f.charges,
                f.captures,
                f.deliveries,
                f.goal_approaches,
                f.goal_charges,
                shares(f)
            );
        }
    }
    out
}

/// Header of [`cells_csv`].
pub fn cells_header() -> String {
    format!(
        "experiment,wind,net_m,blimps,balloons,runs,approaches_mean,charges_mean,captures_mean,captures_sd,deliveries_mean,deliveries_sd,attempts_mean,paper_deliveries,{}",
        share_columns("share_")
    )
}

/// One row per configuration: means (and sd) over its seeds, the paper's count where it has
/// one, the time shares over all its runs.
pub fn cells_csv(cells: &[Cell]) -> String {
    let mut out = cells_header();
    out.push('\n');
    for c in cells {
        let paper = match c.kind {
            Kind::Mapd => mapd_paper(c.blimps, c.balloons).map_or(String::new(), |p| p.to_string()),
            Kind::Pickup => String::new(),
        };
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{},{}",
            c.kind.name(),
            c.assumptions.wind,
            c.assumptions.net_diameter,
            c.blimps,
            c.balloons,
            c.captures.n,
            c.approaches.mean,
            c.charges.mean,
            c.captures.mean,
            c.captures.sd,
            c.deliveries.mean,
            c.deliveries.sd,
            c.attempts.mean,
            paper,
            shares(&c.funnel)
        );
    }
    out
}

/// Files an experiment wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct Written {
    /// Every file written, CSV first.
    pub files: Vec<PathBuf>,
    /// Per-configuration spread over seeds.
    pub cells: Vec<Cell>,
}

/// Writing the results failed.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// A file could not be written.
    #[error("writing {path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
}

fn write(path: &Path, text: &str) -> Result<(), OutputError> {
    std::fs::write(path, text).map_err(|source| OutputError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// What a set of results is, for its figures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Figure {
    /// The pickup grid: charges and captures against balloons.
    Pickup,
    /// The MAPD configurations: deliveries against the paper's.
    Mapd,
    /// A sweep over assumptions: deliveries and captures per cell, a funnel per cell.
    Sweep,
}

impl Figure {
    /// Output name.
    pub fn name(self) -> &'static str {
        match self {
            Figure::Pickup => "pickup",
            Figure::Mapd => "mapd",
            Figure::Sweep => "sweep",
        }
    }
}

/// Writes the CSV files and figures of `results` into `dir` (created if missing).
pub fn write_outputs(
    figure: Figure,
    results: &[RunResult],
    dir: &Path,
) -> Result<Written, OutputError> {
    std::fs::create_dir_all(dir).map_err(|source| OutputError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let name = figure.name();
    let cells = cells(results);
    let mut files = Vec::new();
    for (suffix, text) in [
        ("", runs_csv(results)),
        ("-blimps", blimps_csv(results)),
        ("-cells", cells_csv(&cells)),
    ] {
        let p = dir.join(format!("{name}{suffix}.csv"));
        write(&p, &text)?;
        files.push(p);
    }
    let main = dir.join(format!("{name}.svg"));
    match figure {
        Figure::Pickup => crate::plot::pickup_figure(&cells, &main)?,
        Figure::Mapd => crate::plot::mapd_figure(&cells, &main)?,
        Figure::Sweep => crate::plot::sweep_figure(&cells, &main)?,
    }
    files.push(main);
    if figure == Figure::Sweep {
        for (k, a) in crate::sweep::assumption_cells(&cells).iter().enumerate() {
            let sel: Vec<Cell> = cells
                .iter()
                .filter(|c| c.assumptions == *a)
                .copied()
                .collect();
            let p = dir.join(format!("sweep-cell-{}.svg", k + 1));
            crate::plot::funnel_figure(&format!("cell {}: {a}", k + 1), &sel, &p)?;
            files.push(p);
        }
    } else {
        let p = dir.join(format!("{name}-funnel.svg"));
        crate::plot::funnel_figure(&format!("{name}: capture funnel"), &cells, &p)?;
        files.push(p);
    }
    Ok(Written { files, cells })
}

fn spread(x: &Spread) -> String {
    format!("{:5.2} ± {:4.2} [{}–{}]", x.mean, x.sd, x.min, x.max)
}

/// A plain-text table of the configurations for a terminal: the experiment's counts
/// (mean ± sd [min–max]), the funnel's means and the time shares of search, approach and
/// charge (balloon and goal together).
pub fn summary_table(cells: &[Cell]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<6} {:<18} {:>6} {:>8} {:>5}  {:<24} {:<24} {:>6} {:>6} {:>6} {:>5}  search/approach/charge/other",
        "test",
        "assumptions",
        "blimps",
        "balloons",
        "runs",
        "captures",
        "deliveries",
        "approa",
        "charge",
        "attmpt",
        "paper"
    );
    for c in cells {
        let sh = c.shares();
        let paper = match c.kind {
            Kind::Mapd => mapd_paper(c.blimps, c.balloons).map_or("-".into(), |p| p.to_string()),
            Kind::Pickup => "-".to_string(),
        };
        let _ = writeln!(
            s,
            "{:<6} {:<18} {:>6} {:>8} {:>5}  {:<24} {:<24} {:>6.2} {:>6.2} {:>6.2} {:>5}  {:.2}/{:.2}/{:.2}/{:.2}",
            c.kind.name(),
            format!("{} {}", c.assumptions.wind, c.assumptions.net_diameter),
            c.blimps,
            c.balloons,
            c.captures.n,
            spread(&c.captures),
            spread(&c.deliveries),
            c.approaches.mean,
            c.charges.mean,
            c.attempts.mean,
            paper,
            sh[0] + sh[3],
            sh[1] + sh[4],
            sh[2] + sh[5],
            sh[6],
        );
    }
    s
}
