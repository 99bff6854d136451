//! Autonomy: the paper's autonomous states as types, each with a behaviour (`behave`) and a
//! transition function (`next`), plus the mission (balloon ↔ goal alternation) and a small
//! deterministic PRNG. `Manual` is not here: only a station command enters it (see
//! [`crate::supervisor`]); no autonomous transition ever leads to it.
//!
//! Conventions: yaw in rad, counter-clockwise seen from above (z up); camera pixels with x
//! right, y down. A target right of the image centre makes the blimp turn right (yaw
//! decreases); a target above the aim point makes it climb (eq. detection-controller with
//! `K = diag(x_strength / n_max_x, y_strength / n_max_y)` and the aim point
//! `c_f = (n_max_x / 2, y_thresh · n_max_y)`).

use crate::control::{ServoGains, visual_servo};
use crate::math::{clamp, wrap_pi};
use core::f32::consts::PI;

/// A small deterministic PRNG (SplitMix64), seeded at construction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rng(u64);

impl Rng {
    /// A generator from `seed` (any value, 0 included).
    pub const fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform integer in `[lo, hi]` (`lo` if `hi < lo`).
    pub fn range_u64(&mut self, lo: u64, hi: u64) -> u64 {
        if hi <= lo {
            return lo;
        }
        lo + self.next_u64() % (hi - lo).saturating_add(1)
    }
}

/// What the blimp is looking for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// Balloons to capture.
    Balloon,
    /// The goal hoop to pass through.
    Goal,
}

/// The station's choice of autonomy (the original's modes 2/3/4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AutoMode {
    /// Alternate balloon ↔ goal after captures or timeouts.
    Alternate,
    /// Balloons only.
    BalloonOnly,
    /// Goal only.
    GoalOnly,
}

/// Per-target tuning (the original's two `nicla_t` sets).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetParams {
    /// Cruise height, m.
    pub default_height: f32,
    /// Allowed band around the cruise height, m.
    pub height_range: f32,
    /// Vertical aim point as a fraction of the image height.
    pub y_thresh: f32,
    /// Height change per full image height of offset, m.
    pub y_strength: f32,
    /// Yaw change per full image width of offset, rad.
    pub x_strength: f32,
    /// Forward fraction while approaching.
    pub fx_togoal: f32,
    /// Forward fraction while charging.
    pub fx_charge: f32,
    /// Forward fraction in the random walk.
    pub fx_levy: f32,
    /// Height jitter of a spiral, m.
    pub fz_levy: f32,
    /// Image width, px.
    pub n_max_x: f32,
    /// Image height, px.
    pub n_max_y: f32,
    /// "Close" when max(w, h) ≥ h_ratio · n_max_y.
    pub h_ratio: f32,
    /// Approach forward only when |x/n_max_x − 0.5| < this.
    pub range_for_forward: f32,
    /// Charge duration, ms.
    pub charge_ms: u32,
    /// Time before the target toggles, ms.
    pub time_in_mode_ms: u32,
    /// Captures before the target toggles.
    pub num_charges: u16,
    /// Wall turn when the range reads under this, cm.
    pub wall_thresh_cm: f32,
}

impl TargetParams {
    /// The ground-station "common" goal set of the original.
    pub const GOAL: Self = Self {
        default_height: 9.0,
        height_range: 3.0,
        y_thresh: 0.55,
        y_strength: 2.0,
        x_strength: 1.0,
        fx_togoal: 0.3,
        fx_charge: 0.6,
        fx_levy: 0.3,
        fz_levy: 0.5,
        n_max_x: 240.0,
        n_max_y: 160.0,
        h_ratio: 0.85,
        range_for_forward: 0.16,
        charge_ms: 15_000,
        time_in_mode_ms: 120_000,
        num_charges: 4,
        wall_thresh_cm: 250.0,
    };
    /// The ground-station "common" balloon set of the original.
    pub const BALLOON: Self = Self {
        default_height: 2.0,
        height_range: 3.0,
        y_thresh: 0.49,
        y_strength: 1.4,
        x_strength: 1.3,
        fx_togoal: 0.21,
        fx_charge: 0.5,
        fx_levy: 0.4,
        fz_levy: 1.5,
        n_max_x: 240.0,
        n_max_y: 160.0,
        h_ratio: 0.4,
        range_for_forward: 0.08,
        charge_ms: 6_000,
        time_in_mode_ms: 120_000,
        num_charges: 3,
        wall_thresh_cm: 250.0,
    };

