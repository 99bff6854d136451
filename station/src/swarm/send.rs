//! Frames out: every unicast takes the blimp's next sequence number and carries its
//! acknowledgement fields; every frame gets a tag, so the dongle's send status finds its
//! blimp.

use super::*;

/// Frames whose send status can still be matched to their blimp.
const TAG_RING: usize = 1024;

/// The numbering of the station's frames: a tag per frame, which the dongle's send status
/// names, and the sequence of broadcasts.
#[derive(Debug, Clone)]
pub(super) struct Tags {
    next: u16,
    /// Each tag's blimp and the seq of its frame.
    ring: Vec<Option<(Mac, u16)>>,
    bcast_seq: u16,
}

impl Default for Tags {
    fn default() -> Self {
        Tags {
            next: 0,
            ring: vec![None; TAG_RING],
            bcast_seq: 0,
        }
    }
}

impl Tags {
    /// The tag of a new frame to a blimp, (its MAC, the frame's seq) (`None`: a broadcast).
    pub(super) fn tag(&mut self, to: Option<(Mac, u16)>) -> u16 {
        let t = self.next;
        self.next = self.next.wrapping_add(1);
        self.ring[t as usize % TAG_RING] = to;
        t
    }

    /// The blimp and the seq of the frame a send status of `tag` is about (`None`: a
    /// broadcast, or too old).
    pub(super) fn sent_of(&self, tag: u16) -> Option<(Mac, u16)> {
        self.ring.get(tag as usize % TAG_RING).copied().flatten()
    }

    /// The sequence number of a new broadcast.
    pub(super) fn next_broadcast(&mut self) -> u16 {
        self.bcast_seq = self.bcast_seq.wrapping_add(1);
        self.bcast_seq
    }
}

impl SwarmState {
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
        let tag = self.tags.tag(Some((mac, seq)));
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
        let seq = self.tags.next_broadcast();
        self.steering.bcast.add(now, 1);
        let tag = self.tags.tag(None);
        let tx = RadioTx {
            dest: Dest::Broadcast,
            dst_id: BROADCAST_ID,
            swarm: self.roster.swarm,
            priority: body.priority(),
            seq,
            ack: 0,
            ack_bits: 0,
            tag,
            body,
        };
        out.push(Output::Link(Outbound::Radio(tx)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_send_status_finds_the_blimp_and_seq_of_its_frame_until_the_ring_wraps() {
        let mut t = Tags::default();
        let (a, b) = (crate::fake::fake_mac(1), crate::fake::fake_mac(2));
        let ta = t.tag(Some((a, 7)));
        let tb = t.tag(None);
        assert_eq!(t.sent_of(ta), Some((a, 7)));
        assert_eq!(t.sent_of(tb), None, "a broadcast is no blimp's");
        for _ in 0..TAG_RING - 2 {
            t.tag(Some((b, 2)));
        }
        assert_eq!(t.sent_of(ta), Some((a, 7)), "still within the ring");
        t.tag(Some((b, 2)));
        assert_eq!(t.sent_of(ta), Some((b, 2)), "the ring reused the slot");
        assert_eq!((t.next_broadcast(), t.next_broadcast()), (1, 2));
    }
}
