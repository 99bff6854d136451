//! The provisioned identity (swarm key, swarm id, radio id, name) in sectors 2 and 3 of the
//! store: two slots, a generation, a CRC and a commit word written last, like the parameter
//! slots. The record format is the one `mochi-drivers`' `identity` module already wrote at
//! the same place in the firmware's flash, so blimps provisioned before keep their identity.

use super::{CRC, Flash, FlashError, SECTOR_SIZE, StoreError, le32, newer};
use mochi_proto::ids::is_blimp_id;
use mochi_proto::usb::{MAX_NAME, Provision};

/// First byte of the identity region (sector 2).
pub(super) const REGION: u32 = 2 * SECTOR_SIZE as u32;
pub(super) const MAGIC: [u8; 4] = *b"MOID";
pub(super) const VERSION: u8 = 1;
/// Bytes covered by the CRC.
pub(super) const BODY: usize = 64;
/// Body, CRC, commit word.
pub(super) const RECORD_LEN: usize = BODY + 8;
pub(super) const COMMIT: u32 = 0x1DC0_FFEE;

const _: () = assert!(MAX_NAME <= 16, "the name field is 16 bytes");

pub(super) fn slot_offset(slot: u8) -> u32 {
    REGION + u32::from(slot) * SECTOR_SIZE as u32
}

/// The record bytes of `p` with generation `generation` (commit word included).
pub(super) fn encode(p: &Provision, generation: u32) -> [u8; RECORD_LEN] {
    let mut b = [0xFFu8; RECORD_LEN];
    let name = p.name.as_bytes();
    let n = name.len().min(MAX_NAME);
    b[0..4].copy_from_slice(&MAGIC);
    b[4] = VERSION;
    b[5] = n as u8;
    b[6..8].copy_from_slice(&p.swarm.to_le_bytes());
    b[8] = p.blimp_id;
    b[12..16].copy_from_slice(&generation.to_le_bytes());
    b[16..48].copy_from_slice(&p.swarm_key);
    b[48..48 + n].copy_from_slice(&name[..n]);
    let crc = CRC.checksum(&b[..BODY]);
    b[BODY..BODY + 4].copy_from_slice(&crc.to_le_bytes());
    b[BODY + 4..].copy_from_slice(&COMMIT.to_le_bytes());
    b
}

/// A fully checked record: `(identity, generation)`, or `None` if the bytes are not one.
pub(super) fn decode(b: &[u8; RECORD_LEN]) -> Option<(Provision, u32)> {
    if b[0..4] != MAGIC || b[4] != VERSION {
        return None;
    }
    if le32(b, BODY + 4) != COMMIT || le32(b, BODY) != CRC.checksum(&b[..BODY]) {
        return None;
    }
    let n = usize::from(b[5]);
    if n == 0 || n > MAX_NAME || !is_blimp_id(b[8]) {
        return None;
    }
    let name = core::str::from_utf8(b.get(48..48 + n)?).ok()?;
    let mut swarm_key = [0u8; 32];
    swarm_key.copy_from_slice(&b[16..48]);
    let p = Provision {
        swarm_key,
        swarm: u16::from_le_bytes([b[6], b[7]]),
        blimp_id: b[8],
        name: heapless::String::try_from(name).ok()?,
    };
    Some((p, le32(b, 12)))
}

/// What one identity slot holds.
pub(super) enum SlotState {
    /// Never written since its erase.
    Blank,
    /// Something that is not a valid record (torn, erased halfway, corrupt).
    Invalid,
    /// A valid record.
    Valid(Provision, u32),
}

pub(super) fn read_slot<F: Flash>(flash: &mut F, slot: u8) -> Result<SlotState, FlashError> {
    let mut b = [0u8; RECORD_LEN];
    flash.read(slot_offset(slot), &mut b)?;
    Ok(match decode(&b) {
        Some((p, g)) => SlotState::Valid(p, g),
        None if b.iter().all(|&x| x == 0xFF) => SlotState::Blank,
        None => SlotState::Invalid,
    })
}

/// The newest valid record in the region.
pub(super) struct Found {
    /// `(slot, generation, identity)` of the newest valid record.
    pub newest: Option<(u8, u32, Provision)>,
    /// Slots that held something invalid, or could not be read.
    pub invalid: u8,
    /// First read error, if any.
    pub error: Option<FlashError>,
}

pub(super) fn scan<F: Flash>(flash: &mut F) -> Found {
    let mut found = Found {
        newest: None,
        invalid: 0,
        error: None,
    };
    for slot in 0..2u8 {
        match read_slot(flash, slot) {
            Ok(SlotState::Valid(p, g)) => {
                let replace = match &found.newest {
                    Some((_, best, _)) => newer(g, *best),
                    None => true,
                };
                if replace {
                    found.newest = Some((slot, g, p));
                }
            }
            Ok(SlotState::Blank) => {}
            Ok(SlotState::Invalid) => found.invalid += 1,
            Err(e) => {
                found.invalid += 1;
                found.error.get_or_insert(e);
            }
        }
    }
    found
}

/// Writes `p` into the slot that does not hold the newest valid record (found by reading
/// the flash, so another writer's record is never overwritten): erase, body and CRC,
/// commit word last, then read back. Returns the slot and generation written.
pub(super) fn write<F: Flash>(flash: &mut F, p: &Provision) -> Result<(u8, u32), StoreError> {
    let found = scan(flash);
    if let Some(e) = found.error {
        return Err(StoreError::Flash(e));
    }
    let (slot, generation) = match found.newest {
        Some((s, g, _)) => (1 - s, g.wrapping_add(1)),
        None => (0, 1),
    };
    let at = slot_offset(slot);
    let rec = encode(p, generation);
    flash.erase(at)?;
    flash.write(at, &rec[..BODY + 4])?;
    flash.write(at + (BODY + 4) as u32, &rec[BODY + 4..])?;
    match read_slot(flash, slot)? {
        SlotState::Valid(back, g) if g == generation && back == *p => Ok((slot, generation)),
        _ => Err(StoreError::Verify),
    }
}
