//! The blimp's own USB serial: identity and provisioning, sans-IO.
//!
//! The host (`mochi provision`) sends [`HostToBlimpUsb`] frames; the blimp answers with
//! [`BlimpUsbToHost`]. A `Provision` is the only way the swarm key reaches a blimp: it
//! exists on this link and nowhere else (the brain refuses a radio-borne one). Handling:
//!
//! 1. the brain checks and applies it in RAM ([`UsbBrain::provision_usb`]: valid id and
//!    name, safe state);
//! 2. only if it accepts, the identity is saved to its flash sectors ([`crate::identity`])
//!    and read back;
//! 3. the host gets `ProvisionResult { ok, code }`; `ok` only when both steps succeeded.
//!
//! `HelloRequest` returns the identity (never the key). Garbage on the line is skipped by
//! the frame decoder and counted.

use heapless::Deque;
use mochi_blimp::store::Flash;
use mochi_proto::frame::{self, FrameDecoder, FrameStats, MAX_FRAME};
use mochi_proto::ids::Mac;
use mochi_proto::usb::{BlimpHello, BlimpUsbToHost, HostToBlimpUsb, Provision, ProvisionCode};

use crate::identity;

/// What the USB session needs from the brain.
pub trait UsbBrain {
    /// Applies a provisioning in RAM (or refuses it).
    fn provision_usb(&mut self, p: Provision) -> ProvisionCode;
}

impl<F: Flash> UsbBrain for mochi_blimp::Blimp<F> {
    fn provision_usb(&mut self, p: Provision) -> ProvisionCode {
        mochi_blimp::Blimp::provision_usb(self, p)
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
    identity: Option<Provision>,
    dropped_replies: u32,
}

impl UsbSession {
    /// A session for a blimp with this MAC and firmware version, and the identity read
    /// from flash at boot (None = not provisioned).
    pub fn new(mac: Mac, fw_version: (u8, u8, u8), identity: Option<Provision>) -> Self {
        Self {
            decoder: FrameDecoder::new(),
            out: Deque::new(),
            mac,
            fw_version,
            identity,
            dropped_replies: 0,
        }
    }

    /// The current identity.
    pub fn identity(&self) -> Option<&Provision> {
        self.identity.as_ref()
    }

