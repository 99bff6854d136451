//! A byte-exact fake of the original transceiver (`BaseTranseiver.ino`) and of original
//! blimps as the transceiver sees them, built from the documented behaviour (original §2,
//! §3.7–3.8) for tests and end-to-end runs.
//!
//! [`FakeTransceiver`] is sans-IO: [`FakeTransceiver::feed`] takes one USB transfer of bytes
//! and returns what the transceiver prints. It reads one opcode, then the fixed body (bodies
//! may span transfers, as `Serial.readBytes` waits), keeps a per-MAC peer table (broadcast
//! added at boot, ESP-IDF's 20-peer limit, re-adding fails), prints the original's lines,
//! and for `D` forwards **whatever else is in the same transfer** (≤ 250 bytes) as the
//! preference, as the original's `Serial.available()` read does. Telemetry from blimps
//! ([`FakeTransceiver::receive`], 28-byte `ReceivedData` only) is stored by flag slot,
//! the sender ignored, last writer wins; `I` answers slot 1 as 24 raw bytes + CRLF or
//! "No Data.\r\n", and the slot is not cleared by reading.
//!
//! Which commands print: `A` ("Added peer successfully." / "Failed to add peer"), `C`
//! ("Sent Controls!", whether or not the send succeeded) and `I`. `R`, `G` and `D` print
//! nothing (the original's send callback is empty).

use std::collections::BTreeSet;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use mochi_proto::ids::Mac;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};

use crate::codec::{
    CONTROL_LEN, GROUND_MAGIC, LegacyTelemetry, MAX_PREF_MESSAGE, PREF_MAGIC, PrefValue,
    RECEIVED_DATA_LEN, ReceivedData, op, parse_pref_message,
};
use crate::parser::lines;

/// ESP-IDF's peer table size (broadcast included).
pub const MAX_PEERS: usize = 20;
/// Telemetry slots (`MAX_FLAGS`).
pub const MAX_FLAGS: usize = 6;

/// One ESP-NOW transmission of the transceiver.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AirPacket {
    /// Destination.
    pub dst: Mac,
    /// Payload.
    pub payload: Vec<u8>,
}

#[derive(Debug, Clone)]
enum Rx {
    Idle,
    Body { op: u8, need: usize, buf: Vec<u8> },
}

/// The fake transceiver (see the module docs).
#[derive(Debug, Clone)]
pub struct FakeTransceiver {
    mac: Mac,
    peers: BTreeSet<Mac>,
    rx: Rx,
    slots: [Option<[u8; 24]>; MAX_FLAGS],
    air: Vec<AirPacket>,
    /// Every byte received over serial, in order.
    pub serial_in: Vec<u8>,
    /// Bytes that were not an opcode (ignored, as the original's `switch` does).
    pub ignored: usize,
    /// `esp_now_send` calls that failed (destination not a peer, empty payload).
    pub send_errors: usize,
}

impl FakeTransceiver {
    /// A transceiver with its own STA MAC `mac`, just booted (broadcast peer added).
    pub fn new(mac: Mac) -> Self {
        let mut peers = BTreeSet::new();
        peers.insert(Mac::BROADCAST);
        Self {
            mac,
            peers,
            rx: Rx::Idle,
            slots: [None; MAX_FLAGS],
            air: Vec::new(),
            serial_in: Vec::new(),
            ignored: 0,
            send_errors: 0,
        }
    }

    /// What it prints at boot: its MAC, then "Do not use this MAC.".
    pub fn banner(&self) -> Vec<u8> {
        let m = self.mac.0;
        format!(
            "{:02X}:{:02X}:{:02X}:{:02X}:{:02X}:{:02X}\r\n{}\r\n",
            m[0],
            m[1],
            m[2],
            m[3],
            m[4],
            m[5],
            lines::DO_NOT_USE
        )
        .into_bytes()
    }

    /// The peer table (broadcast included).
    pub fn peers(&self) -> &BTreeSet<Mac> {
        &self.peers
    }

    /// ESP-NOW packets sent so far (and clears them).
    pub fn take_air(&mut self) -> Vec<AirPacket> {
        std::mem::take(&mut self.air)
    }

    /// ESP-NOW packets sent so far.
    pub fn air(&self) -> &[AirPacket] {
        &self.air
    }

    fn send(&mut self, dst: Mac, payload: Vec<u8>) {
        if payload.is_empty() || !self.peers.contains(&dst) {
            self.send_errors += 1;
            return;
        }
        self.air.push(AirPacket { dst, payload });
    }

    fn body_len(op: u8) -> Option<usize> {
        match op {
            op::ADD | op::REMOVE | op::GROUND | op::PREF => Some(6),
            op::CONTROL => Some(6 + 4 * CONTROL_LEN),
            op::TELEMETRY => Some(0),
            _ => None,
        }
    }