    fn servo_gains(&self) -> ServoGains {
        ServoGains {
            k_yaw: self.x_strength / self.n_max_x.max(1.0),
            k_h: self.y_strength / self.n_max_y.max(1.0),
        }
    }

    fn aim(&self) -> [f32; 2] {
        [0.5 * self.n_max_x, self.y_thresh * self.n_max_y]
    }

    fn band(&self, z: f32) -> f32 {
        let lo = self.default_height - self.height_range.abs();
        let hi = self.default_height + self.height_range.abs();
        if z < lo || z > hi || !z.is_finite() {
            self.default_height
        } else {
            z
        }
    }

    fn x_offset(&self, d: &Seen) -> f32 {
        d.x / self.n_max_x.max(1.0) - 0.5
    }

    fn close(&self, d: &Seen) -> bool {
        d.w.max(d.h) >= self.h_ratio * self.n_max_y
    }
}

/// Target-independent tuning.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AutoParams {
    /// Balloon set.
    pub balloon: TargetParams,
    /// Goal set.
    pub goal: TargetParams,
    /// Yaw turned away from a wall, rad (original π/2).
    pub wall_turn: f32,
    /// Wall turn done when |yaw error| < this, rad.
    pub wall_tol: f32,
    /// Straight exploration after a wall turn, ms.
    pub explore_ms: u32,
    /// Straight legs last U(min, max) ms.
    pub straight_min_ms: u32,
    /// See `straight_min_ms`.
    pub straight_max_ms: u32,
    /// Fixed part of a spiral's accumulated yaw, rad (original 2π).
    pub spiral_base: f32,
    /// Random part of a spiral, uniform in `[0, spiral_rand]`, rad (original 4π).
    pub spiral_rand: f32,
    /// Spiral yaw lead bounds, rad.
    pub spiral_lead_min: f32,
    /// See `spiral_lead_min`.
    pub spiral_lead_max: f32,
    /// Balloon: charge only when |x offset| < this fraction of `range_for_forward`.
    pub balloon_center_frac: f32,
    /// Goal: rise at this fraction of the charge.
    pub rise_frac: f32,
    /// Goal: rise by this much, m.
    pub rise_m: f32,
    /// Alternating autonomy starts with the goal instead of balloons.
    pub start_goal: bool,
}

impl Default for AutoParams {
    fn default() -> Self {
        Self {
            balloon: TargetParams::BALLOON,
            goal: TargetParams::GOAL,
            wall_turn: PI / 2.0,
            wall_tol: 0.5,
            explore_ms: 5000,
            straight_min_ms: 5000,
            straight_max_ms: 10_000,
            spiral_base: 2.0 * PI,
            spiral_rand: 4.0 * PI,
            spiral_lead_min: 0.2,
            spiral_lead_max: 0.4,
            balloon_center_frac: 0.6,
            rise_frac: 0.8,
            rise_m: 2.0,
            start_goal: false,
        }
    }
}

impl AutoParams {
    /// The set for `t`.
    pub fn target(&self, t: Target) -> &TargetParams {
        match t {
            Target::Balloon => &self.balloon,
            Target::Goal => &self.goal,
        }
    }
}

/// A trusted detection (the camera confirmed the mode), value box in pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Seen {
    /// Centre x, px.
    pub x: f32,
    /// Centre y, px.
    pub y: f32,
    /// Width, px.
    pub w: f32,
    /// Height, px.
    pub h: f32,
    /// A new detection frame arrived this step (the flag's 1↔2 toggle).
    pub new: bool,
}

/// What the autonomous states see each step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Percept {
    /// Time, ms.
    pub now_ms: u64,
    /// Height, m.
    pub height: f32,
    /// Yaw, rad.
    pub yaw: f32,
    /// Forward range, cm (`None` = no echo).
    pub range_cm: Option<f32>,
    /// The tracked object, only when the camera is in the right mode and tracks something.
    pub seen: Option<Seen>,
}

/// What the autonomous states ask of the controller.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Command {
    /// Height setpoint, m.
    pub height: f32,
    /// Yaw setpoint, rad.
    pub yaw: f32,
    /// Forward fraction `[−1, 1]`.
    pub forward: f32,
}

