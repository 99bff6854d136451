//! One experiment run and many: the paper's **pickup test** (blimps in `AutoBalloon` against
//! tethered balloons; charges and captures) and its **pickup-and-delivery (MAPD) test**
//! (blimps in `Auto`; deliveries), with the paper's human operator played on the ground truth.
//!
//! Each run builds a twin with [`mochi_sim::scenario`], lets the real brains boot and arm,
//! sends them a sealed `SetMode` through the simulated dongle as a station would, and then
//! steps the twin for the task's duration:
//!
//! * pickup: after a capture the balloon is taken out of the net and is back at its weight
//!   after the arena's respawn delay, and the blimp is redeployed at rest at a random free
//!   spot of the central 10 × 10 m;
//! * MAPD: after a delivery the balloon is back at its weight after the respawn delay and the
//!   blimp is put back on the ground at a random free spot of the central 10 × 10 m.
//!
//! Every step feeds the [`FunnelTracker`]. Runs are independent and deterministic by seed;
//! [`run_all`] spreads them over threads.

use crate::funnel::{AutonomyState, Funnel, FunnelTracker};
use mochi_proto::radio::{FlightState, Mode};
use mochi_sim::camera::CameraKind;
use mochi_sim::physics::BlimpState;
use mochi_sim::rng::{Rng, RngExt, stream};
use mochi_sim::scenario::{Assumptions, experiment_twin_under, start};
use mochi_sim::twin::{PhaseTimes, STEP_US, Twin, TwinEvent};
use mochi_sim::world::Event;
use nalgebra::Vector3;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Which experiment.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Kind {
    /// Pickup test: `AutoBalloon`, charges and captures.
    Pickup,
    /// Pickup and delivery: `Auto`, deliveries.
    Mapd,
}

impl Kind {
    /// Short name (`pickup`, `mapd`).
    pub fn name(self) -> &'static str {
        match self {
            Kind::Pickup => "pickup",
            Kind::Mapd => "mapd",
        }
    }

    /// The mode the blimps are sent.
    pub fn mode(self) -> Mode {
        match self {
            Kind::Pickup => Mode::AutoBalloon,
            Kind::Mapd => Mode::Auto,
        }
    }
}

/// Task length of every experiment unless told otherwise, s: the paper's five minutes (its
/// MAPD tests; it gives no length for the pickup test, so the same is used).
pub const DEFAULT_DURATION_S: f64 = 300.0;

/// One run to do.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunSpec {
    /// Experiment.
    pub kind: Kind,
    /// Number of blimps.
    pub blimps: usize,
    /// Number of target balloons.
    pub balloons: usize,
    /// Seed.
    pub seed: u64,
    /// Length of the task (after boot and the mode command), s.
    pub duration_s: f64,
    /// Geometric or rendered cameras.
    pub camera: CameraKind,
    /// Wind and net.
    pub assumptions: Assumptions,
}

/// What one run measured.
#[derive(Clone, Debug, PartialEq)]
pub struct RunResult {
    /// The run.
    pub spec: RunSpec,
    /// The paper's pickup attempts: charges (flight state entering `PassThroughGoal`) at
    /// balloons and, in MAPD, at goals.
    pub attempts: u32,
    /// Captures (balloon in a net).
    pub captures: u32,
    /// Deliveries (a carrying blimp touched or passed a hoop).
    pub deliveries: u32,
    /// Blimp–blimp collisions (start of contact).
    pub blimp_collisions: u32,
    /// Blimp–wall/floor/ceiling/obstacle contacts (start of contact).
    pub wall_collisions: u32,
    /// Each blimp's funnel, in blimp order.
    pub funnels: Vec<Funnel>,
    /// Wall-clock time the run took, s.
    pub wall_s: f64,
}

impl RunResult {
    /// The run's funnel: every blimp's summed.
    pub fn funnel(&self) -> Funnel {
        let mut f = Funnel::default();
        for b in &self.funnels {
            f.add(b);
        }
        f
    }
}

/// The pickup grid: every `blimps × balloons` pair, `seeds` seeds from `first_seed`, under
/// the default assumptions with geometric cameras.
pub fn pickup_grid(
    blimps: &[usize],
    balloons: &[usize],
    seeds: u64,
    first_seed: u64,
    duration_s: f64,
) -> Vec<RunSpec> {
    let pairs: Vec<(usize, usize)> = blimps
        .iter()
        .flat_map(|&b| balloons.iter().map(move |&n| (b, n)))
        .collect();
    grid(Kind::Pickup, &pairs, seeds, first_seed, duration_s)
}

/// The paper's three MAPD configurations (blimps, balloons).
pub const MAPD_CONFIGS: [(usize, usize); 3] = [(4, 8), (4, 12), (8, 12)];

