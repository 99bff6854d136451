//! Dropped frames, counted by cause where they belong: causes known before authentication
//! (anyone can claim any id) on the link and the claimed id; authentic frames on their blimp;
//! frames of a roster blimp carried by another MAC refused as relays, with a rate-limited
//! security event.

use super::*;

impl SwarmState {
    /// The roster blimp whose radio id is `id`.
    pub(super) fn owner_of(&self, id: RadioId) -> Option<usize> {
        self.owners[usize::from(id)]
    }

    /// A frame dropped for `why` on link `link`, from `mac` claiming sender `id`: causes
    /// known before authentication (anyone can claim any id) and frames of no known blimp
    /// count on the link and its claimed id; authentic frames of a blimp on the blimp.
    pub(super) fn on_rejected(
        &mut self,
        link: usize,
        mac: Mac,
        id: Option<RadioId>,
        why: Reject,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let blimp = if why.pre_auth() {
            None
        } else {
            match id.and_then(|id| self.owner_of(id)) {
                Some(o) if self.blimps[o].mac != mac => {
                    self.wrong_mac(o, mac, now, out);
                    return;
                }
                Some(o) => Some(o),
                None => self.index.get(&mac).copied(),
            }
        };
        if let Some(i) = blimp {
            let b = &mut self.blimps[i];
            crate::security::count(&mut b.rejects, why);
            if why == Reject::Replay {
                b.link.handle(link_health::Input::Replayed, now);
            }
            return;
        }
        if why == Reject::Version
            && let Some(&i) = self.index.get(&mac)
        {
            self.blimps[i].proto_major = Some(u8::MAX);
        }
        if let Some(l) = self.links.get_mut(link) {
            crate::security::count(&mut l.rejects, why);
            if let Some(id) = id {
                crate::security::count(l.rejects_by_id.entry(id).or_default(), why);
            }
        }
    }

    /// An authentic frame of roster blimp `i` arrived from `mac`, which is not its own: a
    /// relay. Refused and counted on the blimp; a security event at most every 10 s.
    pub(super) fn wrong_mac(&mut self, i: usize, mac: Mac, now: Millis, out: &mut Vec<Output>) {
        let b = &mut self.blimps[i];
        crate::security::count(&mut b.rejects, Reject::WrongMac);
        let Some(n) = b.mac_alarm.note(now) else {
            return;
        };
        let own = b.mac;
        self.blimp_event(
            i,
            now,
            "warn",
            "wrong_sender_mac",
            |l| format!("{l}: {n} authentic frame(s) arrived from {mac}, not from its own MAC {own} (a relay): refused"),
            out,
        );
    }
}
