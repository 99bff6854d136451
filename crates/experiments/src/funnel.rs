//! The capture funnel: where a blimp's task time goes and how far each try gets.
//!
//! Per blimp and run: **approaches** (the brain entering its visual-servo approach,
//! `MoveToGoal`, on a balloon), **charges** (entering the charge, `PassThroughGoal`, on a
//! balloon), **captures** (a balloon in the blimp's net, the world's `Capture` event) and
//! **deliveries** (the world's `Delivery` event); the goal's approaches and charges beside
//! them; and the task time spent in each [`AutonomyState`]. A capture need not follow a
//! charge (the approach alone can net a balloon) and the shares add up to 1.

use mochi_blimp::autonomy::{AutoState, Target};
use mochi_blimp::supervisor::Phase;

/// What a blimp's autonomy is doing: the state and the target it is after.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AutonomyState {
    /// Lévy-walk search for balloons (`RandomWalk`).
    SearchBalloon,
    /// Visual-servo approach to a balloon (`MoveToGoal`).
    ApproachBalloon,
    /// Charge at a balloon (`PassThroughGoal`).
    ChargeBalloon,
    /// Search for a goal hoop.
    SearchGoal,
    /// Approach to a goal hoop.
    ApproachGoal,
    /// Charge through a goal hoop.
    ChargeGoal,
    /// Anything that is not autonomy (boot, arming, landing, manual, e-stop, service).
    Other,
}

impl AutonomyState {
    /// Every state, in the order of the CSV columns.
    pub const ALL: [AutonomyState; 7] = [
        AutonomyState::SearchBalloon,
        AutonomyState::ApproachBalloon,
        AutonomyState::ChargeBalloon,
        AutonomyState::SearchGoal,
        AutonomyState::ApproachGoal,
        AutonomyState::ChargeGoal,
        AutonomyState::Other,
    ];

    /// The state a supervisor phase is in.
    pub fn of(phase: &Phase) -> Self {
        let t = |target: Target, balloon: Self, goal: Self| match target {
            Target::Balloon => balloon,
            Target::Goal => goal,
        };
        match phase {
            Phase::Auto(AutoState::RandomWalk(s)) => {
                t(s.target, Self::SearchBalloon, Self::SearchGoal)
            }
            Phase::Auto(AutoState::MoveToGoal(s)) => {
                t(s.target, Self::ApproachBalloon, Self::ApproachGoal)
            }
            Phase::Auto(AutoState::PassThroughGoal(s)) => {
                t(s.target, Self::ChargeBalloon, Self::ChargeGoal)
            }
            _ => Self::Other,
        }
    }

    /// Column name (`search_balloon`, …).
    pub fn name(self) -> &'static str {
        match self {
            AutonomyState::SearchBalloon => "search_balloon",
            AutonomyState::ApproachBalloon => "approach_balloon",
            AutonomyState::ChargeBalloon => "charge_balloon",
            AutonomyState::SearchGoal => "search_goal",
            AutonomyState::ApproachGoal => "approach_goal",
            AutonomyState::ChargeGoal => "charge_goal",
            AutonomyState::Other => "other",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// One blimp's funnel over a run (or a sum of them).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Funnel {
    /// Approaches to a balloon.
    pub approaches: u32,
    /// Charges at a balloon.
    pub charges: u32,
    /// Captures.
    pub captures: u32,
    /// Deliveries.
    pub deliveries: u32,
    /// Approaches to a goal hoop.
    pub goal_approaches: u32,
    /// Charges through a goal hoop.
    pub goal_charges: u32,
    /// Task time in each state of [`AutonomyState::ALL`], s.
    pub time_s: [f64; 7],
}

impl Funnel {
    /// Adds `o`'s counts and times to these.
    pub fn add(&mut self, o: &Funnel) {
        self.approaches += o.approaches;
        self.charges += o.charges;
        self.captures += o.captures;
        self.deliveries += o.deliveries;
        self.goal_approaches += o.goal_approaches;
        self.goal_charges += o.goal_charges;
        for (a, b) in self.time_s.iter_mut().zip(o.time_s) {
            *a += b;
        }
    }

