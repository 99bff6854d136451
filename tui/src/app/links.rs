//! What the station's links can do: transmit (a replay cannot), hold leases, confirm what
//! they send, read parameter values back; and what the console says when an action needs
//! what the link cannot do.

use mochi_api::types::{BlimpView, Capabilities};

use super::App;
use crate::request::Request;
use crate::view::Level;

/// What a link cannot do that an operator would expect (for a link that can transmit; a
/// replay's limits are shown by its timeline bar). Short phrases, most important first.
pub fn link_limits(c: &Capabilities) -> Vec<String> {
    let mut v = Vec::new();
    if !c.transmit {
        return v;
    }
    if !c.leases {
        v.push("no lease".to_string());
    }
    if !c.confirmations {
        v.push("no confirmations".to_string());
    }
    let slots = match c.telemetry_slots {
        Some(1) => Some("one telemetry slot".to_string()),
        Some(n) => Some(format!("{n} telemetry slots")),
        None => None,
    };
    let hz = c.max_telemetry_hz.map(|h| format!("≤ {h:.0} Hz"));
    match (slots, hz) {
        (Some(s), Some(h)) => v.push(format!("{s} {h}")),
        (Some(s), None) => v.push(s),
        (None, Some(h)) => v.push(format!("telemetry {h}")),
        (None, None) => {}
    }
    if !c.read_back {
        v.push("no parameter read-back".to_string());
    }
    v
}

impl App {
    /// The station's link can transmit (false for a replay).
    pub fn can_transmit(&self) -> bool {
        self.state.snapshot.links.is_empty()
            || self
                .state
                .snapshot
                .links
                .iter()
                .any(|l| l.capabilities.transmit)
    }

    /// The station serves a replay (it reports a replay clock, or its only links are ones
    /// that can seek and cannot transmit).
    pub fn is_replay(&self) -> bool {
        self.state.snapshot.replay.is_some()
            || (!self.state.snapshot.links.is_empty()
                && self
                    .state
                    .snapshot
                    .links
                    .iter()
                    .all(|l| !l.capabilities.transmit)
                && self
                    .state
                    .snapshot
                    .links
                    .iter()
                    .any(|l| l.capabilities.seek))
    }

    /// The capabilities of the link `b` is reached through: its own link, or the only link.
    pub fn caps_of(&self, b: &BlimpView) -> Option<Capabilities> {
        let links = &self.state.snapshot.links;
        match b.link_index {
            Some(i) => links.get(i).map(|l| l.capabilities),
            None if links.len() == 1 => Some(links[0].capabilities),
            None => None,
        }
    }

    /// What `b`'s link cannot do ([`link_limits`]); empty when it can do everything or the
    /// link is unknown.
    pub fn limits_of(&self, b: &BlimpView) -> Vec<String> {
        self.caps_of(b).map(|c| link_limits(&c)).unwrap_or_default()
    }

    /// `b`'s link confirms what it sends (a link the console does not know is assumed to; a
    /// replay sends nothing, so this is about live links that transmit without confirming).
    pub fn confirms(&self, b: &BlimpView) -> bool {
        self.caps_of(b)
            .is_none_or(|c| !c.transmit || c.confirmations)
    }

    /// The blimp with this MAC is on a link that confirms (or is unknown).
    pub(super) fn confirms_mac(&self, mac: &str) -> bool {
        self.state
            .snapshot
            .blimps
            .iter()
            .find(|b| b.mac == mac)
            .is_none_or(|b| self.confirms(b))
    }

    /// `b`'s parameter values can be read back: its link can transmit and read back.
    pub fn can_read_params(&self, b: &BlimpView) -> bool {
        self.caps_of(b).is_none_or(|c| c.transmit && c.read_back)
    }

    /// Say that `what` needs a link that can transmit; nothing to send.
    pub(super) fn unavailable(&mut self, what: &str) -> Vec<Request> {
        self.set_status(
            Level::Warn,
            format!("{what}: unavailable, this link cannot transmit (replay)"),
        );
        Vec::new()
    }
}
