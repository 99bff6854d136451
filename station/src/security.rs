//! Rejected radio frames, by cause, and the rate limit of the security event raised when a
//! roster blimp's frames arrive from a MAC that is not its own (a relay).
//!
//! The swarm state keeps one [`RejectCounts`] per link (causes known before authentication,
//! whose sender id is only a claim, plus reflected frames and unknown senders), one per
//! claimed id on each link, and one per blimp (causes decided on its authentic frames).

use mochi_api::RejectCounts;

use crate::link::Reject;

/// Least time between two wrong-MAC events of one blimp, ms.
pub const MAC_EVENT_EVERY_MS: u64 = 10_000;

/// Count one frame dropped for `why`.
pub fn count(c: &mut RejectCounts, why: Reject) {
    let n = match why {
        Reject::BadTag => &mut c.bad_tag,
        Reject::Replay => &mut c.replayed,
        Reject::StaleEpoch => &mut c.stale_epoch,
        Reject::Malformed => &mut c.malformed,
        Reject::Version => &mut c.version,
        Reject::OtherSwarm => &mut c.other_swarm,
        Reject::UnknownSender => &mut c.unknown_sender,
        Reject::Reflected => &mut c.reflected,
        Reject::WrongMac => &mut c.wrong_mac,
    };
    *n += 1;
}

/// Rate limit of one blimp's wrong-MAC event: at most one per [`MAC_EVENT_EVERY_MS`], each
/// saying how many such frames arrived since the previous one.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MacAlarm {
    last_ms: Option<u64>,
    pending: u64,
}

impl MacAlarm {
    /// One more frame from a wrong MAC at `now_ms`: `Some(count)` when an event is due now
    /// (the frames since the last event, this one included).
    pub fn note(&mut self, now_ms: u64) -> Option<u64> {
        self.pending += 1;
        let due = self
            .last_ms
            .is_none_or(|t| now_ms.saturating_sub(t) >= MAC_EVENT_EVERY_MS);
        if !due {
            return None;
        }
        self.last_ms = Some(now_ms);
        Some(std::mem::take(&mut self.pending))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_event_per_ten_seconds_with_the_count() {
        let mut a = MacAlarm::default();
        assert_eq!(a.note(1_000), Some(1));
        for t in 1..100 {
            assert_eq!(a.note(1_000 + t * 50), None);
        }
        assert_eq!(a.note(11_000), Some(100));
        assert_eq!(a.note(11_001), None);
    }

    #[test]
    fn every_cause_has_its_counter() {
        let all = [
            Reject::BadTag,
            Reject::Replay,
            Reject::StaleEpoch,
            Reject::Malformed,
            Reject::Version,
            Reject::OtherSwarm,
            Reject::UnknownSender,
            Reject::Reflected,
            Reject::WrongMac,
        ];
        let mut c = RejectCounts::default();
        for (k, why) in all.iter().enumerate() {
            count(&mut c, *why);
            assert_eq!(c.total(), k as u64 + 1);
        }
        assert_eq!(
            c,
            RejectCounts {
                bad_tag: 1,
                replayed: 1,
                stale_epoch: 1,
                malformed: 1,
                version: 1,
                other_swarm: 1,
                unknown_sender: 1,
                reflected: 1,
                wrong_mac: 1,
            }
        );
    }
}
