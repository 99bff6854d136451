//! Airtime steering: measures each channel's load, plans it with [`crate::airtime::Planner`]
//! and commands the telemetry rate of the blimps whose rate the plan changes.
//!
//! [`Steering`] holds the plans and says which changes are worth an event; [`RateSteer`] is
//! one blimp's commanded rate (`handle(plan, load, measured, now) -> rate to send`). The
//! swarm state measures the channels and sends the `TelemetryRate` commands.

use super::*;

/// How long a blimp may send well above its commanded rate before the command is resent.
const FOLLOW_MS: Millis = 4000;
/// How far above the commanded rate a blimp counts as not following, Hz.
const FOLLOW_SLACK_HZ: f32 = 2.0;

/// The airtime plans of every channel, and when the next one is due.
#[derive(Debug, Clone)]
pub(super) struct Steering {
    planner: Planner,
    plans: Vec<AirPlanView>,
    next_plan_at: Millis,
    rot: usize,
    /// Broadcast frames sent (they load every channel).
    pub(super) bcast: RateMeter,
}

impl Steering {
    pub(super) fn new(cfg: AirtimeConfig) -> Self {
        Steering {
            planner: Planner::new(cfg),
            plans: Vec::new(),
            next_plan_at: 0,
            rot: 0,
            bcast: RateMeter::default(),
        }
    }

    /// Retune the planner (its hysteresis starts afresh).
    pub(super) fn configure(&mut self, cfg: AirtimeConfig) {
        self.planner = Planner::new(cfg);
    }

    /// The planner's tuning.
    pub(super) fn cfg(&self) -> &AirtimeConfig {
        &self.planner.cfg
    }

    /// The last plan of each channel.
    pub(super) fn plans(&self) -> &[AirPlanView] {
        &self.plans
    }

    /// A plan is due at `now` (the next one is then a period later).
    pub(super) fn due(&mut self, now: Millis) -> bool {
        if now < self.next_plan_at {
            return false;
        }
        self.next_plan_at = now + self.planner.cfg.period_ms.max(1);
        true
    }

    /// The event a channel's new `plan` is worth against its last one: throttled (or
    /// throttled to another rate), or back to full rate. `(level, kind, message)`.
    pub(super) fn announce(
        &self,
        plan: &ChannelPlan,
    ) -> Option<(&'static str, &'static str, String)> {
        let cap = self.planner.cfg.capacity_fps.max(1.0);
        let was = self
            .plans
            .iter()
            .find(|v| v.plan.channel == plan.channel)
            .map(|v| v.plan);
        if plan.throttled && was.is_none_or(|w| !w.throttled || w.telemetry_hz != plan.telemetry_hz)
        {
            let lvl = if plan.over_budget { "warn" } else { "info" };
            let msg = format!(
                "channel {}: airtime demand {:.0} % of {cap:.0} frames/s: telemetry lowered to {} Hz{}",
                plan.channel,
                100.0 * plan.demand_fps / cap,
                plan.telemetry_hz,
                if plan.over_budget {
                    " (the floor; still over budget)"
                } else {
                    ""
                }
            );
            Some((lvl, "airtime_throttle", msg))
        } else if !plan.throttled && was.is_some_and(|w| w.throttled) {
            let msg = format!(
                "channel {}: airtime demand {:.0} %: telemetry back to full rate",
                plan.channel,
                100.0 * plan.demand_fps / cap
            );
            Some(("info", "airtime_restore", msg))
        } else {
            None
        }
    }
}
/// A blimp's telemetry rate as the airtime plan last commanded it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct RateSteer {
    /// The rate commanded (`None`: never lowered, or restored).
    cmd: Option<u8>,
    /// When it was commanded.
    at: Millis,
}

impl RateSteer {
    /// The rate to command now, if any, for a blimp under `plan` with `load`, measured
    /// sending `measured_hz`: a lowered rate when the plan lowers it, its nominal rate when
    /// the plan lifts a lowered one, and the same rate again when the blimp plainly did not
    /// follow (a reboot or a parameter change resets its rate).
    pub(super) fn handle(
        &mut self,
        plan: &ChannelPlan,
        load: &BlimpLoad,
        measured_hz: f32,
        now: Millis,
    ) -> Option<u8> {
        let nominal = load.nominal_hz.round().clamp(0.0, 255.0) as u8;
        let want = plan.rate_for(load).round().clamp(0.0, 255.0) as u8;
        let target = (plan.throttled && want < nominal).then_some(want);
        let send = match (target, self.cmd) {
            (Some(w), Some(c)) if c == w => {
                // Following? Measured well above the plan long after the command: resend.
                now.saturating_sub(self.at) > FOLLOW_MS
                    && measured_hz > f32::from(w) + FOLLOW_SLACK_HZ
            }
            (Some(_), _) => true,
            (None, Some(_)) => true,
            (None, None) => false,
        };
        if !send {
            return None;
        }
        self.cmd = target;
        self.at = now;
        Some(target.unwrap_or(nominal))
    }
}

