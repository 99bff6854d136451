//! The blimp's own USB serial: identity and provisioning, sans-IO.
//!
//! The host (`mochi provision`) sends [`HostToBlimpUsb`] frames; the blimp answers with
//! [`BlimpUsbToHost`]. A `Provision` is the only way the swarm key reaches a blimp: it
//! exists on this link and nowhere else (the brain refuses a radio-borne one and counts
//! it). The brain checks it (valid id and name, safe state), writes it to its store's
//! identity sectors, reads it back and starts using it ([`UsbBrain::provision_usb`]); the
//! host gets `ProvisionResult { ok, code }`, `ok` only when all of that succeeded.
//!
//! `HelloRequest` returns the stored identity (never the key). Garbage on the line is
//! skipped by the frame decoder and counted.

use heapless::Deque;
use mochi_blimp::store::Flash;
use mochi_proto::frame::{self, FrameDecoder, FrameStats, MAX_FRAME};
use mochi_proto::ids::Mac;
use mochi_proto::usb::{BlimpHello, BlimpUsbToHost, HostToBlimpUsb, Provision, ProvisionCode};

/// What the USB session needs from the brain.
pub trait UsbBrain {
    /// Checks, persists and applies a provisioning (or refuses it).
    fn provision_usb(&mut self, p: Provision) -> ProvisionCode;
    /// The identity stored in flash, if any.
    fn stored_identity(&self) -> Option<&Provision>;
}

impl<F: Flash> UsbBrain for mochi_blimp::Blimp<F> {
    fn provision_usb(&mut self, p: Provision) -> ProvisionCode {
        mochi_blimp::Blimp::provision_usb(self, p)
    }
    fn stored_identity(&self) -> Option<&Provision> {
        mochi_blimp::Blimp::stored_identity(self)
    }
}

/// Replies waiting for the host.
const OUT_DEPTH: usize = 4;

/// USB identity/provisioning session.
pub struct UsbSession {
    decoder: FrameDecoder<HostToBlimpUsb>,
    out: Deque<BlimpUsbToHost, OUT_DEPTH>,
    mac: Mac,
    fw_version: (u8, u8, u8),
    dropped_replies: u32,
}

impl UsbSession {
    /// A session for a blimp with this MAC and firmware version.
    pub fn new(mac: Mac, fw_version: (u8, u8, u8)) -> Self {
        Self {
            decoder: FrameDecoder::new(),
            out: Deque::new(),
            mac,
            fw_version,
            dropped_replies: 0,
        }
    }

    /// The `Hello` this blimp answers with, from the brain's stored identity.
    pub fn hello<B: UsbBrain>(&self, brain: &B) -> BlimpHello {
        let id = brain.stored_identity();
        BlimpHello {
            mac: self.mac,
            proto_major: mochi_proto::PROTO_MAJOR,
            proto_minor: mochi_proto::PROTO_MINOR,
            fw_version: self.fw_version,
            provisioned: id.is_some(),
            swarm: id.map_or(0, |p| p.swarm),
            blimp_id: id.map_or(0, |p| p.blimp_id),
            name: id.map(|p| p.name.clone()).unwrap_or_default(),
            schema_hash: mochi_params::SCHEMA_HASH,
        }
    }

    /// Decoder counters (garbage, bad CRC, undecodable bodies).
    pub fn rx_stats(&self) -> FrameStats {
        self.decoder.stats()
    }

    /// Replies dropped because the host did not read them.
    pub fn dropped_replies(&self) -> u32 {
        self.dropped_replies
    }

    fn reply(&mut self, m: BlimpUsbToHost) {
        if self.out.push_back(m).is_err() {
            self.dropped_replies = self.dropped_replies.wrapping_add(1);
        }
    }

    /// Bytes from the USB serial, any chunking.
    pub fn on_bytes<B: UsbBrain>(&mut self, bytes: &[u8], brain: &mut B) {
        for &b in bytes {
            if let Some(Ok(msg)) = self.decoder.feed(b) {
                self.handle(msg, brain);
            }
        }
    }

    /// Handles one decoded message.
    pub fn handle<B: UsbBrain>(&mut self, msg: HostToBlimpUsb, brain: &mut B) {
        match msg {
            HostToBlimpUsb::HelloRequest => {
                let h = self.hello(brain);
                self.reply(BlimpUsbToHost::Hello(h));
            }
            HostToBlimpUsb::Provision(p) => {
                let code = brain.provision_usb(p);
                self.reply(BlimpUsbToHost::ProvisionResult {
                    ok: code == ProvisionCode::Ok,
                    code,
                });
            }
        }
    }

