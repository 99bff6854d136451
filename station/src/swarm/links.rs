//! The dongle links: their state as the API shows it, which link reaches each blimp (the one
//! whose dongle is on the blimp's roster channel), what that link can do, and where each
//! outbound message goes.

use super::*;

#[derive(Debug, Clone, Default)]
pub(super) struct LinkView {
    pub(super) name: String,
    pub(super) state: api::LinkState,
    pub(super) error: Option<String>,
    pub(super) hello: Option<Hello>,
    pub(super) connects: u32,
    pub(super) queue_drops: u64,
    pub(super) caps: Capabilities,
    /// Dropped frames that are no blimp's own figures (see [`api::LinkStatus::rejects`]).
    pub(super) rejects: api::RejectCounts,
    pub(super) rejects_by_id: BTreeMap<u8, api::RejectCounts>,
}

impl SwarmState {
    /// Declare a link (before its driver runs); returns its index. With several links, each
    /// blimp is reached through the link whose dongle is on its roster channel.
    pub fn add_link(&mut self, name: String, caps: Capabilities) -> usize {
        if self.links.is_empty() {
            self.caps = caps;
        }
        self.links.push(LinkView {
            name,
            state: api::LinkState::Connecting,
            caps,
            ..Default::default()
        });
        self.links.len() - 1
    }

    /// The link blimp `i` is reached through: the only link; else the link whose dongle is
    /// on the blimp's roster channel (an up one first); else the link it was last heard on.
    pub(super) fn link_of(&self, i: usize) -> Option<usize> {
        if self.links.len() <= 1 {
            return (!self.links.is_empty()).then_some(0);
        }
        let b = &self.blimps[i];
        if let Some(ch) = b.channel {
            let on = |l: &LinkView| l.hello.is_some_and(|h| h.channel == ch);
            if let Some(k) = self
                .links
                .iter()
                .position(|l| on(l) && l.state == api::LinkState::Up)
            {
                return Some(k);
            }
            if let Some(k) = self.links.iter().position(on) {
                return Some(k);
            }
        }
        b.heard_link
    }

    /// Capabilities of the link serving blimp `i` (the first link's when none does).
    pub(super) fn caps_of(&self, i: usize) -> Capabilities {
        self.link_of(i)
            .and_then(|k| self.links.get(k))
            .map(|l| l.caps)
            .unwrap_or(self.caps)
    }

    /// The radio channel of blimp `i`: its link's dongle channel, else the roster's.
    pub(super) fn channel_of(&self, i: usize) -> Option<u8> {
        self.link_of(i)
            .and_then(|k| self.links.get(k))
            .and_then(|l| l.hello.map(|h| h.channel))
            .or(self.blimps[i].channel)
    }

    /// Which link an outbound message must go to: unicasts and pins to the link of their
    /// blimp, broadcasts to every link.
    pub fn route(&self, m: &Outbound) -> Route {
        let mac = match m {
            Outbound::Radio(tx) => match tx.dest {
                Dest::Broadcast => return Route::All,
                Dest::Unicast(mac) => mac,
            },
            Outbound::Pin(mac) | Outbound::Unpin(mac) => *mac,
        };
        if self.links.len() <= 1 {
            return Route::Link(0);
        }
        match self.index.get(&mac) {
            Some(&i) => self.link_of(i).map_or(Route::Nowhere, Route::Link),
            None => Route::All,
        }
    }

    pub(super) fn can_transmit(&self) -> Result<(), RpcError> {
        if !self.caps.transmit && !self.links.iter().any(|l| l.caps.transmit) {
            return Err(RpcError::new(
                codes::UNSUPPORTED,
                "this link cannot transmit (replay)",
            ));
        }
        if !self.links.iter().any(|l| l.state == api::LinkState::Up) {
            return Err(RpcError::new(codes::LINK_DOWN, "no dongle link is up"));
        }
        Ok(())
    }

    /// With several links: blimp `i`'s own link must be up.
    pub(super) fn can_reach(&self, i: usize) -> Result<(), RpcError> {
        if self.links.len() <= 1 {
            return Ok(());
        }
        let label = self.blimps[i].label();
        match self.link_of(i) {
            None => Err(RpcError::with_data(
                codes::LINK_DOWN,
                format!(
                    "no dongle serves {label}'s channel {}",
                    self.blimps[i]
                        .channel
                        .map_or_else(|| "?".to_string(), |c| c.to_string())
                ),
                json!({ "blimp": label }),
            )),
            Some(k) if self.links[k].state != "up" => Err(RpcError::with_data(
                codes::LINK_DOWN,
                format!(
                    "the dongle link {} of {label} is {}",
                    self.links[k].name, self.links[k].state
                ),
                json!({ "blimp": label, "link": k }),
            )),
            Some(k) if !self.links[k].caps.transmit => Err(RpcError::new(
                codes::UNSUPPORTED,
                format!("the link {} of {label} cannot transmit", self.links[k].name),
            )),
            Some(_) => Ok(()),
        }
    }
}
