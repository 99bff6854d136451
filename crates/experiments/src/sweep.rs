//! The sweep of the assumptions the paper does not measure: a **cell** is one tuple of
//! assumptions (wind model and strength, net size), run over the paper's three MAPD
//! configurations ([`MAPD_CONFIGS`]) and a reduced pickup test ([`SWEEP_PICKUP`]: 4 blimps
//! against 1, 4 and 8 balloons), every configuration over the same seeds.

use crate::run::{DEFAULT_DURATION_S, Kind, MAPD_CONFIGS, RunSpec, grid};
use crate::stats::Cell;
use mochi_sim::scenario::Assumptions;
use mochi_sim::wind::WindModel;

/// The reduced pickup test of a sweep cell (blimps, balloons).
pub const SWEEP_PICKUP: [(usize, usize); 3] = [(4, 1), (4, 4), (4, 8)];

/// Seeds per configuration of a sweep unless told otherwise.
pub const DEFAULT_SEEDS: u64 = 50;

/// The wind models of the default sweep: still air, hall-wide turbulence, the AC units' jets
/// at half, the default and twice their strength.
pub fn default_winds() -> Vec<WindModel> {
    vec![
        WindModel::Calm,
        WindModel::Hall { rms: 0.3 },
        WindModel::Ac {
            jet: 0.5,
            ambient: 0.05,
        },
        WindModel::default(),
        WindModel::Ac {
            jet: 2.0,
            ambient: 0.2,
        },
    ]
}

/// The net openings of the default sweep, m.
pub const DEFAULT_NETS: [f64; 3] = [0.45, 0.6, 0.75];

/// Every (wind, net) tuple, winds outermost.
pub fn assumption_grid(winds: &[WindModel], nets: &[f64]) -> Vec<Assumptions> {
    winds
        .iter()
        .flat_map(|&wind| {
            nets.iter()
                .map(move |&net_diameter| Assumptions { wind, net_diameter })
        })
        .collect()
}

/// The runs of a sweep: for each cell, the MAPD configurations then the reduced pickup test,
/// `seeds` seeds from `first_seed` each, `duration_s` of task.
pub fn sweep_specs(
    cells: &[Assumptions],
    seeds: u64,
    first_seed: u64,
    duration_s: f64,
) -> Vec<RunSpec> {
    let mut v = Vec::new();
    for a in cells {
        for mut s in grid(Kind::Mapd, &MAPD_CONFIGS, seeds, first_seed, duration_s)
            .into_iter()
            .chain(grid(
                Kind::Pickup,
                &SWEEP_PICKUP,
                seeds,
                first_seed,
                duration_s,
            ))
        {
            s.assumptions = *a;
            v.push(s);
        }
    }
    v
}

/// The default sweep's runs.
pub fn default_sweep(seeds: u64, first_seed: u64) -> Vec<RunSpec> {
    sweep_specs(
        &assumption_grid(&default_winds(), &DEFAULT_NETS),
        seeds,
        first_seed,
        DEFAULT_DURATION_S,
    )
}

/// The distinct assumption tuples of `cells`, in first-seen order: the sweep's cells.
pub fn assumption_cells(cells: &[Cell]) -> Vec<Assumptions> {
    let mut v: Vec<Assumptions> = Vec::new();
    for c in cells {
        if !v.contains(&c.assumptions) {
            v.push(c.assumptions);
        }
    }
    v
}

/// The combined MAPD total of an assumption cell: the sum over the paper's three
/// configurations of the mean deliveries, with the standard error of that sum (the
/// configurations are independent runs). `None` unless all three are in `cells`.
pub fn combined_mapd(cells: &[Cell], assumptions: &Assumptions) -> Option<(f64, f64)> {
    let mut total = 0.0;
    let mut var = 0.0;
    for &(b, n) in &MAPD_CONFIGS {
        let c = cells.iter().find(|c| {
            c.kind == Kind::Mapd
                && c.assumptions == *assumptions
                && c.blimps == b
                && c.balloons == n
        })?;
        total += c.deliveries.mean;
        var += c.deliveries.sem().powi(2);
    }
    Some((total, var.sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sweep_runs_every_configuration_of_every_cell_over_the_same_seeds() {
        let cells = assumption_grid(&[WindModel::Calm, WindModel::default()], &[0.5, 0.6]);
        assert_eq!(cells.len(), 4);
        let specs = sweep_specs(&cells, 2, 7, 60.0);
        assert_eq!(specs.len(), 4 * 6 * 2);
        for a in &cells {
            let mine: Vec<&RunSpec> = specs.iter().filter(|s| s.assumptions == *a).collect();
            assert_eq!(mine.len(), 12);
            let mapd: Vec<(usize, usize)> = mine
                .iter()
                .filter(|s| s.kind == Kind::Mapd && s.seed == 7)
                .map(|s| (s.blimps, s.balloons))
                .collect();
            assert_eq!(mapd, MAPD_CONFIGS);
            let pickup: Vec<(usize, usize)> = mine
                .iter()
                .filter(|s| s.kind == Kind::Pickup && s.seed == 8)
                .map(|s| (s.blimps, s.balloons))
                .collect();
            assert_eq!(pickup, SWEEP_PICKUP);
        }
        assert_eq!(default_sweep(DEFAULT_SEEDS, 1).len(), 15 * 6 * 50);
    }
}