/// Balloon ↔ goal bookkeeping.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mission {
    /// Station's choice.
    pub mode: AutoMode,
    /// Current target.
    pub target: Target,
    /// Captures (charges) since the target was set.
    pub captures: u16,
    /// When the target was set, ms.
    pub since_ms: u64,
}

impl Mission {
    /// A mission starting now.
    pub fn new(mode: AutoMode, now_ms: u64) -> Self {
        let target = match mode {
            AutoMode::GoalOnly => Target::Goal,
            _ => Target::Balloon,
        };
        Self {
            mode,
            target,
            captures: 0,
            since_ms: now_ms,
        }
    }

    /// Toggles the target (only when alternating) and restarts the counters.
    pub fn toggle(&mut self, now_ms: u64) {
        if self.mode == AutoMode::Alternate {
            self.target = match self.target {
                Target::Balloon => Target::Goal,
                Target::Goal => Target::Balloon,
            };
        }
        self.captures = 0;
        self.since_ms = now_ms;
    }

    /// Time in the current target exceeded.
    pub fn timed_out(&self, p: &AutoParams, now_ms: u64) -> bool {
        now_ms.saturating_sub(self.since_ms) > u64::from(p.target(self.target).time_in_mode_ms)
    }
}

/// Phase of the Lévy walk.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WalkPhase {
    /// Straight leg until the time.
    Straight {
        /// End of the leg, ms.
        until_ms: u64,
    },
    /// Spiral: turn until `done` ≥ `total` rad of accumulated yaw.
    Spiral {
        /// Total yaw of the spiral, rad.
        total: f32,
        /// Yaw accumulated so far, rad.
        done: f32,
        /// Yaw at the previous step, rad.
        last_yaw: f32,
    },
    /// Turning away from a wall.
    WallTurn {
        /// Yaw to reach, rad.
        target: f32,
    },
    /// Straight exploration after a wall turn.
    Explore {
        /// End, ms.
        until_ms: u64,
    },
}

/// The Lévy-walk search state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RandomWalk {
    /// Current phase.
    pub phase: WalkPhase,
    /// Target this walk searches for (re-entered when it changes).
    pub target: Target,
    height: f32,
    yaw: f32,
}

/// The visual-servo approach state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MoveToGoal {
    /// Target approached.
    pub target: Target,
    height: f32,
    yaw: f32,
    forward: f32,
}

/// The charge: full forward, rising through the hoop late in the charge.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PassThroughGoal {
    /// Target charged at.
    pub target: Target,
    /// Start, ms.
    pub start_ms: u64,
    /// Height at the start, m.
    pub start_height: f32,
    height: f32,
    yaw: f32,
}

/// One of the autonomous states.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AutoState {
    /// Searching.
    RandomWalk(RandomWalk),
    /// Approaching.
    MoveToGoal(MoveToGoal),
    /// Charging.
    PassThroughGoal(PassThroughGoal),
}

impl RandomWalk {
    /// Enter the walk: a straight leg first.
    pub fn enter(p: &AutoParams, m: &Mission, rng: &mut Rng, x: &Percept) -> Self {
        let t = p.target(m.target);
        Self {
            phase: straight(p, rng, x.now_ms),
            target: m.target,
            height: t.band(x.height),
            yaw: x.yaw,
        }
    }

    /// Behaviour for one step.
    pub fn behave(&mut self, p: &AutoParams, rng: &mut Rng, x: &Percept) -> Command {
        let t = p.target(self.target);
        let wall = x.range_cm.is_some_and(|r| r < t.wall_thresh_cm);
        if wall && !matches!(self.phase, WalkPhase::WallTurn { .. }) {
            self.phase = WalkPhase::WallTurn {
                target: wrap_pi(x.yaw + p.wall_turn),
            };
        }
        let mut forward = t.fx_levy;
        match &mut self.phase {
            WalkPhase::Straight { until_ms } => {
                if x.now_ms >= *until_ms {
                    self.height = t.band(x.height + t.fz_levy * rng.range(-1.0, 1.0));
                    self.phase = WalkPhase::Spiral {
                        total: (p.spiral_base + rng.range(0.0, p.spiral_rand)).max(1e-3),
                        done: 0.0,
                        last_yaw: x.yaw,
                    };
                }
            }
            WalkPhase::Spiral {
                total,
                done,
                last_yaw,
            } => {
                *done += libm::fabsf(wrap_pi(x.yaw - *last_yaw));
                *last_yaw = x.yaw;
                if *done >= *total {
                    self.yaw = x.yaw;
                    self.phase = straight(p, rng, x.now_ms);
                } else {
                    let lead = clamp(
                        (*total - *done) / *total * p.spiral_lead_max,
                        p.spiral_lead_min,
                        p.spiral_lead_max,
                    );
                    self.yaw = wrap_pi(x.yaw + lead);
                }
            }
            WalkPhase::WallTurn { target } => {
                self.yaw = *target;
                forward = 0.0;
                if libm::fabsf(wrap_pi(*target - x.yaw)) < p.wall_tol {
                    self.phase = WalkPhase::Explore {
                        until_ms: x.now_ms.saturating_add(u64::from(p.explore_ms)),
                    };
                }
            }
            WalkPhase::Explore { until_ms } => {
                if x.now_ms >= *until_ms {
                    self.yaw = x.yaw;
                    self.phase = straight(p, rng, x.now_ms);
                }
            }
        }
        self.height = t.band(self.height);
        Command {
            height: self.height,
            yaw: self.yaw,
            forward,
        }
    }