    /// Next reply, encoded as a frame into `buf`; returns its length.
    pub fn poll_tx(&mut self, buf: &mut [u8; MAX_FRAME]) -> Option<usize> {
        loop {
            let m = self.out.pop_front()?;
            if let Ok(n) = frame::encode(&m, buf) {
                return Some(n);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::prelude::rust_2024::*;

    use super::*;
    use mochi_blimp::store::RamFlash;
    use mochi_blimp::{Blimp, BlimpConfig};

    struct FakeBrain {
        answer: ProvisionCode,
        stored: Option<Provision>,
        seen: Vec<Provision>,
    }

    impl UsbBrain for FakeBrain {
        fn provision_usb(&mut self, p: Provision) -> ProvisionCode {
            self.seen.push(p.clone());
            if self.answer == ProvisionCode::Ok {
                self.stored = Some(p);
            }
            self.answer
        }
        fn stored_identity(&self) -> Option<&Provision> {
            self.stored.as_ref()
        }
    }

    fn fake(answer: ProvisionCode) -> FakeBrain {
        FakeBrain {
            answer,
            stored: None,
            seen: Vec::new(),
        }
    }

    fn prov(id: u8) -> Provision {
        Provision {
            swarm_key: [0x42; 32],
            swarm: 3,
            blimp_id: id,
            name: heapless::String::try_from("b07").unwrap(),
        }
    }

    fn wire(m: &HostToBlimpUsb) -> Vec<u8> {
        let mut buf = [0u8; MAX_FRAME];
        let n = frame::encode(m, &mut buf).unwrap();
        buf[..n].to_vec()
    }

    fn replies(s: &mut UsbSession) -> Vec<BlimpUsbToHost> {
        let mut v = Vec::new();
        let mut buf = [0u8; MAX_FRAME];
        while let Some(n) = s.poll_tx(&mut buf) {
            v.push(frame::decode::<BlimpUsbToHost>(&mut buf[..n]).unwrap());
        }
        v
    }

    fn result(ok: bool, code: ProvisionCode) -> Vec<BlimpUsbToHost> {
        vec![BlimpUsbToHost::ProvisionResult { ok, code }]
    }

    const MAC: Mac = Mac([1, 2, 3, 4, 5, 6]);

    #[test]
    fn provision_split_across_chunks_after_garbage_reaches_the_brain() {
        let mut s = UsbSession::new(MAC, (0, 1, 0));
        let mut brain = fake(ProvisionCode::Ok);
        let mut bytes = vec![0x13, 0x37, 0x00];
        bytes.extend(wire(&HostToBlimpUsb::Provision(prov(7))));
        let (a, b) = bytes.split_at(9);
        s.on_bytes(a, &mut brain);
        s.on_bytes(b, &mut brain);
        assert_eq!(replies(&mut s), result(true, ProvisionCode::Ok));
        assert_eq!(brain.seen, vec![prov(7)]);
        assert!(s.rx_stats().dropped() >= 1, "garbage counted");
    }

    #[test]
    fn refusals_are_reported_with_their_code() {
        for code in [
            ProvisionCode::NotSafe,
            ProvisionCode::FlashError,
            ProvisionCode::InvalidId,
        ] {
            let mut s = UsbSession::new(MAC, (0, 1, 0));
            let mut brain = fake(code);
            s.on_bytes(&wire(&HostToBlimpUsb::Provision(prov(7))), &mut brain);
            assert_eq!(replies(&mut s), result(false, code));
        }
    }

    #[test]
    fn hello_reports_identity_without_the_key() {
        let mut s = UsbSession::new(MAC, (1, 2, 3));
        let mut brain = fake(ProvisionCode::Ok);
        s.on_bytes(&wire(&HostToBlimpUsb::HelloRequest), &mut brain);
        let r = replies(&mut s);
        let [BlimpUsbToHost::Hello(h)] = r.as_slice() else {
            core::panic!("{r:?}")
        };
        assert!(!h.provisioned);
        assert_eq!((h.blimp_id, h.swarm, h.name.as_str()), (0, 0, ""));
        brain.stored = Some(prov(9));
        s.on_bytes(&wire(&HostToBlimpUsb::HelloRequest), &mut brain);
        let mut buf = [0u8; MAX_FRAME];
        let n = s.poll_tx(&mut buf).unwrap();
        assert!(
            !buf[..n].windows(4).any(|w| w == [0x42; 4]),
            "key bytes never leave the blimp"
        );
        let h = match frame::decode::<BlimpUsbToHost>(&mut buf[..n]).unwrap() {
            BlimpUsbToHost::Hello(h) => h,
            other => core::panic!("{other:?}"),
        };
        assert!(h.provisioned);
        assert_eq!((h.blimp_id, h.swarm, h.name.as_str()), (9, 3, "b07"));
        assert_eq!((h.mac, h.fw_version), (MAC, (1, 2, 3)));
    }

    #[test]
    fn real_brain_persists_the_identity_across_a_reboot() {
        let mut brain = Blimp::new(BlimpConfig::new(MAC, 1, 0), RamFlash::new());
        let mut s = UsbSession::new(MAC, (0, 1, 0));
        s.on_bytes(&wire(&HostToBlimpUsb::Provision(prov(42))), &mut brain);
        assert_eq!(replies(&mut s), result(true, ProvisionCode::Ok));
        assert_eq!(brain.radio_id(), 42);
        // An invalid id is refused and changes nothing.
        s.on_bytes(&wire(&HostToBlimpUsb::Provision(prov(255))), &mut brain);
        assert_eq!(replies(&mut s), result(false, ProvisionCode::InvalidId));
        // Reboot on the same flash: the identity comes back from it.
        let again = Blimp::new(BlimpConfig::new(MAC, 1, 0), brain.into_flash());
        assert_eq!(again.radio_id(), 42);
        assert_eq!(again.stored_identity(), Some(&prov(42)));
    }
}