    /// The `Hello` this blimp answers with.
    pub fn hello(&self) -> BlimpHello {
        let id = self.identity.as_ref();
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
    pub fn on_bytes<B: UsbBrain, F: Flash>(
        &mut self,
        bytes: &[u8],
        brain: &mut B,
        id_flash: &mut F,
    ) {
        for &b in bytes {
            if let Some(Ok(msg)) = self.decoder.feed(b) {
                self.handle(msg, brain, id_flash);
            }
        }
    }

    /// Handles one decoded message.
    pub fn handle<B: UsbBrain, F: Flash>(
        &mut self,
        msg: HostToBlimpUsb,
        brain: &mut B,
        id_flash: &mut F,
    ) {
        match msg {
            HostToBlimpUsb::HelloRequest => {
                let h = self.hello();
                self.reply(BlimpUsbToHost::Hello(h));
            }
            HostToBlimpUsb::Provision(p) => {
                let mut code = brain.provision_usb(p.clone());
                if code == ProvisionCode::Ok {
                    match identity::save(id_flash, &p) {
                        Ok(()) => self.identity = Some(p),
                        Err(_) => code = ProvisionCode::FlashError,
                    }
                }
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
        seen: Vec<Provision>,
    }

    impl UsbBrain for FakeBrain {
        fn provision_usb(&mut self, p: Provision) -> ProvisionCode {
            self.seen.push(p);
            self.answer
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

    const MAC: Mac = Mac([1, 2, 3, 4, 5, 6]);

    #[test]
    fn provision_is_applied_saved_and_confirmed() {
        let mut s = UsbSession::new(MAC, (0, 1, 0), None);
        let mut brain = FakeBrain {
            answer: ProvisionCode::Ok,
            seen: Vec::new(),
        };
        let mut f = RamFlash::new();
        // Garbage first, then the frame split in two chunks.
        let mut bytes = vec![0x13, 0x37, 0x00];
        bytes.extend(wire(&HostToBlimpUsb::Provision(prov(7))));
        let (a, b) = bytes.split_at(9);
        s.on_bytes(a, &mut brain, &mut f);
        s.on_bytes(b, &mut brain, &mut f);
        assert_eq!(
            replies(&mut s),
            vec![BlimpUsbToHost::ProvisionResult {
                ok: true,
                code: ProvisionCode::Ok
            }]
        );
        assert_eq!(brain.seen, vec![prov(7)]);
        assert_eq!(identity::load(&mut f).unwrap(), Some(prov(7)), "persisted");
        assert!(s.rx_stats().dropped() >= 1, "garbage counted");
    }

    #[test]
    fn refused_provision_leaves_flash_untouched() {
        let mut s = UsbSession::new(MAC, (0, 1, 0), None);
        let mut brain = FakeBrain {
            answer: ProvisionCode::NotSafe,
            seen: Vec::new(),
        };
        let mut f = RamFlash::new();
        s.on_bytes(
            &wire(&HostToBlimpUsb::Provision(prov(7))),
            &mut brain,
            &mut f,
        );
        assert_eq!(
            replies(&mut s),
            vec![BlimpUsbToHost::ProvisionResult {
                ok: false,
                code: ProvisionCode::NotSafe
            }]
        );
        assert_eq!(f.bytes_written(), 0);
        assert_eq!(f.erases(), 0);
        assert!(s.identity().is_none());
    }

    #[test]
    fn flash_failure_is_reported_as_flash_error() {
        let mut s = UsbSession::new(MAC, (0, 1, 0), None);
        let mut brain = FakeBrain {
            answer: ProvisionCode::Ok,
            seen: Vec::new(),
        };
        let mut f = RamFlash::new();
        f.arm(mochi_blimp::store::Cut::InErase(0));
        s.on_bytes(
            &wire(&HostToBlimpUsb::Provision(prov(7))),
            &mut brain,
            &mut f,
        );
        assert_eq!(
            replies(&mut s),
            vec![BlimpUsbToHost::ProvisionResult {
                ok: false,
                code: ProvisionCode::FlashError
            }]
        );
    }

    #[test]
    fn hello_reports_identity_without_the_key() {
        let mut s = UsbSession::new(MAC, (1, 2, 3), Some(prov(9)));
        let mut brain = FakeBrain {
            answer: ProvisionCode::Ok,
            seen: Vec::new(),
        };
        let mut f = RamFlash::new();
        s.on_bytes(&wire(&HostToBlimpUsb::HelloRequest), &mut brain, &mut f);
        let r = replies(&mut s);
        let [BlimpUsbToHost::Hello(h)] = r.as_slice() else {
            core::panic!("{r:?}")
        };
        assert!(h.provisioned);
        assert_eq!((h.blimp_id, h.swarm, h.name.as_str()), (9, 3, "b07"));
        assert_eq!(h.mac, MAC);
        assert_eq!(h.fw_version, (1, 2, 3));
        let mut buf = [0u8; MAX_FRAME];
        s.on_bytes(&wire(&HostToBlimpUsb::HelloRequest), &mut brain, &mut f);
        let n = s.poll_tx(&mut buf).unwrap();
        assert!(
            !buf[..n].windows(4).any(|w| w == [0x42; 4]),
            "key bytes never leave the blimp"
        );
    }

    #[test]
    fn real_brain_takes_the_provisioned_radio_id() {
        let cfg = BlimpConfig::new(MAC, 1, 0);
        let mut brain = Blimp::new(cfg, RamFlash::new());
        let mut s = UsbSession::new(MAC, (0, 1, 0), None);
        let mut f = RamFlash::new();
        s.on_bytes(
            &wire(&HostToBlimpUsb::Provision(prov(42))),
            &mut brain,
            &mut f,
        );
        assert_eq!(
            replies(&mut s),
            vec![BlimpUsbToHost::ProvisionResult {
                ok: true,
                code: ProvisionCode::Ok
            }]
        );
        assert_eq!(brain.radio_id(), 42);
        // An invalid id is refused by the brain and never stored.
        let mut f2 = RamFlash::new();
        s.on_bytes(
            &wire(&HostToBlimpUsb::Provision(prov(255))),
            &mut brain,
            &mut f2,
        );
        assert_eq!(
            replies(&mut s),
            vec![BlimpUsbToHost::ProvisionResult {
                ok: false,
                code: ProvisionCode::InvalidId
            }]
        );
        assert_eq!(f2.bytes_written(), 0);
    }
}