    /// Transition: a fresh detection → approach; target timeout → toggle and restart.
    pub fn next(
        &self,
        p: &AutoParams,
        m: &mut Mission,
        rng: &mut Rng,
        x: &Percept,
    ) -> Option<AutoState> {
        if m.timed_out(p, x.now_ms) {
            m.toggle(x.now_ms);
            return Some(AutoState::RandomWalk(RandomWalk::enter(p, m, rng, x)));
        }
        if m.target != self.target {
            return Some(AutoState::RandomWalk(RandomWalk::enter(p, m, rng, x)));
        }
        match x.seen {
            Some(s) if s.new => Some(AutoState::MoveToGoal(MoveToGoal::enter(p, m, x, &s))),
            _ => None,
        }
    }
}

fn straight(p: &AutoParams, rng: &mut Rng, now: u64) -> WalkPhase {
    let ms = rng.range_u64(u64::from(p.straight_min_ms), u64::from(p.straight_max_ms));
    WalkPhase::Straight {
        until_ms: now.saturating_add(ms),
    }
}

impl MoveToGoal {
    /// Enter with the detection that triggered it: aim at it at once.
    pub fn enter(p: &AutoParams, m: &Mission, x: &Percept, s: &Seen) -> Self {
        let t = p.target(m.target);
        let (e_psi, _) = visual_servo(&t.servo_gains(), t.aim(), [s.x, s.y]);
        Self {
            target: m.target,
            height: t.band(x.height),
            yaw: wrap_pi(x.yaw + e_psi),
            forward: 0.0,
        }
    }

    /// Behaviour: on every new detection frame, servo yaw (and height and forward when the
    /// target is near the image centre).
    pub fn behave(&mut self, p: &AutoParams, x: &Percept) -> Command {
        let t = p.target(self.target);
        if let Some(s) = x.seen.filter(|s| s.new) {
            let (e_psi, e_h) = visual_servo(&t.servo_gains(), t.aim(), [s.x, s.y]);
            self.yaw = wrap_pi(x.yaw + e_psi);
            if libm::fabsf(t.x_offset(&s)) < t.range_for_forward {
                self.height = x.height + e_h;
                self.forward = t.fx_togoal;
            } else {
                self.forward = 0.0;
            }
        }
        self.height = t.band(self.height);
        Command {
            height: self.height,
            yaw: self.yaw,
            forward: self.forward,
        }
    }

    /// Transition: lost → walk; close (and, for balloons, centred) → charge.
    pub fn next(
        &self,
        p: &AutoParams,
        m: &mut Mission,
        rng: &mut Rng,
        x: &Percept,
    ) -> Option<AutoState> {
        let t = p.target(self.target);
        let Some(s) = x.seen else {
            return Some(AutoState::RandomWalk(RandomWalk::enter(p, m, rng, x)));
        };
        if m.target != self.target {
            return Some(AutoState::RandomWalk(RandomWalk::enter(p, m, rng, x)));
        }
        let centred = match self.target {
            Target::Goal => true,
            Target::Balloon => {
                libm::fabsf(t.x_offset(&s)) < p.balloon_center_frac * t.range_for_forward
            }
        };
        if t.close(&s) && centred {
            return Some(AutoState::PassThroughGoal(PassThroughGoal::enter(
                m, x, self.yaw,
            )));
        }
        None
    }
}

