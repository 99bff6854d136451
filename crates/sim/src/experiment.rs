//! The paper's experiments on the twin: the **pickup test** (1–4 blimps × 1–8 balloons,
//! attempts and successful pickups) and the **pickup-and-delivery (MAPD) test** (4/8, 4/12,
//! 8/12 blimps/balloons, five minutes, deliveries).
//!
//! Each run builds a [`Twin`], lets the real brains boot and arm, sends them a sealed
//! `SetMode` through the simulated dongle, as a station would, and then plays the paper's
//! human operator on the ground truth:
//!
//! * pickup: an **attempt** is a charge, i.e. a brain's flight state entering
//!   `PassThroughGoal` (the forward feed-forward the detection triggers); a **success** is a
//!   `Capture` event; after a capture the balloon is taken out of the net and put back at its
//!   weight (after the arena's respawn delay) and the blimp is redeployed at rest at a random
//!   spot of the central 10 × 10 m;
//! * MAPD: a **delivery** is a `Delivery` event (the balloon goes back to its weight after the
//!   respawn delay); the blimp that delivered is put back on the ground, at rest, at a random
//!   spot of the central 10 × 10 m.
//!
//! Runs are independent and deterministic by seed; [`run_all`] spreads them over threads.

use crate::camera::CameraKind;
use crate::rng::{RngExt, stream};
use crate::twin::{PhaseTimes, STEP_US, Twin, TwinConfig, TwinEvent};
use crate::wind::WindModel;
use crate::world::{ArenaConfig, Event, NET_DIAMETER};
use mochi_proto::auth::{Key, seal};
use mochi_proto::frame::encode_to_array;
use mochi_proto::ids::{BROADCAST_ID, STATION_ID};
use mochi_proto::radio::{Body, FlightState, Header, Mode};
use mochi_proto::serial::{Dest, HostToDongle, Payload, Priority, SendRequest};
use nalgebra::Vector3;
use std::fmt::Write as _;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Swarm key the experiment blimps are provisioned with (the runs are in memory only).
const KEY: [u8; 32] = [0x5a; 32];
/// Time the brains get to boot, calibrate and arm before the mode command, µs.
const BOOT_US: u64 = 7_000_000;
/// The mode command is repeated this many times, 200 ms apart (the station retries too).
const MODE_REPEATS: u64 = 5;

/// Which experiment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Pickup test: `AutoBalloon`, attempts and captures.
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
}

/// The assumptions about the hall a run is made under (what the paper does not measure).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Assumptions {
    /// The hall's air.
    pub wind: WindModel,
    /// Diameter of the nets' openings, m.
    pub net_diameter: f64,
}

impl Default for Assumptions {
    fn default() -> Self {
        Self {
            wind: WindModel::default(),
            net_diameter: NET_DIAMETER,
        }
    }
}

impl Assumptions {
    /// `arena` under these assumptions (the wind's strengths, the net's size).
    pub fn apply(&self, arena: &mut ArenaConfig) {
        self.wind.apply(&mut arena.wind);
        arena.net.diameter = self.net_diameter;
    }
}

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
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunResult {
    /// The run.
    pub spec: RunSpec,
    /// Charges (flight state entering `PassThroughGoal`), balloon and goal charges together
    /// in MAPD.
    pub attempts: u32,
    /// Captures (balloon in a net).
    pub captures: u32,
    /// Deliveries (a carrying blimp touched or passed a hoop).
    pub deliveries: u32,
    /// Blimp–blimp collisions (start of contact).
    pub blimp_collisions: u32,
    /// Blimp–wall/floor/ceiling/obstacle contacts (start of contact).
    pub wall_collisions: u32,
    /// Wall-clock time the run took, s.
    pub wall_s: f64,
}

/// CSV header matching [`RunResult::csv_row`].
pub const CSV_HEADER: &str = "experiment,blimps,balloons,seed,duration_s,attempts,captures,deliveries,blimp_collisions,wall_collisions,wall_s,camera,wind,net_m";