/// The last airtime plan of one channel, with what was measured.
#[derive(Debug, Clone)]
pub(super) struct AirPlanView {
    pub(super) plan: ChannelPlan,
    pub(super) link: Option<usize>,
    pub(super) blimps: u32,
    pub(super) used_fps: f32,
}

impl SwarmState {
    /// Set the airtime plan's tuning (see [`crate::airtime`]).
    pub fn set_airtime(&mut self, cfg: AirtimeConfig) {
        self.steering.configure(cfg);
    }

    /// The telemetry rate blimp `i` sends when not throttled: its `telem_hz` parameter when
    /// the station read or set it, else the table default; capped by its link; 0 offline.
    pub(super) fn nominal_hz(&self, i: usize, caps: &Capabilities) -> f32 {
        if !self.blimps[i].online {
            return 0.0;
        }
        let def = mochi_params::ids::TELEM_HZ;
        let v = match self.blimps[i].active.get(&def.id()) {
            Some(Value::I32(v)) => *v as f32,
            _ => match mochi_params::def(def.id()).map(|d| d.default) {
                Some(Value::I32(v)) => v as f32,
                _ => 10.0,
            },
        };
        caps.max_telemetry_hz.map_or(v, |m| v.min(m)).max(0.0)
    }

    /// Measure every channel, plan it, and tell the blimps whose rate changes.
    pub(super) fn plan_airtime(&mut self, now: Millis, out: &mut Vec<Output>) {
        let bcast = self.steering.bcast.rate(now);
        let mut chans: BTreeMap<u8, (ChannelLoad, Vec<usize>, f32)> = BTreeMap::new();
        for l in &self.links {
            if let Some(h) = l.hello {
                chans.entry(h.channel).or_insert_with(|| {
                    let load = ChannelLoad {
                        channel: h.channel,
                        blimps: Vec::new(),
                        shared_fps: bcast,
                    };
                    (load, Vec::new(), bcast)
                });
            }
        }
        for i in 0..self.blimps.len() {
            let Some(ch) = self.channel_of(i) else {
                continue;
            };
            let caps = self.caps_of(i);
            let nominal = self.nominal_hz(i, &caps);
            let b = &self.blimps[i];
            let rx = b.rx_meter.rate(now);
            let tx = b.tx_meter.rate(now);
            let telem = b.telem_meter.rate(now);
            let e = chans.entry(ch).or_insert_with(|| {
                let load = ChannelLoad {
                    channel: ch,
                    blimps: Vec::new(),
                    shared_fps: 0.0,
                };
                (load, Vec::new(), 0.0)
            });
            e.0.blimps.push(BlimpLoad {
                nominal_hz: nominal,
                manual: b.lease.is_some(),
                other_fps: (rx - telem).max(0.0) + tx,
            });
            e.1.push(i);
            e.2 += rx + tx;
        }
        let loads: Vec<ChannelLoad> = chans.values().map(|(l, _, _)| l.clone()).collect();
        let plans = self.steering.planner.plan(&loads);
        let mut views = Vec::with_capacity(plans.len());
        for (plan, (load, idx, used)) in plans.into_iter().zip(chans.into_values()) {
            let link = self
                .links
                .iter()
                .position(|l| l.hello.is_some_and(|h| h.channel == plan.channel))
                .or_else(|| idx.first().and_then(|&i| self.link_of(i)));
            if let Some((lvl, kind, msg)) = self.steering.announce(&plan) {
                self.event(now, lvl, None, kind, msg, out);
            }
            let steerable = link.and_then(|k| self.links.get(k)).is_some_and(|l| {
                l.caps.transmit && l.caps.telemetry_slots.is_none() && l.state == api::LinkState::Up
            });
            if steerable && !idx.is_empty() {
                // Tell a few blimps per period, round-robin: a burst of unicasts to more
                // blimps than the dongle has peer slots would fall back to broadcast.
                let slots = link
                    .and_then(|k| self.links.get(k))
                    .and_then(|l| l.hello.map(|h| usize::from(h.peer_slots)))
                    .unwrap_or(19);
                let mut budget = slots.saturating_sub(4).max(1);
                let n = idx.len();
                let start = self.steering.rot % n;
                for j in 0..n {
                    if budget == 0 {
                        break;
                    }
                    let k = (start + j) % n;
                    if self.steer_telemetry(idx[k], &plan, &load.blimps[k], now, out) {
                        budget -= 1;
                    }
                }
            }
            views.push(AirPlanView {
                plan,
                link,
                blimps: idx.len() as u32,
                used_fps: used + load.shared_fps,
            });
        }
        self.steering.plans = views;
        self.steering.rot = self.steering.rot.wrapping_add(7);
    }

