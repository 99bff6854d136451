//! The swarm's order, filters and layout: which blimps need attention and why, sorting by
//! name, attention, battery, loss or age, and filtering by attention, mode and name.

use std::cmp::Ordering;

use mochi_api::types::BlimpView;
use mochi_api::{EstopState, Mode};

/// Below this battery voltage a blimp needs attention (the station warns at the same level).
pub const LOW_BATTERY_V: f32 = 3.6;
/// From this windowed loss (the worse direction) a blimp needs attention.
pub const HIGH_LOSS: f32 = 0.2;

/// Why a blimp needs the operator, most urgent first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Attention {
    /// Not heard within its timeout.
    Offline,
    /// An e-stop it has not confirmed (pending, sent without confirmation, unreachable).
    Estop,
    /// Battery below [`LOW_BATTERY_V`].
    Battery,
    /// Windowed loss at or above [`HIGH_LOSS`].
    Loss,
    /// Its parameters differ from the last profile pushed, or its table from the station's.
    Drift,
}

impl Attention {
    /// The word shown on screen.
    pub fn name(self) -> &'static str {
        match self {
            Attention::Offline => "offline",
            Attention::Estop => "e-stop unconfirmed",
            Attention::Battery => "low battery",
            Attention::Loss => "high loss",
            Attention::Drift => "param drift",
        }
    }
}

/// What about `b` needs the operator, most urgent first (empty: nothing).
pub fn attention(b: &BlimpView) -> Vec<Attention> {
    let mut v = Vec::new();
    if !b.online {
        v.push(Attention::Offline);
    }
    if matches!(
        b.estop,
        EstopState::Pending | EstopState::Sent | EstopState::Unreachable
    ) {
        v.push(Attention::Estop);
    }
    if b.battery_v.is_some_and(|x| x < LOW_BATTERY_V) {
        v.push(Attention::Battery);
    }
    if b.online && b.link.rx_loss.max(b.link.tx_loss) >= HIGH_LOSS {
        v.push(Attention::Loss);
    }
    if b.params.drift || b.params.schema_drift {
        v.push(Attention::Drift);
    }
    v
}

/// The order of the swarm's rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SortKey {
    /// Roster order (the row numbers).
    #[default]
    Roster,
    /// By name, A to Z.
    Name,
    /// The most urgent attention first, then the most reasons.
    Attention,
    /// The lowest battery first (unknown last).
    Battery,
    /// The highest windowed loss first (offline first).
    Loss,
    /// The longest since last heard first (never heard first).
    Age,
}

impl SortKey {
    /// Every order, in the order `o` steps through them.
    pub const ALL: [SortKey; 6] = [
        SortKey::Roster,
        SortKey::Name,
        SortKey::Attention,
        SortKey::Battery,
        SortKey::Loss,
        SortKey::Age,
    ];

    /// The word shown on screen.
    pub fn name(self) -> &'static str {
        match self {
            SortKey::Roster => "roster",
            SortKey::Name => "name",
            SortKey::Attention => "attention",
            SortKey::Battery => "battery",
            SortKey::Loss => "loss",
            SortKey::Age => "age",
        }
    }

    /// The order after this one.
    pub fn next(self) -> SortKey {
        let i = SortKey::ALL.iter().position(|k| *k == self).unwrap_or(0);
        SortKey::ALL[(i + 1) % SortKey::ALL.len()]
    }

    /// Sort snapshot indices `v` of `blimps` (ties in roster order).
    pub fn sort(self, v: &mut [usize], blimps: &[BlimpView]) {
        let by = |a: &usize, b: &usize| -> Ordering {
            let (x, y) = (&blimps[*a], &blimps[*b]);
            let o = match self {
                SortKey::Roster => Ordering::Equal,
                SortKey::Name => x.label().to_lowercase().cmp(&y.label().to_lowercase()),
                SortKey::Attention => {
                    let (p, q) = (attention(x), attention(y));
                    // An empty list sorts after every reason.
                    let first = |l: &[Attention]| l.first().map_or(u8::MAX, |a| *a as u8);
                    first(&p)
                        .cmp(&first(&q))
                        .then_with(|| q.len().cmp(&p.len()))
                }
                SortKey::Battery => {
                    let v = |b: &BlimpView| b.battery_v.unwrap_or(f32::INFINITY);
                    v(x).total_cmp(&v(y))
                }
                SortKey::Loss => {
                    let v = |b: &BlimpView| match b.online {
                        true => b.link.rx_loss.max(b.link.tx_loss),
                        false => f32::INFINITY,
                    };
                    v(y).total_cmp(&v(x))
                }
                SortKey::Age => {
                    let v = |b: &BlimpView| b.link.age_ms.unwrap_or(u64::MAX);
                    v(y).cmp(&v(x))
                }
            };
            o.then(a.cmp(b))
        };
        v.sort_by(by);
    }
}

/// Which modes the swarm shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ModeFilter {
    /// Every mode.
    #[default]
    All,
    /// Autonomy (auto, auto_balloon, auto_goal).
    Auto,
    /// Manual.
    Manual,
    /// Stopped.
    Stop,
    /// Landing.
    Land,
}

impl ModeFilter {
    /// Every filter, in the order `F` steps through them.
    pub const ALL: [ModeFilter; 5] = [
        ModeFilter::All,
        ModeFilter::Auto,
        ModeFilter::Manual,
        ModeFilter::Stop,
        ModeFilter::Land,
    ];

    /// The word shown on screen.
    pub fn name(self) -> &'static str {
        match self {
            ModeFilter::All => "all",
            ModeFilter::Auto => "auto",
            ModeFilter::Manual => "manual",
            ModeFilter::Stop => "stop",
            ModeFilter::Land => "land",
        }
    }

    /// The filter after this one.
    pub fn next(self) -> ModeFilter {
        let i = ModeFilter::ALL.iter().position(|k| *k == self).unwrap_or(0);
        ModeFilter::ALL[(i + 1) % ModeFilter::ALL.len()]
    }

    /// `b` reports a mode this filter shows.
    pub fn admits(self, b: &BlimpView) -> bool {
        let m = b.mode;
        match self {
            ModeFilter::All => true,
            ModeFilter::Auto => matches!(m, Some(Mode::Auto | Mode::AutoBalloon | Mode::AutoGoal)),
            ModeFilter::Manual => m == Some(Mode::Manual),
            ModeFilter::Stop => m == Some(Mode::Stop),
            ModeFilter::Land => m == Some(Mode::Land),
        }
    }
}

/// How the swarm is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Layout {
    /// One row per blimp with every column.
    #[default]
    Table,
    /// One cell per blimp coloured by its state, and the selected blimp's row.
    Grid,
}
