//! Frames out: every unicast takes the blimp's next sequence number and carries its
//! acknowledgement fields; every frame gets a tag, so the dongle's send status finds its
//! blimp.

use super::*;

pub(super) const TAG_RING: usize = 1024;

impl SwarmState {
    pub(super) fn next_tag(&mut self, mac: Option<Mac>) -> u16 {
        let t = self.next_tag;
        self.next_tag = self.next_tag.wrapping_add(1);
        self.tags[t as usize % TAG_RING] = mac;
        t
    }

    /// A new message to blimp `i`: returns its seq.
    pub(super) fn send_new(
        &mut self,
        i: usize,
        body: Body,
        now: Millis,
        out: &mut Vec<Output>,
    ) -> u16 {
        let seq = self.blimps[i].link.next_seq();
        self.send_seq(i, body, seq, now, out);
        seq
    }

    /// (Re)transmit `body` with `seq` to blimp `i`.
    pub(super) fn send_seq(
        &mut self,
        i: usize,
        body: Body,
        seq: u16,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let mac = self.blimps[i].mac;
        let tag = self.next_tag(Some(mac));
        let b = &mut self.blimps[i];
        b.tx_meter.add(now, 1);
        b.link.handle(link_health::Input::Sent { seq }, now);
        let (ack, ack_bits) = b.link.ack_fields();
        let tx = RadioTx {
            dest: Dest::Unicast(mac),
            dst_id: b.radio_id(),
            swarm: self.roster.swarm,
            priority: body.priority(),
            seq,
            ack,
            ack_bits,
            tag,
            body,
        };
        out.push(Output::Link(Outbound::Radio(tx)));
    }

    pub(super) fn send_broadcast(&mut self, body: Body, now: Millis, out: &mut Vec<Output>) {
        self.bcast_seq = self.bcast_seq.wrapping_add(1);
        self.steering.bcast.add(now, 1);
        let tag = self.next_tag(None);
        let tx = RadioTx {
            dest: Dest::Broadcast,
            dst_id: BROADCAST_ID,
            swarm: self.roster.swarm,
            priority: body.priority(),
            seq: self.bcast_seq,
            ack: 0,
            ack_bits: 0,
            tag,
            body,
        };
        out.push(Output::Link(Outbound::Radio(tx)));
    }
}
