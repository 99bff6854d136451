//! Runs with an indicatif progress bar on stderr (hidden when stderr is not a terminal).

use crate::run::{RunResult, RunSpec, run_all};
use mochi_sim::twin::PhaseTimes;

/// Runs `specs` on `threads` threads (0: all cores) behind a progress bar labelled `label`;
/// with `profile`, also the phase times summed over every run.
pub fn run_with_progress_bar(
    specs: &[RunSpec],
    threads: usize,
    label: &str,
    profile: bool,
) -> (Vec<RunResult>, Option<PhaseTimes>) {
    let bar = indicatif::ProgressBar::new(specs.len() as u64);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{prefix} [{elapsed_precise}] {bar:40} {pos}/{len} runs (eta {eta})",
    ) {
        bar.set_style(style);
    }
    bar.set_prefix(label.to_string());
    let r = run_all(specs, threads, profile, &|d, _| bar.set_position(d as u64));
    bar.finish();
    let total = profile.then(|| {
        let mut total = PhaseTimes::default();
        for p in r.iter().filter_map(|x| x.1.as_ref()) {
            total.add(p);
        }
        total
    });
    (r.into_iter().map(|x| x.0).collect(), total)
}
