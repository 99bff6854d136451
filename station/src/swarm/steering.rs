//! Airtime steering: measures each channel's load, plans it with [`crate::airtime::Planner`]
//! and commands the telemetry rate of the blimps whose rate the plan changes.

use super::*;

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
        self.planner = Planner::new(cfg);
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
        let bcast = self.bcast_meter.rate(now);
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
        let plans = self.planner.plan(&loads);
        let cap = self.planner.cfg.capacity_fps.max(1.0);
        let mut views = Vec::with_capacity(plans.len());
        for (plan, (load, idx, used)) in plans.into_iter().zip(chans.into_values()) {
            let link = self
                .links
                .iter()
                .position(|l| l.hello.is_some_and(|h| h.channel == plan.channel))
                .or_else(|| idx.first().and_then(|&i| self.link_of(i)));
            let was = self
                .plans
                .iter()
                .find(|v| v.plan.channel == plan.channel)
                .map(|v| v.plan);
            if plan.throttled
                && was.is_none_or(|w| !w.throttled || w.telemetry_hz != plan.telemetry_hz)
            {
                let lvl = if plan.over_budget { "warn" } else { "info" };
                self.event(
                    now,
                    lvl,
                    None,
                    "airtime_throttle",
                    format!(
                        "channel {}: airtime demand {:.0} % of {cap:.0} frames/s: telemetry lowered to {} Hz{}",
                        plan.channel,
                        100.0 * plan.demand_fps / cap,
                        plan.telemetry_hz,
                        if plan.over_budget {
                            " (the floor; still over budget)"
                        } else {
                            ""
                        }
                    ),
                    out,
                );
            } else if !plan.throttled && was.is_some_and(|w| w.throttled) {
                self.event(
                    now,
                    "info",
                    None,
                    "airtime_restore",
                    format!(
                        "channel {}: airtime demand {:.0} %: telemetry back to full rate",
                        plan.channel,
                        100.0 * plan.demand_fps / cap
                    ),
                    out,
                );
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
                let start = self.steer_rot % n;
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
        self.plans = views;
        self.steer_rot = self.steer_rot.wrapping_add(7);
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
        let nominal = load.nominal_hz.round().clamp(0.0, 255.0) as u8;
        let want = plan.rate_for(load).round().clamp(0.0, 255.0) as u8;
        let target = (plan.throttled && want < nominal).then_some(want);
        let send = match (target, b.telem_cmd) {
            (Some(w), Some(c)) if c == w => {
                // Following? Measured well above the plan long after the command: resend.
                now.saturating_sub(b.telem_cmd_at) > 4000
                    && b.telem_meter.rate(now) > f32::from(w) + 2.0
            }
            (Some(_), _) => true,
            (None, Some(_)) => true,
            (None, None) => false,
        };
        if !send {
            return false;
        }
        let hz = target.unwrap_or(nominal);
        self.blimps[i].telem_cmd = target;
        self.blimps[i].telem_cmd_at = now;
        self.start_one(i, None, Body::TelemetryRate { hz }, Expect::Acked, now, out);
        true
    }
}
