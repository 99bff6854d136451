//! The airtime plan, sans-IO: how much of each radio channel the swarm uses, and which
//! telemetry rate each blimp should send at so that no channel passes its budget.
//!
//! ESP-NOW channels are shared media. One channel carries about 600 unicast frames per
//! second (a 100-byte unicast with its MAC acknowledgement takes ≈ 1.67 ms). Every frame
//! counts: telemetry, heartbeats and camera grids from the blimps, and what the station
//! sends (the Manual stream at 25 Hz, commands, their retries, parameter traffic,
//! broadcasts). The swarm state measures all of it per blimp with [`RateMeter`]s and hands
//! [`ChannelLoad`]s to the [`Planner`] once a second.
//!
//! The policy (also in `docs/airtime.md`):
//! - The *demand* of a channel is what it would carry with every blimp at its nominal
//!   telemetry rate: broadcasts + each blimp's measured non-telemetry frames (both
//!   directions) + each blimp's nominal telemetry rate.
//! - A channel is throttled when its demand passes `threshold` (60 %) of the capacity, and
//!   stays throttled until the demand falls below `restore_below` (50 %): hysteresis, so a
//!   channel near the line does not flap.
//! - While throttled, blimps held in Manual keep their nominal rate (the operator is
//!   driving them); every other blimp gets the same rate *L*, the highest whole number of
//!   Hz that brings the demand to ≤ `threshold` (water-filling: a blimp whose nominal rate
//!   is below *L* keeps it), never below `floor_hz`. A channel whose fixed load alone is
//!   over budget stays over it at the floor: the plan says so (`over_budget`).
//! - *L* goes down as soon as the budget needs it; it goes up only when the budget has
//!   `raise_margin` to spare beyond the next whole Hz, so measurement noise does not make it
//!   oscillate.

/// Tuning of the plan (the `[airtime]` section of the station's settings file).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AirtimeConfig {
    /// Unicast frames per second a channel carries.
    pub capacity_fps: f32,
    /// Share of the capacity the plan keeps each channel under (0.60).
    pub threshold: f32,
    /// A throttled channel is restored when its demand falls below this share (0.50).
    pub restore_below: f32,
    /// Lowest telemetry rate the plan gives a blimp, Hz.
    pub floor_hz: f32,
    /// Spare share needed before a throttled rate is raised (0.03).
    pub raise_margin: f32,
    /// How often the plan is recomputed, ms.
    pub period_ms: u64,
}

impl Default for AirtimeConfig {
    fn default() -> Self {
        AirtimeConfig {
            capacity_fps: 600.0,
            threshold: 0.60,
            restore_below: 0.50,
            floor_hz: 2.0,
            raise_margin: 0.03,
            period_ms: 1000,
        }
    }
}

/// One blimp's load on its channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlimpLoad {
    /// The telemetry rate the blimp sends when not throttled, Hz.
    pub nominal_hz: f32,
    /// Held in Manual: keeps its nominal rate.
    pub manual: bool,
    /// Everything else it costs, frames/s, both directions (heartbeats, grids, commands,
    /// the Manual stream, retries, parameter traffic).
    pub other_fps: f32,
}

/// The load of one channel.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ChannelLoad {
    /// Wi-Fi channel.
    pub channel: u8,
    /// The blimps on it.
    pub blimps: Vec<BlimpLoad>,
    /// Frames not owed to one blimp (broadcasts), frames/s.
    pub shared_fps: f32,
}

impl ChannelLoad {
    /// Frames/s with every blimp at its nominal telemetry rate.
    pub fn demand_fps(&self) -> f32 {
        self.shared_fps
            + self
                .blimps
                .iter()
                .map(|b| b.other_fps + b.nominal_hz)
                .sum::<f32>()
    }
}

/// The plan of one channel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChannelPlan {
    /// Wi-Fi channel.
    pub channel: u8,
    /// Telemetry rates are lowered.
    pub throttled: bool,
    /// The rate of a blimp not in Manual, Hz (its nominal rate when not throttled: the
    /// highest nominal rate on the channel).
    pub telemetry_hz: f32,
    /// Frames/s with every blimp at its nominal rate.
    pub demand_fps: f32,
    /// Frames/s with the planned rates.
    pub planned_fps: f32,
    /// Even at the floor rate the channel stays over the threshold.
    pub over_budget: bool,
}

impl ChannelPlan {
    /// The rate blimp `b` of this channel should send at, Hz.
    pub fn rate_for(&self, b: &BlimpLoad) -> f32 {
        if !self.throttled || b.manual {
            b.nominal_hz
        } else {
            b.nominal_hz.min(self.telemetry_hz)
        }
    }
}