    /// One USB transfer from the PC; returns what the transceiver prints.
    pub fn feed(&mut self, chunk: &[u8]) -> Vec<u8> {
        self.serial_in.extend_from_slice(chunk);
        let mut out = Vec::new();
        let mut i = 0;
        while i < chunk.len() {
            match &mut self.rx {
                Rx::Idle => {
                    let b = chunk[i];
                    i += 1;
                    match Self::body_len(b) {
                        Some(0) => self.execute(b, &[], &mut out),
                        Some(n) => {
                            self.rx = Rx::Body {
                                op: b,
                                need: n,
                                buf: Vec::with_capacity(n),
                            }
                        }
                        None => self.ignored += 1,
                    }
                }
                Rx::Body { op, need, buf } => {
                    let take = (*need - buf.len()).min(chunk.len() - i);
                    buf.extend_from_slice(&chunk[i..i + take]);
                    i += take;
                    if buf.len() == *need {
                        let (op, body) = (*op, std::mem::take(buf));
                        self.rx = Rx::Idle;
                        if op == op::PREF {
                            // `Serial.available()` bytes: the rest of this transfer.
                            let n = (chunk.len() - i).min(MAX_PREF_MESSAGE);
                            let msg = chunk[i..i + n].to_vec();
                            i += n;
                            self.execute_pref(&body, msg);
                        } else {
                            self.execute(op, &body, &mut out);
                        }
                    }
                }
            }
        }
        out
    }

    fn mac_of(body: &[u8]) -> Mac {
        let mut m = [0u8; 6];
        m.copy_from_slice(&body[..6]);
        Mac(m)
    }

    fn execute_pref(&mut self, body: &[u8], msg: Vec<u8>) {
        let mac = Self::mac_of(body);
        self.send(mac, msg);
    }

    fn execute(&mut self, op: u8, body: &[u8], out: &mut Vec<u8>) {
        let line = |out: &mut Vec<u8>, s: &str| {
            out.extend_from_slice(s.as_bytes());
            out.extend_from_slice(b"\r\n");
        };
        match op {
            op::ADD => {
                let mac = Self::mac_of(body);
                if self.peers.contains(&mac) || self.peers.len() >= MAX_PEERS {
                    line(out, lines::FAILED_PEER);
                } else {
                    self.peers.insert(mac);
                    line(out, lines::ADDED_PEER);
                }
            }
            op::REMOVE => {
                let mac = Self::mac_of(body);
                self.peers.remove(&mac);
            }
            op::CONTROL => {
                let mac = Self::mac_of(body);
                self.send(mac, body[6..].to_vec());
                line(out, lines::SENT_CONTROLS);
            }
            op::GROUND => {
                let mac = Self::mac_of(body);
                let mut p = vec![GROUND_MAGIC];
                p.extend_from_slice(&self.mac.0);
                self.send(mac, p);
            }
            op::TELEMETRY => match self.slots[1] {
                Some(v) => {
                    out.extend_from_slice(&v);
                    out.extend_from_slice(b"\r\n");
                }
                None => line(out, lines::NO_DATA),
            },
            _ => {}
        }
    }

    /// An ESP-NOW packet from a blimp: only 28-byte `ReceivedData` is kept, by flag slot.
    pub fn receive(&mut self, payload: &[u8]) {
        if let Some(d) = ReceivedData::from_bytes(payload)
            && (0..MAX_FLAGS as i32).contains(&d.flag)
        {
            self.slots[d.flag as usize] = Some(d.values.to_bytes());
        }
    }
}

/// An original blimp as seen over ESP-NOW: it takes 52-byte control packets, 0x68
/// preferences (stored as its NVS would: keys ≤ 15 characters, written on change) and the
/// 0x70 ground registration, and reports `ReceivedData{flag 1, …}` while `[6]==1`.
#[derive(Debug, Clone, PartialEq)]
pub struct FakeBlimp {
    /// Its MAC.
    pub mac: Mac,
    /// The ground MAC registered by `G`.
    pub ground: Option<Mac>,
    /// The last control vector.
    pub control: Option<[f32; CONTROL_LEN]>,
    /// Every control vector received.
    pub controls: Vec<[f32; CONTROL_LEN]>,
    /// Flash contents.
    pub nvs: std::collections::BTreeMap<String, PrefValue>,
    /// Preference messages whose `put` failed (key over 15 characters).
    pub nvs_failures: usize,
    /// Times `[11]=1` made it reload its parameters.
    pub reloads: usize,
    /// Its state, reported when feedback is on.
    pub sample: LegacyTelemetry,
    /// Height setpoint as the original ManualState computes it.
    pub z_sp: f32,
    /// Yaw setpoint likewise.
    pub yaw_sp: f32,
}

