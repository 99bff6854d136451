//! The provisioned identity (swarm key, swarm id, radio id, name) in flash.
//!
//! mochi-blimp keeps the key it gets from a USB `Provision` in RAM only; the parameter store
//! holds no secrets. The firmware persists the identity here, in its own two sectors next
//! to the parameter store, and reads it back at boot to build the brain's config.
//!
//! Two slots alternate, like the parameter store: a save erases the slot that does not hold
//! the newest valid record, writes the record with its CRC, then the commit word last. A
//! power cut at any byte leaves the old identity or the new one.
//!
//! Slot layout (little-endian): magic `b"MOID"` (0), version 1 (4), name length (5), swarm
//! id u16 (6), radio id (8), `0xFF` ×3 (9), generation u32 (12), key 32 bytes (16), name 16
//! bytes padded with `0xFF` (48), CRC-32C over bytes 0..64 (64), commit word `0x1D_C0FFEE`
//! (68).

use crc::{CRC_32_ISCSI, Crc};
use mochi_blimp::store::{Flash, FlashError, SECTOR_SIZE, STORE_SIZE};
use mochi_proto::usb::{MAX_NAME, Provision};

const MAGIC: [u8; 4] = *b"MOID";
const VERSION: u8 = 1;
const BODY: usize = 64;
const COMMIT: u32 = 0x1DC0_FFEE;
const SLOT_LEN: usize = BODY + 8;
const CRC: Crc<u32> = Crc::<u32>::new(&CRC_32_ISCSI);

/// Bytes the identity needs: two sectors from offset 0.
pub const IDENTITY_SIZE: usize = STORE_SIZE;

const _: () = assert!(MAX_NAME <= 16, "name field is 16 bytes");

/// Why the identity could not be read or written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IdentityError {
    /// The flash failed.
    Flash(FlashError),
    /// The flash is smaller than [`IDENTITY_SIZE`].
    TooSmall,
    /// The record read back after a save differs from what was written.
    Verify,
}

impl From<FlashError> for IdentityError {
    fn from(e: FlashError) -> Self {
        IdentityError::Flash(e)
    }
}

fn encode(p: &Provision, generation: u32) -> [u8; SLOT_LEN] {
    let mut b = [0xFFu8; SLOT_LEN];
    b[0..4].copy_from_slice(&MAGIC);
    b[4] = VERSION;
    b[5] = p.name.len() as u8;
    b[6..8].copy_from_slice(&p.swarm.to_le_bytes());
    b[8] = p.blimp_id;
    b[12..16].copy_from_slice(&generation.to_le_bytes());
    b[16..48].copy_from_slice(&p.swarm_key);
    b[48..48 + p.name.len()].copy_from_slice(p.name.as_bytes());
    let crc = CRC.checksum(&b[..BODY]);
    b[64..68].copy_from_slice(&crc.to_le_bytes());
    b[68..72].copy_from_slice(&COMMIT.to_le_bytes());
    b
}

fn decode(b: &[u8; SLOT_LEN]) -> Option<(Provision, u32)> {
    if b[0..4] != MAGIC || b[4] != VERSION {
        return None;
    }
    let word = |i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    if word(68) != COMMIT || word(64) != CRC.checksum(&b[..BODY]) {
        return None;
    }
    let n = usize::from(b[5]);
    if n > MAX_NAME {
        return None;
    }
    let name = core::str::from_utf8(&b[48..48 + n]).ok()?;
    let mut swarm_key = [0u8; 32];
    swarm_key.copy_from_slice(&b[16..48]);
    let p = Provision {
        swarm_key,
        swarm: u16::from_le_bytes([b[6], b[7]]),
        blimp_id: b[8],
        name: heapless::String::try_from(name).ok()?,
    };
    Some((p, word(12)))
}

fn read_slot<F: Flash>(flash: &mut F, slot: usize) -> Option<(Provision, u32)> {
    let mut b = [0u8; SLOT_LEN];
    flash.read((slot * SECTOR_SIZE) as u32, &mut b).ok()?;
    decode(&b)
}