/// The planner: remembers which channels are throttled and at which rate (hysteresis).
#[derive(Debug, Clone, Default)]
pub struct Planner {
    /// The configuration.
    pub cfg: AirtimeConfig,
    state: Vec<(u8, f32)>,
}

/// Frames/s on a channel if every non-Manual blimp is capped at `level` Hz.
fn load_at(load: &ChannelLoad, level: f32) -> f32 {
    load.shared_fps
        + load
            .blimps
            .iter()
            .map(|b| {
                b.other_fps
                    + if b.manual {
                        b.nominal_hz
                    } else {
                        b.nominal_hz.min(level)
                    }
            })
            .sum::<f32>()
}

/// The highest whole level (Hz) ≥ `floor` whose load is ≤ `limit`, capped at `top`; `None`
/// when even `floor` is over.
fn best_level(load: &ChannelLoad, limit: f32, floor: f32, top: f32) -> Option<f32> {
    if load_at(load, floor) > limit {
        return None;
    }
    let mut l = top.floor().max(floor);
    while l > floor && load_at(load, l) > limit {
        l -= 1.0;
    }
    Some(l.max(floor))
}

impl Planner {
    /// A planner with `cfg`.
    pub fn new(cfg: AirtimeConfig) -> Self {
        Planner {
            cfg,
            state: Vec::new(),
        }
    }

    /// The throttled rate of `channel`, if it is throttled.
    pub fn throttled(&self, channel: u8) -> Option<f32> {
        self.state
            .iter()
            .find(|(c, _)| *c == channel)
            .map(|(_, l)| *l)
    }

    /// Forget every channel (the swarm was reset).
    pub fn reset(&mut self) {
        self.state.clear();
    }

    /// Plan every channel of `loads` (channels not listed are forgotten).
    pub fn plan(&mut self, loads: &[ChannelLoad]) -> Vec<ChannelPlan> {
        let cap = self.cfg.capacity_fps.max(1.0);
        let limit = self.cfg.threshold * cap;
        let floor = self.cfg.floor_hz.max(0.0);
        let mut next = Vec::with_capacity(loads.len());
        let mut plans = Vec::with_capacity(loads.len());
        for load in loads {
            let demand = load.demand_fps();
            let top = load
                .blimps
                .iter()
                .map(|b| b.nominal_hz)
                .fold(0.0f32, f32::max);
            let was = self.throttled(load.channel);
            let throttle = match was {
                None => demand > limit,
                Some(_) => demand >= self.cfg.restore_below * cap,
            };
            if !throttle || top <= floor {
                plans.push(ChannelPlan {
                    channel: load.channel,
                    throttled: false,
                    telemetry_hz: top,
                    demand_fps: demand,
                    planned_fps: demand,
                    over_budget: demand > limit,
                });
                continue;
            }
            let (level, over) = match best_level(load, limit, floor, top) {
                None => (floor, true),
                Some(l) => match was {
                    // Raise only with a margin to spare; lower at once.
                    Some(old) if l > old => {
                        let strict = limit - self.cfg.raise_margin * cap;
                        let raised = best_level(load, strict, floor, top).unwrap_or(floor);
                        (raised.max(old).min(l), false)
                    }
                    _ => (l, false),
                },
            };
            next.push((load.channel, level));
            plans.push(ChannelPlan {
                channel: load.channel,
                throttled: true,
                telemetry_hz: level,
                demand_fps: demand,
                planned_fps: load_at(load, level),
                over_budget: over,
            });
        }
        self.state = next;
        plans
    }
}

/// Frames counted in time slots, giving a rate over the last `SLOTS − 1` whole slots and the
/// current partial one (4 s).
#[derive(Debug, Clone, Default)]
pub struct RateMeter {
    counts: [u32; SLOTS],
    head: u64,
    first: Option<u64>,
}

/// Slots of a [`RateMeter`].
pub const SLOTS: usize = 17;
/// Length of a slot, ms (the window is 4 s: a 2 Hz heartbeat is measured within ±0.25 Hz).
pub const SLOT_MS: u64 = 250;

impl RateMeter {
    fn roll(&mut self, now: u64) {
        let slot = now / SLOT_MS;
        if slot > self.head {
            let gap = (slot - self.head).min(SLOTS as u64);
            for k in 1..=gap {
                self.counts[((self.head + k) % SLOTS as u64) as usize] = 0;
            }
            self.head = slot;
        }
    }