impl PassThroughGoal {
    /// Enter the charge.
    pub fn enter(m: &Mission, x: &Percept, yaw: f32) -> Self {
        Self {
            target: m.target,
            start_ms: x.now_ms,
            start_height: x.height,
            height: x.height,
            yaw,
        }
    }

    /// Behaviour: full forward; balloons keep steering on detections; goals rise late.
    pub fn behave(&mut self, p: &AutoParams, x: &Percept) -> Command {
        let t = p.target(self.target);
        let elapsed = x.now_ms.saturating_sub(self.start_ms) as f32;
        match self.target {
            Target::Balloon => {
                if let Some(s) = x.seen.filter(|s| s.new) {
                    let (e_psi, _) = visual_servo(&t.servo_gains(), t.aim(), [s.x, s.y]);
                    self.yaw = wrap_pi(x.yaw + e_psi);
                }
            }
            Target::Goal => {
                if elapsed >= p.rise_frac * t.charge_ms as f32 {
                    self.height = self.start_height + p.rise_m;
                }
            }
        }
        Command {
            height: self.height,
            yaw: self.yaw,
            forward: t.fx_charge,
        }
    }

    /// Transition: after the charge time count a capture, toggle when enough or too long,
    /// then walk.
    pub fn next(
        &self,
        p: &AutoParams,
        m: &mut Mission,
        rng: &mut Rng,
        x: &Percept,
    ) -> Option<AutoState> {
        let t = p.target(self.target);
        if x.now_ms.saturating_sub(self.start_ms) < u64::from(t.charge_ms) {
            return None;
        }
        m.captures = m.captures.saturating_add(1);
        if m.captures >= t.num_charges || m.timed_out(p, x.now_ms) {
            m.toggle(x.now_ms);
        }
        Some(AutoState::RandomWalk(RandomWalk::enter(p, m, rng, x)))
    }
}