    /// Command blimp `i`'s telemetry rate when the plan changes it (and again when the blimp
    /// plainly did not follow: a reboot or a parameter change resets its rate).
    pub(super) fn steer_telemetry(
        &mut self,
        i: usize,
        plan: &ChannelPlan,
        load: &BlimpLoad,
        now: Millis,
        out: &mut Vec<Output>,
    ) -> bool {
        let b = &self.blimps[i];
        if !b.online || b.hb.is_none() {
            return false;
        }
        let measured = b.telem_meter.rate(now);
        let Some(hz) = self.blimps[i].rate.handle(plan, load, measured, now) else {
            return false;
        };
        self.start_one(i, None, Body::TelemetryRate { hz }, Expect::Acked, now, out);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::swarm::tests::{Drive, Harness, set_params};

    fn plan(throttled: bool, hz: f32) -> ChannelPlan {
        ChannelPlan {
            channel: 1,
            throttled,
            telemetry_hz: hz,
            demand_fps: 480.0,
            planned_fps: 300.0,
            over_budget: false,
        }
    }

    fn load(manual: bool) -> BlimpLoad {
        BlimpLoad {
            nominal_hz: 10.0,
            manual,
            other_fps: 4.0,
        }
    }

    #[test]
    fn a_lowered_rate_is_commanded_once_and_again_only_when_the_blimp_does_not_follow() {
        let mut r = RateSteer::default();
        let (lowered, free) = (plan(true, 4.0), plan(false, 10.0));
        assert_eq!(
            r.handle(&free, &load(false), 10.0, 0),
            None,
            "nothing to change"
        );
        assert_eq!(r.handle(&lowered, &load(false), 10.0, 1000), Some(4));
        assert_eq!(
            r.handle(&lowered, &load(false), 10.0, 2000),
            None,
            "just sent"
        );
        assert_eq!(
            r.handle(&lowered, &load(false), 4.5, 6000),
            None,
            "following"
        );
        assert_eq!(
            r.handle(&lowered, &load(false), 10.0, 6000),
            Some(4),
            "still at 10 Hz long after the command: resent"
        );
        assert_eq!(r.handle(&plan(true, 3.0), &load(false), 4.0, 6500), Some(3));
        assert_eq!(
            r.handle(&free, &load(false), 3.0, 7000),
            Some(10),
            "lifted: back to its nominal rate"
        );
        assert_eq!(
            r.handle(&free, &load(false), 10.0, 8000),
            None,
            "restored once"
        );
    }

    #[test]
    fn a_blimp_in_manual_keeps_its_rate() {
        let mut r = RateSteer::default();
        assert_eq!(r.handle(&plan(true, 4.0), &load(true), 10.0, 0), None);
    }

    #[test]
    fn a_throttle_and_its_end_are_announced_once_each() {
        let mut s = Steering::new(AirtimeConfig::default());
        let view = |p: ChannelPlan| AirPlanView {
            plan: p,
            link: Some(0),
            blimps: 12,
            used_fps: 300.0,
        };
        let (lvl, kind, msg) = s.announce(&plan(true, 4.0)).expect("throttled");
        assert_eq!((lvl, kind), ("info", "airtime_throttle"));
        assert_eq!(
            msg,
            "channel 1: airtime demand 80 % of 600 frames/s: telemetry lowered to 4 Hz"
        );
        s.plans = vec![view(plan(true, 4.0))];
        assert!(s.announce(&plan(true, 4.0)).is_none(), "unchanged");
        let over = ChannelPlan {
            over_budget: true,
            ..plan(true, 2.0)
        };
        let (lvl, _, msg) = s.announce(&over).expect("a lower rate");
        assert_eq!(lvl, "warn");
        assert!(msg.ends_with("(the floor; still over budget)"), "{msg}");
        let (_, kind, _) = s.announce(&plan(false, 10.0)).expect("restored");
        assert_eq!(kind, "airtime_restore");
        s.plans = vec![view(plan(false, 10.0))];
        assert!(s.announce(&plan(false, 10.0)).is_none());
    }

    #[test]
    fn a_plan_is_due_once_a_period() {
        let mut s = Steering::new(AirtimeConfig::default());
        let due: Vec<Millis> = (0..3000).step_by(100).filter(|&t| s.due(t)).collect();
        assert_eq!(due, vec![0, 1000, 2000]);
    }

    /// Six blimps on a small channel: 95 frames/s, a budget of 57.
    fn small_channel() -> Harness {
        let mut h = Harness::new(6, 6);
        h.st.set_airtime(crate::airtime::AirtimeConfig {
            capacity_fps: 95.0,
            ..Default::default()
        });
        h
    }

    fn telemetry_rates_sent(h: &Harness, mac: Mac) -> Vec<u8> {
        h.sent
            .iter()
            .filter(|tx| tx.dest == Dest::Unicast(mac))
            .filter_map(|tx| match tx.body {
                Body::TelemetryRate { hz } => Some(hz),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn a_channel_over_its_budget_lowers_telemetry_and_restores_it_when_load_falls() {
        // Six blimps at 10 frames/s (8 telemetry + 2 heartbeat) on the small channel demand
        // 6 × (2 + 10 nominal) = 72: throttled to ⌊(57 − 12) / 6⌋ = 7 Hz at first; the rate
        // commands and their acknowledgements cost air too, so it may settle lower. These fakes
        // ignore the rate, so the plan never sees relief.
        let mut h = small_channel();
        h.run(1100);
        let a = h.st.snapshot(h.now).airtime;
        assert_eq!(a.len(), 1);
        assert!(a[0].throttled, "{a:?}");
        assert_eq!(a[0].telemetry_hz, 7.0);
        h.run(2000);
        let a = h.st.snapshot(h.now).airtime;
        assert!(
            a[0].throttled && (4.0..=7.0).contains(&a[0].telemetry_hz),
            "{a:?}"
        );
        for k in 1..=6 {
            let rates = telemetry_rates_sent(&h, crate::fake::fake_mac(k));
            // Each blimp was told each new level once, going down, ending at the plan's level.
            assert_eq!(rates[0], 7, "b{k}: {rates:?}");
            assert!(rates.windows(2).all(|w| w[1] < w[0]), "b{k}: {rates:?}");
            assert_eq!(f32::from(*rates.last().unwrap()), a[0].telemetry_hz);
        }
        let level = a[0].telemetry_hz as u8;
        assert!(h.events.iter().any(|e| e.kind == "airtime_throttle"));
        // Four blimps leave: 2 × 12 = 24 < 47.5 (50 %): restored to their nominal 10 Hz.
        for k in 2..6 {
            h.fakes[k].dead = true;
        }
        h.run(5000);
        let a = h.st.snapshot(h.now).airtime;
        assert!(!a[0].throttled, "{a:?}");
        let r1 = telemetry_rates_sent(&h, crate::fake::fake_mac(1));
        assert_eq!(r1.last(), Some(&10), "{r1:?}");
        // The dead ones were not told anything more (retries of the last level aside).
        let mut r6 = telemetry_rates_sent(&h, crate::fake::fake_mac(6));
        r6.dedup();
        assert!(!r6.contains(&10), "{r6:?}");
        let _ = level;
        assert!(h.events.iter().any(|e| e.kind == "airtime_restore"));
    }

    #[test]
    fn a_blimp_held_in_manual_keeps_its_full_telemetry_rate() {
        let mut h = small_channel();
        h.run(600);
        let req = h.request(1, Command::ManualTake { blimp: "b1".into() });
        h.run_until(req, 3000).unwrap();
        h.run(3000);
        let a = h.st.snapshot(h.now).airtime;
        assert!(a[0].throttled, "{a:?}");
        // The 25 Hz Manual stream (and its acknowledgements) costs the others: lower than
        // without it (7 Hz).
        assert!(a[0].telemetry_hz < 7.0, "{a:?}");
        assert!(telemetry_rates_sent(&h, crate::fake::fake_mac(1)).is_empty());
        assert!(!telemetry_rates_sent(&h, crate::fake::fake_mac(2)).is_empty());
    }

    #[test]
    fn a_known_telem_hz_parameter_is_the_nominal_rate() {
        let mut h = small_channel();
        h.run(600);
        // The operator set telem_hz = 4 on every blimp: demand 6 × (2 + 4) = 36 < 60.
        let telem_hz = mochi_params::ids::TELEM_HZ.id();
        let req = h.request(1, set_params("all", vec![(telem_hz, Value::I32(4))], false));
        h.run_until(req, 10_000).unwrap();
        // Once the push's own traffic has left the 4 s window, the demand is under 50 %.
        h.run(6000);
        let a = h.st.snapshot(h.now).airtime;
        assert!(!a[0].throttled, "{a:?}");
        assert_eq!(a[0].telemetry_hz, 4.0);
    }
}