    /// Count `n` frames at `now` (ms).
    #[inline]
    pub fn add(&mut self, now: u64, n: u32) {
        if self.first.is_none() {
            self.first = Some(now);
            self.head = now / SLOT_MS;
        }
        self.roll(now);
        let i = (self.head % SLOTS as u64) as usize;
        self.counts[i] = self.counts[i].saturating_add(n);
    }

    /// Frames per second at `now`, over the last four seconds (or since the first frame).
    pub fn rate(&self, now: u64) -> f32 {
        let Some(first) = self.first else { return 0.0 };
        let slot = now / SLOT_MS;
        let mut sum = 0u64;
        for back in 0..SLOTS as u64 {
            let Some(s) = slot.checked_sub(back) else {
                break;
            };
            if s > self.head || self.head - s >= SLOTS as u64 {
                continue;
            }
            sum += u64::from(self.counts[(s % SLOTS as u64) as usize]);
        }
        let window = (SLOTS as u64 - 1) * SLOT_MS + now % SLOT_MS;
        let span = now.saturating_sub(first).clamp(SLOT_MS, window.max(1));
        sum as f32 * 1000.0 / span as f32
    }
}

/// Transmit classes of a dongle (`Priority` indices: EStop, Manual, Command, Param, Bulk).
pub const CLASSES: usize = 5;

/// The one pacer of a dongle's transmit queues: credit from the dongle's send statuses.
///
/// The dongle keeps one FIFO of [`mochi_proto::serial::Priority`] class `k` at most `depth`
/// frames deep (8 on the mochi dongle) and answers every `Send` with exactly one
/// `SendStatus`, at once when it refuses it (`QueueFull`) or when the frame left the radio.
/// The pacer lets at most `depth` frames of a class be unanswered on the dongle; the rest
/// wait here, in their class, and leave in class order (EStop first) as answers come back,
/// so the dongle never drops a frame for a full queue. Each frame handed to the dongle gets
/// a serial `seq` of the pacer's own (unique among those in flight), mapped back to the
/// sender's tag when its status arrives. Every sender of radio work (e-stop, commands,
/// parameter pushes, Manual, the driver's own announcements) goes through the one pacer of
/// its link's driver.
///
/// A status that never comes (a serial frame lost) would hold a credit forever: entries
/// older than `expire_ms` are given up. After a dongle reboot or reconnection, call
/// [`Pacer::reset`] (its queues are empty again).
#[derive(Debug, Clone)]
pub struct Pacer<T> {
    depth: usize,
    expire_ms: u64,
    waiting: [std::collections::VecDeque<(u16, T)>; CLASSES],
    /// Wire seq → (class, sender's tag, time handed over).
    in_flight: std::collections::HashMap<u16, (usize, u16, u64)>,
    outstanding: [usize; CLASSES],
    next_seq: u16,
    /// Frames given up (no status within `expire_ms`).
    pub expired: u64,
}

impl<T> Pacer<T> {
    /// A pacer for queues `depth` deep; statuses older than `expire_ms` are given up.
    pub fn new(depth: usize, expire_ms: u64) -> Self {
        Pacer {
            depth: depth.max(1),
            expire_ms,
            waiting: Default::default(),
            in_flight: std::collections::HashMap::new(),
            outstanding: [0; CLASSES],
            next_seq: 0,
            expired: 0,
        }
    }

    /// Queue `item` (tagged `tag` by its sender) in `class` (clamped to the last class).
    pub fn push(&mut self, class: usize, tag: u16, item: T) {
        self.waiting[class.min(CLASSES - 1)].push_back((tag, item));
    }

    /// The next frame the dongle has room for, highest class first, with the serial seq to
    /// send it under; it counts as on the dongle until [`Pacer::on_status`].
    pub fn pop(&mut self, now_ms: u64) -> Option<(u16, T)> {
        let k = (0..CLASSES)
            .find(|&k| self.outstanding[k] < self.depth && !self.waiting[k].is_empty())?;
        let (tag, item) = self.waiting[k].pop_front()?;
        let mut seq = self.next_seq;
        while self.in_flight.contains_key(&seq) {
            seq = seq.wrapping_add(1);
        }
        self.next_seq = seq.wrapping_add(1);
        self.in_flight.insert(seq, (k, tag, now_ms));
        self.outstanding[k] += 1;
        Some((seq, item))
    }