impl RunResult {
    /// One CSV line (no newline).
    pub fn csv_row(&self) -> String {
        let s = &self.spec;
        format!(
            "{},{},{},{},{},{},{},{},{},{},{:.3},{},{},{}",
            s.kind.name(),
            s.blimps,
            s.balloons,
            s.seed,
            s.duration_s,
            self.attempts,
            self.captures,
            self.deliveries,
            self.blimp_collisions,
            self.wall_collisions,
            self.wall_s,
            s.camera.name(),
            s.assumptions.wind,
            s.assumptions.net_diameter
        )
    }
}

/// The whole CSV file for `results`.
pub fn to_csv(results: &[RunResult]) -> String {
    let mut out = String::from(CSV_HEADER);
    out.push('\n');
    for r in results {
        let _ = writeln!(out, "{}", r.csv_row());
    }
    out
}

/// The pickup grid: every `blimps × balloons` pair, `seeds` seeds from `first_seed`.
pub fn pickup_grid(
    blimps: &[usize],
    balloons: &[usize],
    seeds: u64,
    first_seed: u64,
    duration_s: f64,
) -> Vec<RunSpec> {
    let mut v = Vec::new();
    for &b in blimps {
        for &n in balloons {
            for k in 0..seeds {
                v.push(RunSpec {
                    kind: Kind::Pickup,
                    blimps: b,
                    balloons: n,
                    seed: first_seed + k,
                    duration_s,
                    camera: CameraKind::Geometric,
                    assumptions: Assumptions::default(),
                });
            }
        }
    }
    v
}

/// The paper's three MAPD configurations (blimps, balloons).
pub const MAPD_CONFIGS: [(usize, usize); 3] = [(4, 8), (4, 12), (8, 12)];

/// The paper's MAPD deliveries for [`MAPD_CONFIGS`] (one five-minute test each).
pub const MAPD_PAPER: [u32; 3] = [2, 3, 5];

