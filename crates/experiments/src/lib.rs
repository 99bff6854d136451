//! # mochi-experiments — the paper's experiments on the digital twin
//!
//! The **pickup test** and the **pickup-and-delivery (MAPD) test** of the MochiSwarm paper,
//! run on `mochi-sim`'s twin with the real brains, over many seeds and every core: the
//! runner ([`run`]), the capture funnel every run keeps ([`funnel`]: approaches → charges →
//! captures → deliveries per blimp, and the share of time in each autonomy state), the
//! sweep over the hall's assumptions ([`sweep`]), summaries over seeds ([`stats`]), CSV files
//! and tables ([`output`]), SVG figures ([`plot`], plotters) and progress bars
//! ([`progress`], indicatif). `mochi sim experiment pickup|mapd|sweep` is its command line;
//! `docs/experiments.md` has the results.
//!
//! May depend on: mochi-sim (the twin and its scenario builder), mochi-blimp (the brain's
//! autonomy states), mochi-proto, nalgebra, plotters, indicatif, thiserror. Nothing in the
//! station, the console or the CLI.

pub mod funnel;
pub mod output;
pub mod plot;
pub mod progress;
pub mod run;
pub mod stats;
pub mod sweep;

pub use funnel::{AutonomyState, Funnel};
pub use run::{Kind, RunResult, RunSpec};
pub use stats::{Cell, Spread};