    /// The dongle answered serial seq `seq`: its credit is back. Returns the sender's tag,
    /// `None` for a seq the pacer did not hand out (or gave up).
    pub fn on_status(&mut self, seq: u16) -> Option<u16> {
        let (k, tag, _) = self.in_flight.remove(&seq)?;
        self.outstanding[k] = self.outstanding[k].saturating_sub(1);
        Some(tag)
    }

    /// Give up frames unanswered for `expire_ms` (their credit comes back).
    pub fn expire(&mut self, now_ms: u64) {
        let limit = self.expire_ms;
        let old: Vec<u16> = self
            .in_flight
            .iter()
            .filter(|(_, (_, _, t))| now_ms.saturating_sub(*t) >= limit)
            .map(|(s, _)| *s)
            .collect();
        for s in old {
            self.on_status(s);
            self.expired += 1;
        }
    }

    /// The dongle's queues are empty again (reboot, reconnection): every credit is back;
    /// waiting frames stay queued.
    pub fn reset(&mut self) {
        self.in_flight.clear();
        self.outstanding = [0; CLASSES];
    }

    /// Frames waiting here.
    pub fn waiting(&self) -> usize {
        self.waiting
            .iter()
            .map(std::collections::VecDeque::len)
            .sum()
    }

    /// Frames on the dongle, not yet answered.
    pub fn in_flight(&self) -> usize {
        self.in_flight.len()
    }