/// The newest valid record: `(slot, generation, identity)`.
fn newest<F: Flash>(flash: &mut F) -> Option<(usize, u32, Provision)> {
    let a = read_slot(flash, 0).map(|(p, g)| (0, g, p));
    let b = read_slot(flash, 1).map(|(p, g)| (1, g, p));
    match (a, b) {
        (Some(a), Some(b)) => {
            // Wrapping comparison: b is newer if it is ahead by less than half the range.
            if b.1.wrapping_sub(a.1) as i32 > 0 {
                Some(b)
            } else {
                Some(a)
            }
        }
        (a, b) => a.or(b),
    }
}

/// Reads the identity (None = never provisioned, or both slots invalid).
pub fn load<F: Flash>(flash: &mut F) -> Result<Option<Provision>, IdentityError> {
    if flash.capacity() < IDENTITY_SIZE {
        return Err(IdentityError::TooSmall);
    }
    Ok(newest(flash).map(|(_, _, p)| p))
}

/// Persists `p` (power-cut safe; verified by reading it back).
pub fn save<F: Flash>(flash: &mut F, p: &Provision) -> Result<(), IdentityError> {
    if flash.capacity() < IDENTITY_SIZE {
        return Err(IdentityError::TooSmall);
    }
    let (slot, generation) = match newest(flash) {
        Some((s, g, _)) => (1 - s, g.wrapping_add(1)),
        None => (0, 1),
    };
    let at = (slot * SECTOR_SIZE) as u32;
    let rec = encode(p, generation);
    flash.erase(at)?;
    flash.write(at, &rec[..BODY + 4])?;
    flash.write(at + (BODY + 4) as u32, &rec[BODY + 4..])?;
    match read_slot(flash, slot) {
        Some((back, g)) if g == generation && back == *p => Ok(()),
        _ => Err(IdentityError::Verify),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mochi_blimp::store::{Cut, RamFlash};
    use std::prelude::rust_2024::*;

    fn prov(id: u8, name: &str, key: u8) -> Provision {
        Provision {
            swarm_key: [key; 32],
            swarm: 0x0102,
            blimp_id: id,
            name: heapless::String::try_from(name).unwrap(),
        }
    }

    #[test]
    fn blank_flash_is_unprovisioned_then_save_load_round_trips() {
        let mut f = RamFlash::strict();
        assert_eq!(load(&mut f).unwrap(), None);
        let p = prov(7, "b07", 0xA5);
        save(&mut f, &p).unwrap();
        assert_eq!(load(&mut f).unwrap(), Some(p.clone()));
        let q = prov(8, "longest-name-15", 0x5A);
        save(&mut f, &q).unwrap();
        assert_eq!(load(&mut f).unwrap(), Some(q), "newer record wins");
    }

    #[test]
    fn power_cut_at_any_byte_or_erase_leaves_old_or_new() {
        let old = prov(7, "b07", 1);
        let new = prov(9, "b09", 2);
        // Count the bytes a save writes.
        let mut probe = RamFlash::new();
        save(&mut probe, &old).unwrap();
        let before = probe.bytes_written();
        save(&mut probe, &new).unwrap();
        let per_save = probe.bytes_written() - before;
        for cut in (0..per_save).map(Cut::AfterBytes).chain([Cut::InErase(0)]) {
            let mut f = RamFlash::new();
            save(&mut f, &old).unwrap();
            f.arm(cut);
            let _ = save(&mut f, &new);
            f.power_on();
            let got = load(&mut f).unwrap();
            assert!(
                got == Some(old.clone()) || got == Some(new.clone()),
                "{cut:?}: {got:?}"
            );
        }
    }

    #[test]
    fn corrupt_slot_is_ignored() {
        let mut f = RamFlash::new();
        let p = prov(3, "b03", 9);
        save(&mut f, &p).unwrap();
        // Flip key bits in slot 0: CRC fails, nothing else valid.
        f.write(16, &[0, 0, 0, 0]).unwrap();
        assert_eq!(load(&mut f).unwrap(), None);
    }
}
