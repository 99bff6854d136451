//! Summaries over seeds: [`Spread`] of a count and [`Cell`], one configuration (experiment,
//! assumptions, blimps, balloons) over its seeds, with its mean funnel and time shares.

use crate::funnel::{AutonomyState, Funnel};
use crate::run::{Kind, RunResult};
use mochi_sim::scenario::Assumptions;

/// Mean and sample standard deviation, min and max of some counts.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Spread {
    /// Number of samples.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (0 for one sample).
    pub sd: f64,
    /// Smallest.
    pub min: f64,
    /// Largest.
    pub max: f64,
}

impl Spread {
    /// Of these values.
    pub fn of(v: &[f64]) -> Self {
        let n = v.len();
        if n == 0 {
            return Self::default();
        }
        let mean = v.iter().sum::<f64>() / n as f64;
        let var = if n > 1 {
            v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64
        } else {
            0.0
        };
        Self {
            n,
            mean,
            sd: var.sqrt(),
            min: v.iter().copied().fold(f64::INFINITY, f64::min),
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }

    /// Standard error of the mean (0 for fewer than two samples).
    pub fn sem(&self) -> f64 {
        if self.n > 1 {
            self.sd / (self.n as f64).sqrt()
        } else {
            0.0
        }
    }
}

/// One configuration over its seeds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cell {
    /// Experiment.
    pub kind: Kind,
    /// Wind and net.
    pub assumptions: Assumptions,
    /// Blimps.
    pub blimps: usize,
    /// Balloons.
    pub balloons: usize,
    /// The paper's attempts (charges at balloons and goals).
    pub attempts: Spread,
    /// Balloon approaches per run.
    pub approaches: Spread,
    /// Balloon charges per run.
    pub charges: Spread,
    /// Captures per run.
    pub captures: Spread,
    /// Deliveries per run.
    pub deliveries: Spread,
    /// Every run's funnel summed.
    pub funnel: Funnel,
}

impl Cell {
    /// Share of the blimps' task time in each state of [`AutonomyState::ALL`].
    pub fn shares(&self) -> [f64; 7] {
        self.funnel.shares()
    }

    /// Share of the blimps' task time in `state`.
    pub fn share(&self, state: AutonomyState) -> f64 {
        self.funnel.share(state)
    }
}

/// Groups results by (experiment, assumptions, blimps, balloons), in first-seen order.
pub fn cells(results: &[RunResult]) -> Vec<Cell> {
    let key = |r: &RunResult| {
        (
            r.spec.kind,
            r.spec.assumptions,
            r.spec.blimps,
            r.spec.balloons,
        )
    };
    let mut keys = Vec::new();
    for r in results {
        let k = key(r);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys.into_iter()
        .map(|k| {
            let sel: Vec<&RunResult> = results.iter().filter(|r| key(r) == k).collect();
            let spread = |g: &dyn Fn(&RunResult) -> u32| {
                Spread::of(&sel.iter().map(|r| f64::from(g(r))).collect::<Vec<_>>())
            };
            let mut funnel = Funnel::default();
            for r in &sel {
                funnel.add(&r.funnel());
            }
            Cell {
                kind: k.0,
                assumptions: k.1,
                blimps: k.2,
                balloons: k.3,
                attempts: spread(&|r| r.attempts),
                approaches: spread(&|r| r.funnel().approaches),
                charges: spread(&|r| r.funnel().charges),
                captures: spread(&|r| r.captures),
                deliveries: spread(&|r| r.deliveries),
                funnel,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_is_mean_sd_min_max() {
        let s = Spread::of(&[1.0, 2.0, 3.0]);
        assert_eq!((s.n, s.mean, s.min, s.max), (3, 2.0, 1.0, 3.0));
        assert!((s.sd - 1.0).abs() < 1e-12);
        assert!((s.sem() - 1.0 / 3f64.sqrt()).abs() < 1e-12);
        assert_eq!(Spread::of(&[]), Spread::default());
    }
}