    /// Drop every waiting frame (the link is gone); returns how many.
    pub fn clear(&mut self) -> usize {
        let n = self.waiting();
        for q in &mut self.waiting {
            q.clear();
        }
        n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blimps(n: usize, nominal: f32, other: f32) -> Vec<BlimpLoad> {
        vec![
            BlimpLoad {
                nominal_hz: nominal,
                manual: false,
                other_fps: other,
            };
            n
        ]
    }

    fn chan(n: usize) -> ChannelLoad {
        // 10 Hz telemetry + 2 Hz heartbeat + 1 Hz grid: 13 frames/s each.
        ChannelLoad {
            channel: 1,
            blimps: blimps(n, 10.0, 3.0),
            shared_fps: 0.0,
        }
    }

    #[test]
    fn a_channel_under_sixty_percent_is_left_alone() {
        let mut p = Planner::default();
        // 20 blimps: 260 frames/s = 43 %.
        let plan = p.plan(&[chan(20)])[0];
        assert!(!plan.throttled);
        assert_eq!(plan.telemetry_hz, 10.0);
        assert!((plan.demand_fps - 260.0).abs() < 1e-3);
        assert_eq!(plan.rate_for(&chan(20).blimps[0]), 10.0);
    }

    #[test]
    fn passing_sixty_percent_lowers_every_rate_evenly_to_fit() {
        let mut p = Planner::default();
        // 40 blimps: 520 frames/s = 87 % > 60 %. Budget 360 − 40×3 = 240 → 6 Hz each.
        let plan = p.plan(&[chan(40)])[0];
        assert!(plan.throttled && !plan.over_budget);
        assert_eq!(plan.telemetry_hz, 6.0);
        assert!(plan.planned_fps <= 360.0 + 1e-3, "{plan:?}");
        // The next whole Hz would not fit.
        assert!(load_at(&chan(40), 7.0) > 360.0);
    }

    #[test]
    fn manual_blimps_keep_their_full_rate_and_the_others_pay_for_it() {
        let mut p = Planner::default();
        let mut l = chan(40);
        // Two blimps driven in Manual: their 25 Hz stream costs 25 frames/s each, on top.
        for b in l.blimps.iter_mut().take(2) {
            b.manual = true;
            b.other_fps += 25.0;
        }
        let plan = p.plan(&[l.clone()])[0];
        assert!(plan.throttled);
        assert_eq!(plan.rate_for(&l.blimps[0]), 10.0);
        // 360 − 40×3 − 50 − 2×10 = 170 over 38 blimps → 4 Hz.
        assert_eq!(plan.telemetry_hz, 4.0);
        assert_eq!(plan.rate_for(&l.blimps[5]), 4.0);
        assert!(plan.planned_fps <= 360.0);
    }

    #[test]
    fn the_rate_never_goes_below_the_floor_and_the_plan_says_it_is_over() {
        let mut p = Planner::default();
        // 100 blimps on one channel: even 2 Hz is 100×(3+2) = 500 > 360.
        let plan = p.plan(&[chan(100)])[0];
        assert!(plan.throttled && plan.over_budget);
        assert_eq!(plan.telemetry_hz, 2.0);
    }

    #[test]
    fn hysteresis_restores_only_below_fifty_percent() {
        let mut p = Planner::default();
        assert!(p.plan(&[chan(40)])[0].throttled);
        // 25 blimps: demand 325 = 54 % (under 60 %, over 50 %): stays throttled.
        let plan = p.plan(&[chan(25)])[0];
        assert!(plan.throttled, "{plan:?}");
        assert!(plan.telemetry_hz >= 6.0);
        // 22 blimps: 286 = 48 %: restored to the nominal rate.
        let plan = p.plan(&[chan(22)])[0];
        assert!(!plan.throttled);
        assert_eq!(plan.telemetry_hz, 10.0);
        // And a fresh channel at 54 % is not throttled in the first place.
        let mut q = Planner::default();
        assert!(!q.plan(&[chan(25)])[0].throttled);
    }

    #[test]
    fn a_rate_goes_down_at_once_but_up_only_with_a_margin() {
        let mut p = Planner::default();
        assert_eq!(p.plan(&[chan(40)])[0].telemetry_hz, 6.0);
        // More load: lowered at once.
        let mut l = chan(40);
        l.shared_fps = 40.0;
        assert_eq!(p.plan(&[l.clone()])[0].telemetry_hz, 5.0);
        // Back to the first load: 6 Hz fits exactly (360 of 360), but not with 3 % to spare.
        let mut l2 = chan(40);
        l2.shared_fps = 0.0;
        assert_eq!(p.plan(&[l2.clone()])[0].telemetry_hz, 5.0);
        // Clearly less load: raised.
        l2.shared_fps = -30.0;
        assert!(p.plan(&[l2])[0].telemetry_hz >= 6.0);
    }

    #[test]
    fn channels_are_planned_independently() {
        let mut p = Planner::default();
        let mut a = chan(40);
        a.channel = 1;
        let mut b = chan(10);
        b.channel = 6;
        let plans = p.plan(&[a, b]);
        assert!(plans[0].throttled);
        assert!(!plans[1].throttled);
        assert_eq!(p.throttled(1), Some(6.0));
        assert_eq!(p.throttled(6), None);
    }

    #[test]
    fn a_blimp_below_the_level_keeps_its_own_rate() {
        let mut p = Planner::default();
        let mut l = chan(40);
        l.blimps[0].nominal_hz = 1.0;
        let plan = p.plan(&[l.clone()])[0];
        assert_eq!(plan.rate_for(&l.blimps[0]), 1.0);
        assert!(plan.planned_fps <= 360.0);
    }

    #[test]
    fn the_meter_measures_a_steady_rate_and_forgets_silence() {
        let mut m = RateMeter::default();
        // 10 Hz for 5 s.
        for k in 0..50 {
            m.add(k * 100, 1);
        }
        let r = m.rate(4_999);
        assert!((r - 10.0).abs() < 1.0, "{r}");
        // Then silence: after the window the rate is zero.
        assert_eq!(m.rate(10_000), 0.0);
        // Early on, the rate is over the time since the first frame.
        let mut e = RateMeter::default();
        for k in 0..5 {
            e.add(k * 100, 1);
        }
        let r = e.rate(499);
        assert!((r - 10.0).abs() < 2.5, "{r}");
    }

    #[test]
    fn the_pacer_never_overfills_a_class_and_sends_estop_first() {
        let mut p: Pacer<u32> = Pacer::new(8, 1000);
        for i in 0..20 {
            p.push(3, 100 + i as u16, i);
        }
        for i in 0..10 {
            p.push(0, 200 + i as u16, 1000 + i);
        }
        let mut sent = vec![];
        while let Some((seq, item)) = p.pop(0) {
            sent.push((seq, item));
        }
        // Eight of each class, EStop first.
        assert_eq!(sent.len(), 16);
        assert!(sent[..8].iter().all(|(_, i)| *i >= 1000));
        assert_eq!(p.waiting(), 14);
        // One EStop answered: exactly one more EStop frame goes.
        let (seq0, _) = sent[0];
        assert_eq!(p.on_status(seq0), Some(200));
        assert_eq!(p.on_status(seq0), None, "answered once");
        assert_eq!(p.pop(0).map(|(_, i)| i), Some(1008));
        assert_eq!(p.pop(0), None);
        // Unanswered frames are given up after the expiry; a reset frees everything.
        p.expire(999);
        assert_eq!(p.in_flight(), 16);
        p.expire(1000);
        assert_eq!((p.in_flight(), p.expired), (0, 16));
        while p.pop(1000).is_some() {}
        p.reset();
        assert_eq!(p.in_flight(), 0);
        assert!(p.pop(1000).is_some());
    }
}