/// The MAPD runs: `configs`, `seeds` seeds each.
pub fn mapd_grid(
    configs: &[(usize, usize)],
    seeds: u64,
    first_seed: u64,
    duration_s: f64,
) -> Vec<RunSpec> {
    let mut v = Vec::new();
    for &(b, n) in configs {
        for k in 0..seeds {
            v.push(RunSpec {
                kind: Kind::Mapd,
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

/// Sends a sealed broadcast `SetMode(mode)` to every blimp through dongle 0, as a station
/// would (the experiments' blimps carry a fixed in-memory key: use it on twins built by
/// [`experiment_twin`]).
pub fn set_mode(t: &mut Twin, mode: Mode, counter: u32) {
    let key = Key::new(KEY);
    let mut h = Header::new(1, STATION_ID, BROADCAST_ID, 1, counter);
    h.seq = counter as u16;
    let mut buf = [0u8; 250];
    let Ok(n) = seal(&key, &h, &Body::SetMode(mode), &mut buf) else {
        return;
    };
    let mut payload = Payload::new();
    if payload.extend_from_slice(&buf[..n]).is_err() {
        return;
    }
    let req = HostToDongle::Send(SendRequest {
        dst: Dest::Broadcast,
        priority: Priority::Command,
        seq: counter as u16,
        payload,
    });
    if let Ok((f, len)) = encode_to_array(&req) {
        t.write_serial(0, &f[..len]);
    }
}

/// A random free spot of the central 10 × 10 m (the start square) at height `z`.
fn redeploy_spot(
    t: &Twin,
    who: usize,
    rng: &mut crate::rng::Rng,
    z: Option<f64>,
) -> (Vector3<f64>, f64) {
    let w = t.world();
    let a: &ArenaConfig = &w.cfg;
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

/// A twin as the experiments build it: `blimps` provisioned with the experiments' key,
/// `balloons` targets, everything else default (wind, noise, air, geometric camera).
pub fn experiment_twin(seed: u64, blimps: usize, balloons: usize) -> Twin {
    experiment_twin_with(seed, blimps, balloons, CameraKind::Geometric)
}

/// As [`experiment_twin`], with the given kind of camera.
pub fn experiment_twin_with(seed: u64, blimps: usize, balloons: usize, camera: CameraKind) -> Twin {
    experiment_twin_under(seed, blimps, balloons, camera, &Assumptions::default())
}

/// As [`experiment_twin_with`], under the given assumptions about the hall.
pub fn experiment_twin_under(
    seed: u64,
    blimps: usize,
    balloons: usize,
    camera: CameraKind,
    assumptions: &Assumptions,
) -> Twin {
    let mut arena = ArenaConfig {
        balloons,
        ..ArenaConfig::default()
    };
    assumptions.apply(&mut arena);
    arena.respawn_after = 5.0;
    Twin::new(TwinConfig {
        seed,
        blimps,
        key: Some(KEY),
        arena,
        camera_kind: camera,
        ..TwinConfig::default()
    })
}

/// Boots `t` and switches its blimps to `mode` (7 s of boot, five commands 200 ms apart).
pub fn start(t: &mut Twin, mode: Mode) {
    t.step_until(BOOT_US);
    for k in 0..MODE_REPEATS {
        set_mode(t, mode, 10 + k as u32);
        t.step_until(BOOT_US + (k + 1) * 200_000);
    }
}

/// Runs one experiment run to the end and counts.
pub fn run_one(spec: &RunSpec) -> RunResult {
    run_one_profiled(spec, false).0
}

/// As [`run_one`]; with `profile`, also where the time went ([`Twin::set_profiling`]).
pub fn run_one_profiled(spec: &RunSpec, profile: bool) -> (RunResult, Option<PhaseTimes>) {
    let started = std::time::Instant::now();
    // The paper's operator puts a captured balloon back at once (it is at its weight 5 s
    // later); delivered ones too.
    let mut t = experiment_twin_under(
        spec.seed,
        spec.blimps,
        spec.balloons,
        spec.camera,
        &spec.assumptions,
    );
    let mut op_rng = stream(spec.seed, 9_000);
    let mode = match spec.kind {
        Kind::Pickup => Mode::AutoBalloon,
        Kind::Mapd => Mode::Auto,
    };
    t.set_profiling(profile);
    start(&mut t, mode);
    let t0 = t.now_us();
    let end = t0 + (spec.duration_s.max(0.0) * 1e6) as u64;
    let mut res = RunResult {
        spec: *spec,
        attempts: 0,
        captures: 0,
        deliveries: 0,
        blimp_collisions: 0,
        wall_collisions: 0,
        wall_s: 0.0,
    };
    let mut prev: Vec<FlightState> = t.blimps().iter().map(|b| b.brain.flight_state()).collect();
    t.drain_events();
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
        }
        for e in t.drain_events() {
            match e {
                TwinEvent::World(Event::Capture { blimp, balloon, .. }) => {
                    res.captures += 1;
                    if spec.kind == Kind::Pickup {
                        let (p, yaw) = redeploy_spot(&t, blimp, &mut op_rng, None);
                        let w = t.world_mut();
                        let after = w.cfg.respawn_after.max(1e-3);
                        if let Some(body) = w.bodies.get_mut(blimp) {
                            body.carrying = None;
                            body.state = crate::physics::BlimpState::at_rest(p, yaw);
                        }
                        if let Some(bl) = w.balloons.get_mut(balloon) {
                            bl.captured_by = None;
                            bl.respawn_in = Some(after);
                        }
                    }
                }
                TwinEvent::World(Event::Delivery { blimp, .. }) => {
                    res.deliveries += 1;
                    if spec.kind == Kind::Mapd {
                        let z = t
                            .world()
                            .bodies
                            .get(blimp)
                            .map_or(0.7, |b| b.params.arm_drop + 0.05);
                        let (p, yaw) = redeploy_spot(&t, blimp, &mut op_rng, Some(z));
                        if let Some(body) = t.world_mut().bodies.get_mut(blimp) {
                            body.state = crate::physics::BlimpState::at_rest(p, yaw);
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
    res.wall_s = started.elapsed().as_secs_f64();
    (res, t.phase_times())
}

/// Runs `specs` on `threads` threads (0: all cores), calling `progress(done, total)` after
/// each; results come back in the order of `specs`.
pub fn run_all(
    specs: &[RunSpec],
    threads: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Vec<RunResult> {
    run_all_profiled(specs, threads, progress, false)
        .into_iter()
        .map(|r| r.0)
        .collect()
}

/// As [`run_all`]; with `profile`, each result comes with its run's phase times.
pub fn run_all_profiled(
    specs: &[RunSpec],
    threads: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
    profile: bool,
) -> Vec<(RunResult, Option<PhaseTimes>)> {
    let threads = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    }
    .min(specs.len().max(1));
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
                    let r = run_one_profiled(spec, profile);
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

/// Runs `specs` with an indicatif progress bar on stderr (hidden when stderr is not a
/// terminal).
pub fn run_with_progress_bar(specs: &[RunSpec], threads: usize, label: &str) -> Vec<RunResult> {
    run_bar(specs, threads, label, false)
        .into_iter()
        .map(|r| r.0)
        .collect()
}

/// As [`run_with_progress_bar`], profiling every run; returns the phase times summed over
/// the runs too.
pub fn run_profiled_with_progress_bar(
    specs: &[RunSpec],
    threads: usize,
    label: &str,
) -> (Vec<RunResult>, PhaseTimes) {
    let r = run_bar(specs, threads, label, true);
    let mut total = PhaseTimes::default();
    for p in r.iter().filter_map(|x| x.1.as_ref()) {
        total.add(p);
    }
    (r.into_iter().map(|x| x.0).collect(), total)
}

fn run_bar(
    specs: &[RunSpec],
    threads: usize,
    label: &str,
    profile: bool,
) -> Vec<(RunResult, Option<PhaseTimes>)> {
    let bar = indicatif::ProgressBar::new(specs.len() as u64);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{prefix} [{elapsed_precise}] {bar:40} {pos}/{len} runs (eta {eta})",
    ) {
        bar.set_style(style);
    }
    bar.set_prefix(label.to_string());
    let r = run_all_profiled(specs, threads, &|d, _| bar.set_position(d as u64), profile);
    bar.finish();
    r
}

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
}

/// Results of one (blimps, balloons) cell over its seeds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cell {
    /// Blimps.
    pub blimps: usize,
    /// Balloons.
    pub balloons: usize,
    /// Attempts over seeds.
    pub attempts: Spread,
    /// Captures over seeds.
    pub captures: Spread,
    /// Deliveries over seeds.
    pub deliveries: Spread,
}

/// Groups results by (blimps, balloons), in first-seen order.
pub fn cells(results: &[RunResult]) -> Vec<Cell> {
    let mut keys: Vec<(usize, usize)> = Vec::new();
    for r in results {
        let k = (r.spec.blimps, r.spec.balloons);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys.into_iter()
        .map(|(b, n)| {
            let sel: Vec<&RunResult> = results
                .iter()
                .filter(|r| r.spec.blimps == b && r.spec.balloons == n)
                .collect();
            let f = |g: fn(&RunResult) -> u32| {
                Spread::of(&sel.iter().map(|r| f64::from(g(r))).collect::<Vec<_>>())
            };
            Cell {
                blimps: b,
                balloons: n,
                attempts: f(|r| r.attempts),
                captures: f(|r| r.captures),
                deliveries: f(|r| r.deliveries),
            }
        })
        .collect()
}

/// Files an experiment wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct Written {
    /// The CSV of every run.
    pub csv: std::path::PathBuf,
    /// The figure (SVG).
    pub figure: std::path::PathBuf,
    /// Per-cell spread over seeds.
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
    /// The figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
}

/// Writes `<dir>/<kind>.csv` and `<dir>/<kind>.svg` for `results` (all of one kind).
pub fn write_outputs(
    kind: Kind,
    results: &[RunResult],
    dir: &std::path::Path,
) -> Result<Written, OutputError> {
    let io = |path: &std::path::Path| {
        let path = path.display().to_string();
        move |source| OutputError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let csv = dir.join(format!("{}.csv", kind.name()));
    std::fs::write(&csv, to_csv(results)).map_err(io(&csv))?;
    let figure = dir.join(format!("{}.svg", kind.name()));
    let cells = cells(results);
    match kind {
        Kind::Pickup => crate::plot::pickup_figure(&cells, &figure)?,
        Kind::Mapd => crate::plot::mapd_figure(&cells, &figure)?,
    }
    Ok(Written { csv, figure, cells })
}

/// A plain-text table of the cells (mean ± sd [min–max]) for a terminal.
pub fn summary_table(kind: Kind, cells: &[Cell]) -> String {
    let mut s = String::new();
    let f = |x: &Spread| format!("{:5.1} ± {:4.1} [{}–{}]", x.mean, x.sd, x.min, x.max);
    match kind {
        Kind::Pickup => {
            let _ = writeln!(
                s,
                "blimps balloons seeds  attempts                 successes"
            );
            for c in cells {
                let _ = writeln!(
                    s,
                    "{:6} {:8} {:5}  {}  {}",
                    c.blimps,
                    c.balloons,
                    c.attempts.n,
                    f(&c.attempts),
                    f(&c.captures)
                );
            }
        }
        Kind::Mapd => {
            let _ = writeln!(
                s,
                "blimps balloons seeds  deliveries               captures                 paper"
            );
            for c in cells {
                let paper = MAPD_CONFIGS
                    .iter()
                    .position(|&k| k == (c.blimps, c.balloons))
                    .map_or("-".to_string(), |j| MAPD_PAPER[j].to_string());
                let _ = writeln!(
                    s,
                    "{:6} {:8} {:5}  {}  {}  {}",
                    c.blimps,
                    c.balloons,
                    c.deliveries.n,
                    f(&c.deliveries),
                    f(&c.captures),
                    paper
                );
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_pickup_run_counts_charges_and_is_deterministic() {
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
            (a.attempts, a.captures, a.blimp_collisions),
            (b.attempts, b.captures, b.blimp_collisions)
        );
        // A success is a capture following a charge (or a lucky bump): never more captures
        // than charges plus a few.
        assert!(a.captures <= a.attempts + 2, "{a:?}");
        let csv = to_csv(&[a]);
        assert_eq!(csv.lines().count(), 2);
        assert!(
            csv.lines()
                .nth(1)
                .is_some_and(|l| l.starts_with("pickup,2,4,3,"))
        );
    }

    #[test]
    fn spread_is_mean_sd_min_max() {
        let s = Spread::of(&[1.0, 2.0, 3.0]);
        assert_eq!((s.n, s.mean, s.min, s.max), (3, 2.0, 1.0, 3.0));
        assert!((s.sd - 1.0).abs() < 1e-12);
    }

    #[test]
    fn run_all_keeps_the_order_of_the_specs() {
        let specs = pickup_grid(&[1], &[1, 2], 1, 5, 1.0);
        let r = run_all(&specs, 2, &|_, _| {});
        assert_eq!(r.len(), 2);
        assert_eq!(r[0].spec.balloons, 1);
        assert_eq!(r[1].spec.balloons, 2);
    }
}