/// The paper's MAPD deliveries for [`MAPD_CONFIGS`] (one five-minute test each).
pub const MAPD_PAPER: [u32; 3] = [2, 3, 5];

/// The paper's MAPD count for (blimps, balloons), if it ran that configuration.
pub fn mapd_paper(blimps: usize, balloons: usize) -> Option<u32> {
    MAPD_CONFIGS
        .iter()
        .position(|&k| k == (blimps, balloons))
        .map(|j| MAPD_PAPER[j])
}

/// The MAPD runs: `configs`, `seeds` seeds each.
pub fn mapd_grid(
    configs: &[(usize, usize)],
    seeds: u64,
    first_seed: u64,
    duration_s: f64,
) -> Vec<RunSpec> {
    grid(Kind::Mapd, configs, seeds, first_seed, duration_s)
}

/// `kind` runs for every (blimps, balloons) of `configs`, `seeds` seeds each from
/// `first_seed`.
pub fn grid(
    kind: Kind,
    configs: &[(usize, usize)],
    seeds: u64,
    first_seed: u64,
    duration_s: f64,
) -> Vec<RunSpec> {
    let mut v = Vec::new();
    for &(b, n) in configs {
        for k in 0..seeds {
            v.push(RunSpec {
                kind,
                blimps: b,
                balloons: n,
                seed: first_seed + k,
                duration_s,
                camera: CameraKind::Geometric,
                assumptions: Assumptions::default(),
            });
        }
    }
    v
}

/// A random free spot of the central square at height `z` (random in the start band when
/// `None`) and a random heading.
fn redeploy_spot(t: &Twin, who: usize, rng: &mut Rng, z: Option<f64>) -> (Vector3<f64>, f64) {
    let w = t.world();
    let a = &w.cfg;
    let h = a.start_area / 2.0;
    let (cx, cy) = (a.size_x / 2.0, a.size_y / 2.0);
    let mut p = Vector3::new(cx, cy, 2.0);
    for _ in 0..50 {
        p = Vector3::new(
            cx + rng.range(-h, h),
            cy + rng.range(-h, h),
            z.unwrap_or_else(|| rng.range(a.start_heights.0, a.start_heights.1)),
        );
        let free = w
            .bodies
            .iter()
            .enumerate()
            .all(|(j, b)| j == who || (b.state.pos - p).norm() > 2.0 * b.params.radius + 0.2);
        if free {
            break;
        }
    }
    (p, rng.range(-core::f64::consts::PI, core::f64::consts::PI))
}

fn states(t: &Twin) -> impl Iterator<Item = AutonomyState> + '_ {
    t.blimps()
        .iter()
        .map(|b| AutonomyState::of(&b.brain.supervisor().phase))
}

/// Runs one experiment run to the end and counts.
pub fn run_one(spec: &RunSpec) -> RunResult {
    run_one_observed(spec, false, &mut |_, _| {}).0
}

