//! The replay's clock as the swarm state sees it: the time each input runs at on a replay, and
//! the reset of a seek.

use super::*;

/// The swarm state's view of a replay's clock ([`crate::replay::clock`]): its last status,
/// when it came, and the latest time handed out.
#[derive(Debug, Clone)]
pub(super) struct ReplayTime {
    pub(super) clock: ReplayClock,
    /// The caller's time when `status` came.
    pub(super) at: Millis,
    /// Time never goes back between two resets.
    pub(super) floor: Millis,
}

impl SwarmState {
    /// What the replay driver serves (its file, start time and index), shown with its clock
    /// in the snapshot's `replay`.
    pub fn set_replay_source(&mut self, source: api::ReplayStatus) {
        self.replay_source = Some(source);
    }

    /// Takes a replay driver's clock and resets into account; returns the time this input
    /// runs at: the caller's `now` on a live link, the recording's time (ms since its start)
    /// on a replay.
    pub(super) fn replay_input(&mut self, input: &Input, now: Millis) -> Millis {
        if let Input::Link(ev) | Input::LinkAt(_, ev) = input {
            match ev {
                Inbound::Replay(clock) => {
                    let floor = self.replay.as_ref().map_or(0, |r| r.floor);
                    self.replay = Some(ReplayTime {
                        clock: *clock,
                        at: now,
                        floor,
                    });
                }
                Inbound::Reset => self.replay_reset(),
                _ => {}
            }
        }
        let v = self.replay_now(now);
        if let Some(r) = self.replay.as_mut() {
            r.floor = v;
        }
        v
    }

    /// The replay's time at the caller's `now` (the caller's `now` on a live link).
    pub(super) fn replay_now(&self, now: Millis) -> Millis {
        let Some(r) = &self.replay else { return now };
        let s = &r.clock;
        if s.paused || s.ended {
            // Exactly where the driver stands (it may be a few ms behind our estimate).
            return s.position_ms;
        }
        crate::replay::clock(
            s.position_ms,
            now.saturating_sub(r.at),
            s.speed,
            true,
            s.duration_ms.max(s.position_ms),
        )
        .max(r.floor)
    }

    /// A seek: forget what the frames told (telemetry, series, heartbeats, link health,
    /// events, counters); keep the roster and the links. Blimps outside the roster go until
    /// they are heard again.
    pub(super) fn replay_reset(&mut self) {
        let roster = self.roster.clone();
        self.blimps.clear();
        self.index.clear();
        self.owners = [None; 256];
        for m in roster.members.iter() {
            self.insert_blimp(m.mac, Some(m));
        }
        self.events.clear();
        self.auth_failed = 0;
        self.bad_frames = 0;
        if let Some(r) = self.replay.as_mut() {
            // Until the driver's next status: time stands at 0.
            r.clock.position_ms = 0;
            r.clock.paused = true;
            r.floor = 0;
        }
    }
}
