//! The capture funnel against the run's own events: a pickup run and a MAPD run are watched
//! from outside (the twin's events and every brain's flight state after each step), the
//! watcher counts captures, deliveries, approaches, charges and time per flight state on its
//! own, and the run's funnel must agree blimp by blimp; the CSV rows must add up to the run.
#![allow(clippy::unwrap_used)]

use mochi_experiments::funnel::AutonomyState;
use mochi_experiments::output::{blimps_csv, runs_csv};
use mochi_experiments::run::{Kind, RunSpec, run_one_observed};
use mochi_proto::radio::FlightState;
use mochi_sim::CameraKind;
use mochi_sim::scenario::Assumptions;
use mochi_sim::twin::{STEP_US, TwinEvent};
use mochi_sim::world::Event;

#[derive(Default, Clone, Debug, PartialEq)]
struct Seen {
    captures: u32,
    deliveries: u32,
    /// Entries into MoveToGoal / PassThroughGoal, whatever the target.
    approaches: u32,
    charges: u32,
    /// Steps in RandomWalk, MoveToGoal, PassThroughGoal, anything else.
    steps: [u64; 4],
}

fn watch(kind: Kind, blimps: usize, balloons: usize, seed: u64, duration_s: f64) {
    let spec = RunSpec {
        kind,
        blimps,
        balloons,
        seed,
        duration_s,
        camera: CameraKind::Geometric,
        assumptions: Assumptions::default(),
    };
    let mut seen = vec![Seen::default(); blimps];
    let mut prev: Option<Vec<FlightState>> = None;
    let (r, _) = run_one_observed(&spec, false, &mut |t, events| {
        let now: Vec<FlightState> = t.blimps().iter().map(|b| b.brain.flight_state()).collect();
        // The first call is the task's start: the states to count entries from.
        let Some(before) = prev.replace(now.clone()) else {
            return;
        };
        for (i, (&s, &p)) in now.iter().zip(&before).enumerate() {
            let w = &mut seen[i];
            if s != p && s == FlightState::MoveToGoal {
                w.approaches += 1;
            }
            if s != p && s == FlightState::PassThroughGoal {
                w.charges += 1;
            }
            let k = match s {
                FlightState::RandomWalk => 0,
                FlightState::MoveToGoal => 1,
                FlightState::PassThroughGoal => 2,
                _ => 3,
            };
            w.steps[k] += 1;
        }
        for e in events {
            match e {
                TwinEvent::World(Event::Capture { blimp, .. }) => seen[*blimp].captures += 1,
                TwinEvent::World(Event::Delivery { blimp, .. }) => seen[*blimp].deliveries += 1,
                _ => {}
            }
        }
    });
    assert_eq!(r.funnels.len(), blimps);
    let dt = STEP_US as f64 * 1e-6;
    for (i, (f, w)) in r.funnels.iter().zip(&seen).enumerate() {
        assert_eq!(f.captures, w.captures, "blimp {i} captures");
        assert_eq!(f.deliveries, w.deliveries, "blimp {i} deliveries");
        assert_eq!(
            f.approaches + f.goal_approaches,
            w.approaches,
            "blimp {i} approaches"
        );
        assert_eq!(f.charges + f.goal_charges, w.charges, "blimp {i} charges");
        let t = &f.time_s;
        use AutonomyState::*;
        let pairs = [
            (
                t[SearchBalloon as usize] + t[SearchGoal as usize],
                w.steps[0],
            ),
            (
                t[ApproachBalloon as usize] + t[ApproachGoal as usize],
                w.steps[1],
            ),
            (
                t[ChargeBalloon as usize] + t[ChargeGoal as usize],
                w.steps[2],
            ),
            (t[Other as usize], w.steps[3]),
        ];
        for (k, (secs, steps)) in pairs.iter().enumerate() {
            assert!(
                (secs - *steps as f64 * dt).abs() < 1e-6,
                "blimp {i} state {k}: {secs} s against {steps} steps"
            );
        }
        assert!(
            (f.total_s() - duration_s).abs() < 2.0 * dt,
            "{}",
            f.total_s()
        );
        assert!((f.shares().iter().sum::<f64>() - 1.0).abs() < 1e-9);
    }
    // The run's totals are its blimps' sums, and the world's own counts.
    let total = r.funnel();
    assert_eq!(total.captures, r.captures);
    assert_eq!(total.deliveries, r.deliveries);
    assert_eq!(total.charges + total.goal_charges, r.attempts);
    // Not vacuous: the run got through its funnel.
    assert!(
        total.approaches > 0 && total.charges > 0 && total.captures > 0,
        "{total:?}"
    );
    if kind == Kind::Pickup {
        assert_eq!(
            total.goal_approaches + total.goal_charges,
            0,
            "AutoBalloon never seeks a goal"
        );
        assert_eq!(total.deliveries, 0);
    }
    // The CSV files say the same: the per-blimp rows add up to the run's row.
    let runs = runs_csv(std::slice::from_ref(&r));
    let blimp_rows = blimps_csv(std::slice::from_ref(&r));
    let header: Vec<&str> = runs.lines().next().unwrap_or_default().split(',').collect();
    let row: Vec<&str> = runs.lines().nth(1).unwrap_or_default().split(',').collect();
    let col = |name: &str| {
        let j = header.iter().position(|h| *h == name).unwrap();
        row[j].parse::<u32>().unwrap()
    };
    let bh: Vec<&str> = blimp_rows
        .lines()
        .next()
        .unwrap_or_default()
        .split(',')
        .collect();
    let sum = |name: &str| -> u32 {
        let j = bh.iter().position(|h| *h == name).unwrap();
        blimp_rows
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(j).unwrap().parse::<u32>().unwrap())
            .sum()
    };
    assert_eq!(blimp_rows.lines().count(), 1 + blimps);
    for name in ["approaches", "charges", "captures", "deliveries"] {
        assert_eq!(sum(name), col(name), "{name}");
    }
}

#[test]
fn the_pickup_funnel_matches_the_runs_events() {
    watch(Kind::Pickup, 4, 8, 2, 120.0);
}

#[test]
fn the_mapd_funnel_matches_the_runs_events() {
    watch(Kind::Mapd, 4, 8, 2, 150.0);
}