impl FakeBlimp {
    /// A blimp at rest.
    pub fn new(mac: Mac) -> Self {
        Self {
            mac,
            ground: None,
            control: None,
            controls: Vec::new(),
            nvs: Default::default(),
            nvs_failures: 0,
            reloads: 0,
            sample: LegacyTelemetry::default(),
            z_sp: 0.0,
            yaw_sp: 0.0,
        }
    }

    /// One ESP-NOW packet addressed to it (or broadcast).
    pub fn on_air(&mut self, payload: &[u8]) {
        if payload.len() == 4 * CONTROL_LEN {
            let mut v = [0f32; CONTROL_LEN];
            for (i, x) in v.iter_mut().enumerate() {
                let b = &payload[i * 4..i * 4 + 4];
                *x = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            }
            if v[11] == 1.0 {
                self.reloads += 1;
            }
            if v[0] == 1.0 {
                // ManualState: increments while non-zero, hold otherwise.
                if v[2] != 0.0 {
                    self.z_sp = self.sample.height + 5.0 * v[2];
                }
                if v[4] != 0.0 {
                    self.yaw_sp = self.sample.yaw + 5.0 * v[4];
                }
            }
            self.control = Some(v);
            self.controls.push(v);
            return;
        }
        match payload.first() {
            Some(&PREF_MAGIC) => {
                if let Some((k, v)) = parse_pref_message(payload) {
                    if k.len() > 15 {
                        self.nvs_failures += 1;
                    } else {
                        self.nvs.insert(k, v);
                    }
                }
            }
            Some(&GROUND_MAGIC) if payload.len() == 7 => {
                let mut m = [0u8; 6];
                m.copy_from_slice(&payload[1..]);
                self.ground = Some(Mac(m));
            }
            _ => {}
        }
    }

    /// The packet it sends now, if feedback is on and a ground MAC is registered.
    pub fn telemetry(&self) -> Option<[u8; RECEIVED_DATA_LEN]> {
        let on = self.control.is_some_and(|c| c[6] == 1.0);
        (on && self.ground.is_some()).then(|| {
            ReceivedData {
                flag: 1,
                values: self.sample,
            }
            .to_bytes()
        })
    }
}

/// A transceiver and the blimps in its radio range.
#[derive(Debug, Clone)]
pub struct FakeRig {
    /// The transceiver.
    pub transceiver: FakeTransceiver,
    /// The blimps.
    pub blimps: Vec<FakeBlimp>,
}

impl FakeRig {
    /// Deliver the transceiver's pending ESP-NOW packets to the blimps.
    pub fn deliver(&mut self) {
        for p in self.transceiver.take_air() {
            for b in &mut self.blimps {
                if p.dst == b.mac || p.dst == Mac::BROADCAST {
                    b.on_air(&p.payload);
                }
            }
        }
    }

    /// Every blimp with feedback on reports once (the last one wins slot 1).
    pub fn report(&mut self) {
        let pkts: Vec<_> = self
            .blimps
            .iter()
            .filter_map(FakeBlimp::telemetry)
            .collect();
        for p in pkts {
            self.transceiver.receive(&p);
        }
    }

    /// The blimp with this MAC.
    pub fn blimp(&mut self, mac: Mac) -> Option<&mut FakeBlimp> {
        self.blimps.iter_mut().find(|b| b.mac == mac)
    }
}

/// Serve `rig` on a byte stream until it closes: print the boot banner, then treat each
/// read as one USB transfer, deliver radio packets, and let the blimps report every
/// `report_every` (the original blimp sends at most 3 Hz).
pub async fn serve<S>(stream: S, rig: Arc<Mutex<FakeRig>>, report_every: Duration)
where
    S: AsyncRead + AsyncWrite + Unpin,
{
    let (mut rd, mut wr) = tokio::io::split(stream);
    let banner = match rig.lock() {
        Ok(r) => r.transceiver.banner(),
        Err(_) => return,
    };
    if wr.write_all(&banner).await.is_err() {
        return;
    }
    let mut tick = tokio::time::interval(report_every);
    let mut buf = vec![0u8; 512];
    loop {
        tokio::select! {
            r = rd.read(&mut buf) => {
                let n = match r { Ok(0) | Err(_) => return, Ok(n) => n };
                let out = match rig.lock() {
                    Ok(mut g) => { let o = g.transceiver.feed(&buf[..n]); g.deliver(); o }
                    Err(_) => return,
                };
                if !out.is_empty() && wr.write_all(&out).await.is_err() {
                    return;
                }
            }
            _ = tick.tick() => {
                if let Ok(mut g) = rig.lock() { g.report(); }
            }
        }
    }
}
