//! Adopting a heard blimp into the roster.

use super::*;

impl SwarmState {
    /// Adopt the heard blimp `mac` into the roster as `name` (default `blimp-<id>`): its heard
    /// radio id when free, else a free one; the channel of the dongle that heard it.
    pub(super) fn adopt(
        &mut self,
        mac: Mac,
        name: Option<String>,
        now: Millis,
        out: &mut Vec<Output>,
    ) -> Result<Option<serde_json::Value>, RpcError> {
        let Some(&i) = self.index.get(&mac) else {
            return Err(RpcError::new(
                codes::UNKNOWN_BLIMP,
                format!("blimp {mac} has not been heard"),
            ));
        };
        if self.roster.by_mac(&mac).is_some() {
            return Err(RpcError::invalid_params(format!(
                "{mac} is already in the roster"
            )));
        }
        let id = match self.blimps[i].heard_id.filter(|id| {
            mochi_proto::ids::is_blimp_id(*id) && self.roster.members.iter().all(|m| m.id != *id)
        }) {
            Some(id) => id,
            None => self
                .roster
                .free_id()
                .ok_or_else(|| RpcError::new(codes::INTERNAL_ERROR, "no free radio id"))?,
        };
        let name = name.unwrap_or_else(|| format!("blimp-{id:02}"));
        // The channel of the dongle that heard it (several dongles), else the first.
        let channel = self.blimps[i]
            .heard_link
            .and_then(|k| self.links.get(k))
            .and_then(|l| l.hello.map(|h| h.channel))
            .or_else(|| self.links.iter().find_map(|l| l.hello.map(|h| h.channel)))
            .unwrap_or(1);
        let m = Member {
            name: name.clone(),
            id,
            mac,
            channel,
        };
        self.roster
            .add(m.clone())
            .map_err(RpcError::invalid_params)?;
        self.own_id(i, id);
        let b = &mut self.blimps[i];
        b.name = Some(name.clone());
        b.channel = Some(channel);
        out.push(Output::RosterChanged);
        self.event(
            now,
            "info",
            Some(name.clone()),
            "adopted",
            format!("{mac} adopted as {name} (id {id})"),
            out,
        );
        Ok(Some(to_json(&api::RosterEntry {
            name,
            id,
            mac: mac.to_string(),
            channel,
        })?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fake::FakeBlimp;
    use crate::swarm::tests::Harness;

    #[test]
    fn unknown_blimp_is_flagged_then_adopted_with_a_free_id() {
        let mut h = Harness::new(2, 2);
        let mut stranger = FakeBlimp::new(9);
        stranger.id = 77;
        // Telemetry alone does not make it appear; a heartbeat does.
        let t = stranger.telemetry();
        h.hear(t);
        assert_eq!(h.st.len(), 2);
        let hb = stranger.heartbeat();
        h.hear(hb);
        let v = h.view("02:4d:42:00:00:08");
        assert!(!v.known);
        assert!(h.events.iter().any(|e| e.kind == "unknown_blimp"));
        let adopt = Command::RosterAdd {
            mac: stranger.mac,
            name: None,
        };
        let req = h.request(1, adopt.clone());
        let r: api::RosterEntry =
            serde_json::from_value(h.replies.remove(&req).unwrap().unwrap()).unwrap();
        // It keeps the id it already uses when that id is free.
        assert_eq!(r.id, 77);
        assert_eq!(r.name, "blimp-77");
        assert!(h.roster_changed);
        assert!(h.view("blimp-77").known);
        assert_eq!(h.st.roster().members.len(), 3);
        // Its id is its own from now on: the same id carried by another MAC is a relay.
        let mut relay = stranger.heartbeat();
        relay.mac = Mac([0x02, 0x66, 0, 0, 0, 1]);
        h.hear(relay);
        assert_eq!(h.view("blimp-77").link.rejects.wrong_mac, 1);
        assert!(h.events.iter().any(|e| e.kind == "wrong_sender_mac"));
        assert_eq!(h.st.len(), 3, "the relay is no blimp of its own");
        // Adopting twice is refused.
        let req = h.request(1, adopt);
        assert_eq!(
            h.replies.remove(&req).unwrap().unwrap_err().code,
            codes::INVALID_PARAMS
        );
    }
}