impl AutoState {
    /// Runs the transition, then the behaviour of the (possibly new) state.
    pub fn step(&mut self, p: &AutoParams, m: &mut Mission, rng: &mut Rng, x: &Percept) -> Command {
        let next = match self {
            AutoState::RandomWalk(s) => s.next(p, m, rng, x),
            AutoState::MoveToGoal(s) => s.next(p, m, rng, x),
            AutoState::PassThroughGoal(s) => s.next(p, m, rng, x),
        };
        if let Some(n) = next {
            *self = n;
        }
        match self {
            AutoState::RandomWalk(s) => s.behave(p, rng, x),
            AutoState::MoveToGoal(s) => s.behave(p, x),
            AutoState::PassThroughGoal(s) => s.behave(p, x),
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    struct World {
        p: AutoParams,
        m: Mission,
        rng: Rng,
        s: AutoState,
        x: Percept,
    }

    impl World {
        fn new(mode: AutoMode) -> Self {
            let p = AutoParams::default();
            let m = Mission::new(mode, 0);
            let mut rng = Rng::new(7);
            let x = Percept {
                height: 2.0,
                ..Default::default()
            };
            let s = AutoState::RandomWalk(RandomWalk::enter(&p, &m, &mut rng, &x));
            Self { p, m, rng, s, x }
        }
        fn step(&mut self) -> Command {
            self.s.step(&self.p, &mut self.m, &mut self.rng, &self.x)
        }
        fn run(&mut self, ms: u64) -> Command {
            let mut c = Command::default();
            for _ in 0..ms / 5 {
                self.x.now_ms += 5;
                c = self.step();
            }
            c
        }
        fn is_walk(&self) -> bool {
            matches!(self.s, AutoState::RandomWalk(_))
        }
    }

    fn seen(x: f32, y: f32, size: f32, new: bool) -> Option<Seen> {
        Some(Seen {
            x,
            y,
            w: size,
            h: size,
            new,
        })
    }

    #[test]
    fn prng_is_deterministic_and_in_range() {
        let mut a = Rng::new(42);
        let mut b = Rng::new(42);
        for _ in 0..1000 {
            let u = a.unit();
            assert_eq!(u, b.unit());
            assert!((0.0..1.0).contains(&u));
            let k = a.range_u64(5000, 10000);
            b.range_u64(5000, 10000);
            assert!((5000..=10000).contains(&k));
        }
        assert_ne!(Rng::new(1).next_u64(), Rng::new(2).next_u64());
    }

    #[test]
    fn walk_alternates_straight_legs_and_spirals() {
        let mut w = World::new(AutoMode::BalloonOnly);
        let AutoState::RandomWalk(RandomWalk {
            phase: WalkPhase::Straight { until_ms },
            ..
        }) = w.s
        else {
            panic!("starts straight: {:?}", w.s)
        };
        assert!((5000..=10000).contains(&until_ms));
        let c = w.run(until_ms - 5);
        assert!((c.forward - TargetParams::BALLOON.fx_levy).abs() < 1e-6);
        assert!((c.yaw - 0.0).abs() < 1e-6, "straight legs hold yaw");
        w.run(10);
        let AutoState::RandomWalk(RandomWalk {
            phase: WalkPhase::Spiral { total, .. },
            ..
        }) = w.s
        else {
            panic!("spiral after the leg: {:?}", w.s)
        };
        assert!((2.0 * PI..6.0 * PI).contains(&total));
        // Simulate the blimp following the lead: yaw advances 0.01 rad per step.
        let mut steps = 0;
        while matches!(
            w.s,
            AutoState::RandomWalk(RandomWalk {
                phase: WalkPhase::Spiral { .. },
                ..
            })
        ) {
            w.x.yaw = wrap_pi(w.x.yaw + 0.01);
            let c = w.run(5);
            let lead = wrap_pi(c.yaw - w.x.yaw);
            assert!(
                lead <= 0.4 + 1e-5
                    && (lead >= 0.2 - 1e-5
                        || !matches!(
                            w.s,
                            AutoState::RandomWalk(RandomWalk {
                                phase: WalkPhase::Spiral { .. },
                                ..
                            })
                        )),
                "lead {lead}"
            );
            steps += 1;
            assert!(steps < 10_000);
        }
        // The spiral lasted its total: about total / 0.01 steps.
        assert!(
            (steps as f32 - total / 0.01).abs() < 3.0,
            "{steps} vs {total}"
        );
        assert!(matches!(
            w.s,
            AutoState::RandomWalk(RandomWalk {
                phase: WalkPhase::Straight { .. },
                ..
            })
        ));
    }

    #[test]
    fn wall_turn_then_explore() {
        let mut w = World::new(AutoMode::BalloonOnly);
        w.x.yaw = 0.3;
        w.x.range_cm = Some(200.0);
        let c = w.run(5);
        assert!((c.yaw - (0.3 + PI / 2.0)).abs() < 1e-5);
        assert_eq!(c.forward, 0.0);
        // Still facing the wall: keeps turning to the same target.
        let c = w.run(100);
        assert!((c.yaw - (0.3 + PI / 2.0)).abs() < 1e-5);
        // Turned: within 0.5 rad → explore 5 s straight, walls ignored while clear.
        w.x.yaw = 0.3 + PI / 2.0 - 0.4;
        w.x.range_cm = Some(600.0);
        w.run(5);
        let AutoState::RandomWalk(RandomWalk {
            phase: WalkPhase::Explore { until_ms },
            ..
        }) = w.s
        else {
            panic!("explore: {:?}", w.s)
        };
        assert_eq!(until_ms, w.x.now_ms + 5000);
        w.run(5000);
        assert!(matches!(
            w.s,
            AutoState::RandomWalk(RandomWalk {
                phase: WalkPhase::Straight { .. },
                ..
            })
        ));
    }

    #[test]
    fn detection_edge_starts_approach_and_servo_steers() {
        let mut w = World::new(AutoMode::BalloonOnly);
        w.run(100);
        // A tracked but not new detection does not trigger (the original's bug would).
        w.x.seen = seen(180.0, 80.0, 20.0, false);
        w.run(5);
        assert!(w.is_walk());
        w.x.seen = seen(180.0, 60.0, 20.0, true);
        let c = w.run(5);
        let AutoState::MoveToGoal(_) = w.s else {
            panic!("{:?}", w.s)
        };
        // x offset 60 px right → yaw −60·1.3/240 = −0.325 rad.
        assert!((c.yaw + 0.325).abs() < 1e-4, "{}", c.yaw);
        assert_eq!(c.forward, 0.0, "off-centre: turn first");
        // Centred and above the aim point (y_thresh 0.49 → 78.4 px): climb and go.
        w.x.seen = seen(125.0, 50.0, 20.0, true);
        let c = w.run(5);
        assert!((c.forward - 0.21).abs() < 1e-6);
        assert!(
            (c.height - (2.0 + 1.4 * 28.4 / 160.0)).abs() < 1e-4,
            "{}",
            c.height
        );
    }

    #[test]
    fn target_lost_mid_approach_returns_to_walk() {
        let mut w = World::new(AutoMode::BalloonOnly);
        w.x.seen = seen(120.0, 80.0, 20.0, true);
        w.run(5);
        assert!(matches!(w.s, AutoState::MoveToGoal(_)));
        w.x.seen = seen(120.0, 80.0, 30.0, false);
        w.run(200);
        assert!(matches!(w.s, AutoState::MoveToGoal(_)), "still tracked");
        w.x.seen = None;
        w.run(5);
        assert!(w.is_walk());
    }

    #[test]
    fn close_balloon_charges_and_counts_captures_then_toggles() {
        let mut w = World::new(AutoMode::Alternate);
        assert_eq!(w.m.target, Target::Balloon);
        for capture in 1..=3u16 {
            w.x.seen = seen(120.0, 80.0, 20.0, true);
            w.run(5);
            assert!(matches!(w.s, AutoState::MoveToGoal(_)));
            // Close (70 px ≥ 0.4·160 = 64) but off-centre: keep approaching.
            w.x.seen = seen(150.0, 80.0, 70.0, true);
            w.run(5);
            assert!(matches!(w.s, AutoState::MoveToGoal(_)));
            w.x.seen = seen(121.0, 80.0, 70.0, true);
            let c = w.run(5);
            assert!(matches!(w.s, AutoState::PassThroughGoal(_)));
            assert!((c.forward - 0.5).abs() < 1e-6);
            w.x.seen = None;
            w.run(5995);
            assert!(
                matches!(w.s, AutoState::PassThroughGoal(_)),
                "charge lasts 6 s"
            );
            w.run(10);
            assert!(w.is_walk());
            if capture < 3 {
                assert_eq!(w.m.captures, capture);
                assert_eq!(w.m.target, Target::Balloon);
            }
        }
        assert_eq!(w.m.target, Target::Goal, "3 captures toggle to the goal");
        assert_eq!(w.m.captures, 0);
    }

    #[test]
    fn goal_charge_rises_at_eighty_percent() {
        let mut w = World::new(AutoMode::GoalOnly);
        w.x.height = 9.0;
        w.x.seen = seen(120.0, 88.0, 20.0, true);
        w.run(5);
        w.x.seen = seen(120.0, 88.0, 140.0, true); // 140 ≥ 0.85·160
        w.run(5);
        let AutoState::PassThroughGoal(pt) = w.s else {
            panic!("{:?}", w.s)
        };
        let c = w.run(11_990);
        assert!(
            (c.height - 9.0).abs() < 1e-4,
            "no rise before 80 %: {}",
            c.height
        );
        let c = w.run(20);
        assert!(
            (c.height - 11.0).abs() < 1e-4,
            "rise 2 m at 80 %: {}",
            c.height
        );
        assert_eq!(pt.start_height, 9.0);
        w.x.seen = None;
        w.run(3000);
        assert!(w.is_walk());
        assert_eq!(w.m.target, Target::Goal, "GoalOnly never toggles");
        assert_eq!(w.m.captures, 1);
    }

    #[test]
    fn timeout_in_mode_toggles_target() {
        let mut w = World::new(AutoMode::Alternate);
        w.run(120_000);
        assert_eq!(w.m.target, Target::Balloon);
        w.run(10);
        assert_eq!(w.m.target, Target::Goal);
        assert!(w.is_walk());
        let AutoState::RandomWalk(rw) = w.s else {
            unreachable!()
        };
        assert_eq!(rw.target, Target::Goal);
    }

    #[test]
    fn height_setpoint_stays_in_the_band() {
        let mut w = World::new(AutoMode::BalloonOnly);
        w.x.height = 30.0; // far above the balloon band (2 ± 3 m)
        w.s = AutoState::RandomWalk(RandomWalk::enter(&w.p, &w.m, &mut w.rng, &w.x));
        let c = w.run(5);
        assert!((c.height - 2.0).abs() < 1e-6);
        // Visual servo asking for a big climb is limited by the band too.
        w.x.height = 4.9;
        w.x.seen = seen(120.0, 0.0, 10.0, true);
        w.run(5);
        let c = w.run(5);
        assert!(
            c.height <= 5.0 + 1e-6 || (c.height - 2.0).abs() < 1e-6,
            "{}",
            c.height
        );
    }
}