    /// Total task time, s.
    pub fn total_s(&self) -> f64 {
        self.time_s.iter().sum()
    }

    /// Share of the task time in each state (zeros when no time was counted).
    pub fn shares(&self) -> [f64; 7] {
        let total = self.total_s();
        self.time_s
            .map(|t| if total > 0.0 { t / total } else { 0.0 })
    }

    /// Share of the task time in `state`.
    pub fn share(&self, state: AutonomyState) -> f64 {
        self.shares()[state.index()]
    }
}

/// Follows every blimp of a run, step by step, and keeps their funnels.
#[derive(Clone, Debug)]
pub struct FunnelTracker {
    state: Vec<AutonomyState>,
    funnels: Vec<Funnel>,
}

impl FunnelTracker {
    /// For `blimps` blimps whose states are `initial`.
    pub fn new(initial: impl IntoIterator<Item = AutonomyState>) -> Self {
        let state: Vec<AutonomyState> = initial.into_iter().collect();
        Self {
            funnels: vec![Funnel::default(); state.len()],
            state,
        }
    }

    /// Blimp `i` is in `now` after a step of `dt_s` seconds: counts an entry into an
    /// approach or a charge and adds the step's time to the state.
    pub fn observe(&mut self, i: usize, now: AutonomyState, dt_s: f64) {
        let (Some(prev), Some(f)) = (self.state.get_mut(i), self.funnels.get_mut(i)) else {
            return;
        };
        if now != *prev {
            match now {
                AutonomyState::ApproachBalloon => f.approaches += 1,
                AutonomyState::ChargeBalloon => f.charges += 1,
                AutonomyState::ApproachGoal => f.goal_approaches += 1,
                AutonomyState::ChargeGoal => f.goal_charges += 1,
                _ => {}
            }
            *prev = now;
        }
        f.time_s[now.index()] += dt_s;
    }

    /// Blimp `i` captured a balloon.
    pub fn capture(&mut self, i: usize) {
        if let Some(f) = self.funnels.get_mut(i) {
            f.captures += 1;
        }
    }

    /// Blimp `i` delivered a balloon.
    pub fn delivery(&mut self, i: usize) {
        if let Some(f) = self.funnels.get_mut(i) {
            f.deliveries += 1;
        }
    }

    /// The funnels, one per blimp.
    pub fn into_funnels(self) -> Vec<Funnel> {
        self.funnels
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use AutonomyState::*;

    #[test]
    fn entries_are_counted_once_and_time_goes_to_the_state() {
        let mut t = FunnelTracker::new([SearchBalloon, Other]);
        for s in [
            SearchBalloon,
            ApproachBalloon,
            ApproachBalloon,
            ChargeBalloon,
            SearchBalloon,
        ] {
            t.observe(0, s, 0.5);
        }
        t.observe(0, ApproachBalloon, 0.5);
        t.capture(0);
        t.observe(1, ApproachGoal, 1.0);
        t.delivery(1);
        t.observe(7, ApproachGoal, 1.0); // no such blimp: ignored
        let f = t.into_funnels();
        assert_eq!((f[0].approaches, f[0].charges, f[0].captures), (2, 1, 1));
        assert_eq!((f[1].goal_approaches, f[1].deliveries), (1, 1));
        assert_eq!(f[0].time_s[ApproachBalloon as usize], 1.5);
        assert!((f[0].shares().iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert_eq!(f[1].share(ApproachGoal), 1.0);
        let mut sum = f[0];
        sum.add(&f[1]);
        assert_eq!((sum.approaches, sum.deliveries, sum.total_s()), (2, 1, 4.0));
        assert_eq!(Funnel::default().shares(), [0.0; 7]);
    }
}