/// As [`run_one`]; with `profile`, also where the time went ([`Twin::set_profiling`]);
/// `observe` sees the twin at the start of the task (with no events) and after every task
/// step with that step's events (before the operator acts on them).
pub fn run_one_observed(
    spec: &RunSpec,
    profile: bool,
    observe: &mut dyn FnMut(&Twin, &[TwinEvent]),
) -> (RunResult, Option<PhaseTimes>) {
    let started = std::time::Instant::now();
    let mut t = experiment_twin_under(
        spec.seed,
        spec.blimps,
        spec.balloons,
        spec.camera,
        &spec.assumptions,
    );
    let mut op_rng = stream(spec.seed, 9_000);
    t.set_profiling(profile);
    start(&mut t, spec.kind.mode());
    let end = t.now_us() + (spec.duration_s.max(0.0) * 1e6) as u64;
    let mut res = RunResult {
        spec: *spec,
        attempts: 0,
        captures: 0,
        deliveries: 0,
        blimp_collisions: 0,
        wall_collisions: 0,
        funnels: Vec::new(),
        wall_s: 0.0,
    };
    let mut prev: Vec<FlightState> = t.blimps().iter().map(|b| b.brain.flight_state()).collect();
    let mut funnel = FunnelTracker::new(states(&t));
    let dt_s = STEP_US as f64 * 1e-6;
    t.drain_events();
    observe(&t, &[]);
    let mut k = 0u64;
    while t.now_us() + STEP_US <= end {
        t.step();
        k += 1;
        for (i, b) in t.blimps().iter().enumerate() {
            let s = b.brain.flight_state();
            if s == FlightState::PassThroughGoal && prev[i] != FlightState::PassThroughGoal {
                res.attempts += 1;
            }
            prev[i] = s;
            funnel.observe(i, AutonomyState::of(&b.brain.supervisor().phase), dt_s);
        }
        let events = t.drain_events();
        observe(&t, &events);
        for e in events {
            match e {
                TwinEvent::World(Event::Capture { blimp, balloon, .. }) => {
                    res.captures += 1;
                    funnel.capture(blimp);
                    if spec.kind == Kind::Pickup {
                        let (p, yaw) = redeploy_spot(&t, blimp, &mut op_rng, None);
                        let w = t.world_mut();
                        let after = w.cfg.respawn_after.max(1e-3);
                        if let Some(body) = w.bodies.get_mut(blimp) {
                            body.carrying = None;
                            body.state = BlimpState::at_rest(p, yaw);
                        }
                        if let Some(bl) = w.balloons.get_mut(balloon) {
                            bl.captured_by = None;
                            bl.respawn_in = Some(after);
                        }
                    }
                }
                TwinEvent::World(Event::Delivery { blimp, .. }) => {
                    res.deliveries += 1;
                    funnel.delivery(blimp);
                    if spec.kind == Kind::Mapd {
                        let z = t
                            .world()
                            .bodies
                            .get(blimp)
                            .map_or(0.7, |b| b.params.arm_drop + 0.05);
                        let (p, yaw) = redeploy_spot(&t, blimp, &mut op_rng, Some(z));
                        if let Some(body) = t.world_mut().bodies.get_mut(blimp) {
                            body.state = BlimpState::at_rest(p, yaw);
                        }
                    }
                }
                TwinEvent::World(Event::BlimpCollision { .. }) => res.blimp_collisions += 1,
                TwinEvent::World(Event::WallCollision { .. })
                | TwinEvent::World(Event::ObstacleCollision { .. }) => res.wall_collisions += 1,
                _ => {}
            }
        }
        // Nobody reads the dongle's serial output here: keep it from piling up.
        if k.is_multiple_of(200) {
            t.take_serial(0);
        }
    }
    res.funnels = funnel.into_funnels();
    res.wall_s = started.elapsed().as_secs_f64();
    (res, t.phase_times())
}

/// The worker threads `threads` asks for: 0 is every core.
pub fn thread_count(threads: usize) -> usize {
    if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    }
}

/// Runs `specs` on `threads` threads (0: all cores), calling `progress(done, total)` after
/// each; with `profile`, each result comes with its run's phase times. Results come back in
/// the order of `specs`.
pub fn run_all(
    specs: &[RunSpec],
    threads: usize,
    profile: bool,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Vec<(RunResult, Option<PhaseTimes>)> {
    let threads = thread_count(threads).min(specs.len().max(1));
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    type Slot = Option<(RunResult, Option<PhaseTimes>)>;
    let out: Mutex<Vec<Slot>> = Mutex::new(vec![None; specs.len()]);
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(spec) = specs.get(i) else {
                        break;
                    };
                    let r = run_one_observed(spec, profile, &mut |_, _| {});
                    if let Ok(mut o) = out.lock() {
                        o[i] = Some(r);
                    }
                    let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                    progress(d, specs.len());
                }
            });
        }
    });
    out.into_inner()
        .unwrap_or_default()
        .into_iter()
        .flatten()
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_pickup_run_is_deterministic_and_its_funnel_covers_the_task() {
        let spec = RunSpec {
            kind: Kind::Pickup,
            blimps: 2,
            balloons: 4,
            seed: 3,
            duration_s: 20.0,
            camera: CameraKind::Geometric,
            assumptions: Assumptions::default(),
        };
        let a = run_one(&spec);
        let b = run_one(&spec);
        assert_eq!(
            (a.attempts, a.captures, &a.funnels),
            (b.attempts, b.captures, &b.funnels)
        );
        assert_eq!(a.funnels.len(), 2);
        for f in &a.funnels {
            assert!((f.total_s() - 20.0).abs() < 0.01, "{f:?}");
        }
        assert_eq!(a.funnel().captures, a.captures);
        // In AutoBalloon every charge is at a balloon.
        assert_eq!(a.funnel().charges, a.attempts);
    }

    #[test]
    fn run_all_keeps_the_order_of_the_specs() {
        let specs = pickup_grid(&[1], &[1, 2], 1, 5, 1.0);
        let r = run_all(&specs, 2, false, &|_, _| {});
        assert_eq!(r.len(), 2);
        assert_eq!(r[0].0.spec.balloons, 1);
        assert_eq!(r[1].0.spec.balloons, 2);
    }

    #[test]
    fn the_paper_ran_three_mapd_configurations() {
        assert_eq!(mapd_paper(8, 12), Some(5));
        assert_eq!(mapd_paper(2, 2), None);
    }
}
