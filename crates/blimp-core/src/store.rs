//! Flash store: the stored parameter bank, the boot epoch and the station's replay floor
//! in two flash sectors, and the provisioned identity (swarm key, swarm id, radio id, name)
//! in two more, so that a power cut at any moment leaves the old or the new set (or
//! identity), never a mix.
//!
//! # Flash model
//! [`Flash`] is shaped like NOR flash: a write can only turn 1 bits into 0 (it ANDs into
//! the old contents), an erase sets a whole 4096-byte sector to `0xFF`. The store only
//! writes at offsets and lengths that are multiples of 4 and needs [`STORE_SIZE`] bytes
//! (four sectors) starting at offset 0 of the flash it is given; a firmware adapter maps that
//! onto its partition. `RamFlash` (tests and feature `std`) is a RAM model of it that can
//! cut power at any byte of a write sequence and in the middle of an erase.
//!
//! # Flash layout
//! | sectors | bytes | content |
//! |---|---|---|
//! | 0, 1 | `0x0000..0x2000` | parameter slots 0 and 1 (the set, boot epoch, station floor) |
//! | 2, 3 | `0x2000..0x4000` | identity slots 0 and 1 (written only by [`Store::provision`]) |
//!
//! A flash of at least [`PARAMS_SIZE`] (two sectors) but less than [`STORE_SIZE`] still
//! keeps parameters and epochs; it has no identity ([`BootReport::identity_ok`] and
//! [`Store::provision`] say [`StoreError::TooSmall`]).
//!
//! # Layout of a parameter slot (one sector), little-endian
//! | offset | size | field |
//! |---:|---:|---|
//! | 0 | 4 | magic `b"MOCH"` |
//! | 4 | 1 | format version (1) |
//! | 5 | 1 | header length (32) |
//! | 6 | 2 | record count `n` |
//! | 8 | 4 | generation (higher = newer, compared with wrapping arithmetic) |
//! | 12 | 4 | schema hash of the table that wrote it ([`mochi_params::SCHEMA_HASH`]) |
//! | 16 | 4 | boot epoch (the epoch of the boot that wrote it, or of the running boot) |
//! | 20 | 4 | station epoch floor (newest station epoch accepted, for replay protection) |
//! | 24 | 4 | CRC-32C (Castagnoli) over bytes 0..24 and the `n` records |
//! | 28 | 4 | commit word `0x600D_5E7C`, written last |
//! | 32 | 8·n | records: `id u16`, `type u8` (0 bool, 1 i32, 2 f32), `0xFF`, `value u32` |
//!
//! A commit erases the slot that does not hold the newest valid set, writes the records,
//! then bytes 0..28 of the header, then the commit word. A slot is valid only if magic,
//! version, header length, count, commit word and CRC all check; boot takes the valid slot
//! with the highest generation. Until the commit word is complete the old slot stays the
//! newest valid one, so a power cut anywhere yields the old set; afterwards, the new one.
//!
//! # Layout of an identity slot (one sector; the first 72 bytes are used), little-endian
//! | offset | size | field |
//! |---:|---:|---|
//! | 0 | 4 | magic `b"MOID"` |
//! | 4 | 1 | format version (1) |
//! | 5 | 1 | name length `n` (1–15) |
//! | 6 | 2 | swarm id |
//! | 8 | 1 | radio id (1–254) |
//! | 9 | 3 | `0xFF` |
//! | 12 | 4 | generation (higher = newer, wrapping) |
//! | 16 | 32 | swarm key |
//! | 48 | 16 | name, UTF-8, padded with `0xFF` |
//! | 64 | 4 | CRC-32C over bytes 0..64 |
//! | 68 | 4 | commit word `0x1DC0_FFEE`, written last |
//!
//! [`Store::provision`] reads both identity slots, erases the one not holding the newest
//! valid record, writes bytes 0..68, then the commit word, and reads it back. Boot takes the
//! valid record with the highest generation, so a power cut anywhere leaves the old identity
//! (or none, on a blimp never provisioned) or the new one. The parameter commits and boot
//! epoch writes never touch these sectors. (This is the format `mochi-drivers`' `identity`
//! module wrote at the same place, so blimps provisioned by it keep their identity.)
//!
//! # Epochs
//! [`Store::boot`] reads the newest set, bumps the boot epoch and persists it (a commit of
//! the stored set) before returning: seal nothing with the new epoch unless
//! [`BootReport::epoch_saved`] is `Ok`, or an epoch could be reused after the next boot.
//! [`Store::note_station_epoch`] raises the station floor in RAM; the next [`Store::commit`]
//! or [`Store::save_epochs`] persists it.
//!
//! # Migration
//! A set written under another schema hash is read by id: known ids keep their values,
//! ids the table no longer has are dropped, new ids get defaults, values of the wrong type
//! or out of range fall back to defaults and are listed in [`BootReport::fallbacks`]. The
//! boot's epoch commit then rewrites the set under the current schema.
//!
//! Commit and provisioning policy (only in a safe state: disarmed, landed or e-stopped) is
//! the brain's decision, not the store's.

use crc::{CRC_32_ISCSI, Crc, Digest};
use mochi_params::{COUNT, Kind, Params, SCHEMA_HASH, TABLE, Value, index_of};
use mochi_proto::usb::Provision;

mod identity;
#[cfg(any(test, feature = "std"))]
mod ram;
#[cfg(any(test, feature = "std"))]
pub use ram::{Cut, RamFlash};

#[cfg(test)]
mod tests;

/// Erase unit of the flash, bytes.
pub const SECTOR_SIZE: usize = 4096;
/// Bytes the store uses: four sectors from offset 0 (two parameter slots, two identity
/// slots).
pub const STORE_SIZE: usize = 4 * SECTOR_SIZE;
/// Bytes the parameter slots use (sectors 0 and 1): the least flash the store boots on,
/// without an identity.
pub const PARAMS_SIZE: usize = 2 * SECTOR_SIZE;
/// Alignment (and length granularity) of every write the store issues.
pub const WRITE_ALIGN: usize = 4;

const MAGIC: [u8; 4] = *b"MOCH";
const VERSION: u8 = 1;
const HEADER_LEN: usize = 32;
const RECORD_LEN: usize = 8;
const COMMIT: u32 = 0x600D_5E7C;
/// Most records a slot can hold.
pub const MAX_RECORDS: usize = (SECTOR_SIZE - HEADER_LEN) / RECORD_LEN;
const CRC: Crc<u32> = Crc::<u32>::new(&CRC_32_ISCSI);
/// Records are written and read in chunks of this many bytes (stack buffer).
const CHUNK: usize = 16 * RECORD_LEN;

const _: () = assert!(
    COUNT <= MAX_RECORDS,
    "parameter table too large for one flash sector"
);

/// Why a flash operation failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlashError {
    /// Outside the flash.
    OutOfBounds,
    /// Offset or length not aligned as required.
    Unaligned,
    /// A write would turn a 0 bit into 1 (reported by strict models).
    NotErased,
    /// Power was lost (model) or the device stopped answering.
    PowerCut,
    /// Any other device error.
    Device,
}

/// NOR-like flash: writes only clear bits, erases set 4096-byte sectors to `0xFF`.
pub trait Flash {
    /// Size in bytes.
    fn capacity(&self) -> usize;
    /// Reads `buf.len()` bytes at `offset`.
    fn read(&mut self, offset: u32, buf: &mut [u8]) -> Result<(), FlashError>;
    /// Programs `data` at `offset`: each bit can only go from 1 to 0 (the result is
    /// `old & data`, or an error on flash that refuses). The store always passes offsets
    /// and lengths that are multiples of [`WRITE_ALIGN`].
    fn write(&mut self, offset: u32, data: &[u8]) -> Result<(), FlashError>;
    /// Erases the sector starting at `offset` (a multiple of [`SECTOR_SIZE`]) to `0xFF`.
    fn erase(&mut self, offset: u32) -> Result<(), FlashError>;
}

/// Why a store operation failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StoreError {
    /// The flash is smaller than [`PARAMS_SIZE`] (parameters) or [`STORE_SIZE`] (identity).
    TooSmall,
    /// A flash operation failed.
    Flash(FlashError),
    /// The slot read back after a commit is not what was written.
    Verify,
    /// The boot epoch reached `u32::MAX`; it cannot be bumped (re-provision the blimp).
    EpochExhausted,
}

impl From<FlashError> for StoreError {
    fn from(e: FlashError) -> Self {
        StoreError::Flash(e)
    }
}

/// Where the boot's values came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BootSource {
    /// No valid slot (blank or fully corrupt flash): defaults.
    Empty,
    /// Slot 0 or 1 with this generation.
    Slot {
        /// 0 or 1.
        index: u8,
        /// Its generation.
        generation: u32,
    },
}

/// Why a stored value was replaced by its default.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FallbackReason {
    /// Stored with another type than the table's.
    WrongType,
    /// Outside the table's range (or not finite, or a bool that is not 0/1).
    OutOfRange,
}

/// A stored value that fell back to its default.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fallback {
    /// Parameter id.
    pub id: u16,
    /// Why.
    pub reason: FallbackReason,
}

/// What [`Store::boot`] found and did.
#[derive(Debug, Clone, PartialEq)]
pub struct BootReport {
    /// This boot's epoch (previous stored epoch + 1; 1 on blank flash).
    pub epoch: u32,
    /// Whether the new epoch reached flash. Seal nothing with `epoch` unless `Ok`.
    pub epoch_saved: Result<(), StoreError>,
    /// The stored values (the brain's active set starts as this).
    pub params: Params,
    /// Where they came from.
    pub source: BootSource,
    /// The stored set was written under another schema hash and was migrated by id.
    pub migrated: bool,
    /// Values that fell back to defaults.
    pub fallbacks: heapless::Vec<Fallback, COUNT>,
    /// Stored records whose ids the table no longer has (migration).
    pub dropped: u16,
    /// Parameters absent from the stored set that got their defaults (migration).
    pub defaulted: u16,
    /// Slots that held something but were not valid (torn commit, erased, corrupt).
    pub invalid_slots: u8,
    /// The persisted station epoch floor.
    pub station_epoch: u32,
    /// The provisioned identity (contains the swarm key: never log or send it), `None` if
    /// the blimp was never provisioned or both identity slots are invalid.
    pub identity: Option<Provision>,
    /// Identity slot (0 or 1, within sectors 2–3) and generation it came from.
    pub identity_source: BootSource,
    /// Identity slots that held something but were not valid (torn write, corrupt).
    pub identity_invalid_slots: u8,
    /// `Err` when the identity region could not be read (flash smaller than
    /// [`STORE_SIZE`], or a read error).
    pub identity_ok: Result<(), StoreError>,
}

/// The store: a RAM copy of the stored bank plus the bookkeeping for the next commit.
/// It does not own the flash; every operation takes it as an argument.
#[derive(Debug, Clone, PartialEq)]
pub struct Store {
    stored: Params,
    stored_hash: u32,
    /// Slot holding the newest valid set, if any.
    current: Option<u8>,
    generation: u32,
    boot_epoch: u32,
    /// Persisted station floor.
    saved_station_epoch: u32,
    /// Station floor in RAM (persisted at the next commit).
    station_epoch: u32,
    /// The stored identity.
    identity: Option<Provision>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Header {
    count: u16,
    generation: u32,
    schema: u32,
    boot_epoch: u32,
    station_epoch: u32,
}

fn slot_offset(slot: u8) -> u32 {
    u32::from(slot) * SECTOR_SIZE as u32
}

fn kind_code(k: Kind) -> u8 {
    match k {
        Kind::Bool => 0,
        Kind::I32 => 1,
        Kind::F32 => 2,
    }
}

fn le32(b: &[u8], at: usize) -> u32 {
    let mut w = [0u8; 4];
    if let Some(s) = b.get(at..at + 4) {
        w.copy_from_slice(s);
    }
    u32::from_le_bytes(w)
}

fn le16(b: &[u8], at: usize) -> u16 {
    let mut w = [0u8; 2];
    if let Some(s) = b.get(at..at + 2) {
        w.copy_from_slice(s);
    }
    u16::from_le_bytes(w)
}

/// `a` is newer than `b` in wrapping (serial number) order.
fn newer(a: u32, b: u32) -> bool {
    (a.wrapping_sub(b) as i32) > 0
}

fn header_bytes(h: &Header) -> [u8; HEADER_LEN] {
    let mut b = [0xFFu8; HEADER_LEN];
    b[0..4].copy_from_slice(&MAGIC);
    b[4] = VERSION;
    b[5] = HEADER_LEN as u8;
    b[6..8].copy_from_slice(&h.count.to_le_bytes());
    b[8..12].copy_from_slice(&h.generation.to_le_bytes());
    b[12..16].copy_from_slice(&h.schema.to_le_bytes());
    b[16..20].copy_from_slice(&h.boot_epoch.to_le_bytes());
    b[20..24].copy_from_slice(&h.station_epoch.to_le_bytes());
    b
}

/// Reads and fully checks a slot's header and records (CRC). `None` if not valid.
fn read_valid_header<F: Flash>(flash: &mut F, slot: u8) -> Result<Option<Header>, FlashError> {
    let base = slot_offset(slot);
    let mut hb = [0u8; HEADER_LEN];
    flash.read(base, &mut hb)?;
    if hb[0..4] != MAGIC || hb[4] != VERSION || usize::from(hb[5]) != HEADER_LEN {
        return Ok(None);
    }
    if le32(&hb, 28) != COMMIT {
        return Ok(None);
    }
    let count = le16(&hb, 6);
    if usize::from(count) > MAX_RECORDS {
        return Ok(None);
    }
    let mut digest: Digest<'_, u32> = CRC.digest();
    digest.update(&hb[0..24]);
    let mut left = usize::from(count) * RECORD_LEN;
    let mut off = base + HEADER_LEN as u32;
    let mut buf = [0u8; CHUNK];
    while left > 0 {
        let n = left.min(CHUNK);
        let chunk = &mut buf[..n];
        flash.read(off, chunk)?;
        digest.update(chunk);
        left -= n;
        off += n as u32;
    }
    if digest.finalize() != le32(&hb, 24) {
        return Ok(None);
    }
    Ok(Some(Header {
        count,
        generation: le32(&hb, 8),
        schema: le32(&hb, 12),
        boot_epoch: le32(&hb, 16),
        station_epoch: le32(&hb, 20),
    }))
}

/// True if the slot is entirely erased (nothing was ever written since the last erase).
fn slot_blank<F: Flash>(flash: &mut F, slot: u8) -> Result<bool, FlashError> {
    let mut hb = [0u8; HEADER_LEN];
    flash.read(slot_offset(slot), &mut hb)?;
    Ok(hb.iter().all(|&b| b == 0xFF))
}

struct Loaded {
    params: Params,
    fallbacks: heapless::Vec<Fallback, COUNT>,
    dropped: u16,
    defaulted: u16,
}

/// Reads a valid slot's records into a value set, migrating by id.
fn load_records<F: Flash>(flash: &mut F, slot: u8, h: &Header) -> Result<Loaded, FlashError> {
    let mut params = Params::defaults();
    let mut fallbacks = heapless::Vec::new();
    let mut seen = [false; COUNT];
    let mut dropped = 0u16;
    let mut buf = [0u8; CHUNK];
    let mut left = usize::from(h.count) * RECORD_LEN;
    let mut off = slot_offset(slot) + HEADER_LEN as u32;
    while left > 0 {
        let n = left.min(CHUNK);
        let chunk = &mut buf[..n];
        flash.read(off, chunk)?;
        for rec in chunk.chunks_exact(RECORD_LEN) {
            let id = le16(rec, 0);
            let code = rec.get(2).copied().unwrap_or(0xFF);
            let bits = le32(rec, 4);
            let Some(index) = index_of(id) else {
                dropped = dropped.saturating_add(1);
                continue;
            };
            let Some(def) = TABLE.get(index) else {
                continue;
            };
            if let Some(s) = seen.get_mut(index) {
                *s = true;
            }
            let reason = if code != kind_code(def.kind) {
                Some(FallbackReason::WrongType)
            } else if params.set_bits_at(index, bits).is_err() {
                Some(FallbackReason::OutOfRange)
            } else {
                None
            };
            if let Some(reason) = reason {
                // Leave (or put back) the default.
                let _ = params.set(def.id, def.default);
                if let Some(f) = fallbacks.iter_mut().find(|f: &&mut Fallback| f.id == id) {
                    f.reason = reason;
                } else {
                    let _ = fallbacks.push(Fallback { id, reason });
                }
            } else if let Some(pos) = fallbacks.iter().position(|f| f.id == id) {
                // A later duplicate record was fine: it wins.
                fallbacks.remove(pos);
            }
        }
        left -= n;
        off += n as u32;
    }
    let defaulted = seen.iter().filter(|s| !**s).count() as u16;
    Ok(Loaded {
        params,
        fallbacks,
        dropped,
        defaulted,
    })
}

fn record_bytes(id: u16, v: Value) -> [u8; RECORD_LEN] {
    let mut r = [0xFFu8; RECORD_LEN];
    r[0..2].copy_from_slice(&id.to_le_bytes());
    r[2] = kind_code(mochi_params::kind_of(v));
    r[4..8].copy_from_slice(&mochi_params::value_bits(v).to_le_bytes());
    r
}

/// Erases `slot` and writes a complete set into it (records, header, commit word last).
/// `records` must yield at most [`MAX_RECORDS`] items; `generation`, `schema` and the
/// epochs go into the header as given.
fn write_slot<F: Flash, I: Iterator<Item = (u16, Value)> + Clone>(
    flash: &mut F,
    slot: u8,
    generation: u32,
    schema: u32,
    boot_epoch: u32,
    station_epoch: u32,
    records: I,
) -> Result<(), StoreError> {
    let base = slot_offset(slot);
    flash.erase(base)?;
    let mut digest: Digest<'_, u32> = CRC.digest();
    let count = records.clone().take(MAX_RECORDS).count();
    let h = Header {
        count: count as u16,
        generation,
        schema,
        boot_epoch,
        station_epoch,
    };
    let hb = header_bytes(&h);
    digest.update(&hb[0..24]);
    let mut buf = [0u8; CHUNK];
    let mut fill = 0usize;
    let mut off = base + HEADER_LEN as u32;
    for (id, v) in records.take(MAX_RECORDS) {
        let r = record_bytes(id, v);
        buf[fill..fill + RECORD_LEN].copy_from_slice(&r);
        fill += RECORD_LEN;
        if fill == CHUNK {
            digest.update(&buf);
            flash.write(off, &buf)?;
            off += CHUNK as u32;
            fill = 0;
        }
    }
    if fill > 0 {
        let chunk = &buf[..fill];
        digest.update(chunk);
        flash.write(off, chunk)?;
    }
    let mut head = [0u8; 28];
    head[..24].copy_from_slice(&hb[..24]);
    head[24..28].copy_from_slice(&digest.finalize().to_le_bytes());
    flash.write(base, &head)?;
    flash.write(base + 28, &COMMIT.to_le_bytes())?;
    Ok(())
}

impl Store {
    /// Boots the store: loads the newest valid set (migrating it if another schema wrote
    /// it), bumps the boot epoch and persists it. Never fails: problems are in the report.
    ///
    /// It also reads the provisioned identity (sectors 2–3) into the report.
    pub fn boot<F: Flash>(flash: &mut F) -> (Store, BootReport) {
        let mut store = Store {
            stored: Params::defaults(),
            stored_hash: 0,
            current: None,
            generation: 0,
            boot_epoch: 0,
            saved_station_epoch: 0,
            station_epoch: 0,
            identity: None,
        };
        let mut report = BootReport {
            epoch: 0,
            epoch_saved: Ok(()),
            params: Params::defaults(),
            source: BootSource::Empty,
            migrated: false,
            fallbacks: heapless::Vec::new(),
            dropped: 0,
            defaulted: 0,
            invalid_slots: 0,
            station_epoch: 0,
            identity: None,
            identity_source: BootSource::Empty,
            identity_invalid_slots: 0,
            identity_ok: Err(StoreError::TooSmall),
        };
        if flash.capacity() < PARAMS_SIZE {
            store.stored_hash = store.stored.hash();
            report.epoch_saved = Err(StoreError::TooSmall);
            return (store, report);
        }
        if flash.capacity() >= STORE_SIZE {
            let found = identity::scan(flash);
            report.identity_invalid_slots = found.invalid;
            report.identity_ok = match found.error {
                Some(e) => Err(StoreError::Flash(e)),
                None => Ok(()),
            };
            if let Some((index, generation, p)) = found.newest {
                report.identity_source = BootSource::Slot { index, generation };
                store.identity = Some(p.clone());
                report.identity = Some(p);
            }
        }

        // Candidate slots, newest first.
        let mut headers: [Option<Header>; 2] = [None, None];
        for slot in 0..2u8 {
            match read_valid_header(flash, slot) {
                Ok(Some(h)) => headers[usize::from(slot)] = Some(h),
                Ok(None) => {
                    if !matches!(slot_blank(flash, slot), Ok(true)) {
                        report.invalid_slots += 1;
                    }
                }
                Err(_) => report.invalid_slots += 1,
            }
        }
        let order: [u8; 2] = match (headers[0], headers[1]) {
            (Some(a), Some(b)) if newer(b.generation, a.generation) => [1, 0],
            (None, Some(_)) => [1, 0],
            _ => [0, 1],
        };
        let mut prev_epoch = 0u32;
        for slot in order {
            let Some(h) = headers[usize::from(slot)] else {
                continue;
            };
            let Ok(loaded) = load_records(flash, slot, &h) else {
                report.invalid_slots += 1;
                continue;
            };
            store.current = Some(slot);
            store.generation = h.generation;
            store.stored = loaded.params;
            store.saved_station_epoch = h.station_epoch;
            prev_epoch = h.boot_epoch;
            report.source = BootSource::Slot {
                index: slot,
                generation: h.generation,
            };
            report.migrated = h.schema != SCHEMA_HASH;
            report.fallbacks = loaded.fallbacks;
            report.dropped = loaded.dropped;
            report.defaulted = loaded.defaulted;
            break;
        }
        store.station_epoch = store.saved_station_epoch;
        store.stored_hash = store.stored.hash();
        report.params = store.stored.clone();
        report.station_epoch = store.saved_station_epoch;

        match prev_epoch.checked_add(1) {
            Some(e) if e != u32::MAX => {
                store.boot_epoch = e;
                report.epoch = e;
                let stored = store.stored.clone();
                report.epoch_saved = store.commit(flash, &stored);
            }
            _ => {
                store.boot_epoch = u32::MAX;
                report.epoch = u32::MAX;
                report.epoch_saved = Err(StoreError::EpochExhausted);
            }
        }
        (store, report)
    }

    /// Writes `params` (with the boot epoch and the pending station floor) to the slot not
    /// holding the newest set, and reads it back. On success it is the stored bank; on
    /// failure the previous stored set stays the one the next boot reads.
    ///
    /// Erases a sector: call it only in a safe state (the CPU stalls for tens of ms).
    pub fn commit<F: Flash>(&mut self, flash: &mut F, params: &Params) -> Result<(), StoreError> {
        if flash.capacity() < PARAMS_SIZE {
            return Err(StoreError::TooSmall);
        }
        let target = match self.current {
            Some(s) => 1 - s,
            None => 0,
        };
        let generation = self.generation.wrapping_add(1);
        let station = self.station_epoch;
        write_slot(
            flash,
            target,
            generation,
            SCHEMA_HASH,
            self.boot_epoch,
            station,
            params.iter().map(|(d, v)| (d.id, v)),
        )?;
        // Read back: the slot must be valid and hold exactly `params`.
        let h = read_valid_header(flash, target)?.ok_or(StoreError::Verify)?;
        let loaded = load_records(flash, target, &h)?;
        if h.generation != generation || h.schema != SCHEMA_HASH || loaded.params != *params {
            return Err(StoreError::Verify);
        }
        self.current = Some(target);
        self.generation = generation;
        self.stored = params.clone();
        self.stored_hash = self.stored.hash();
        self.saved_station_epoch = station;
        Ok(())
    }

    /// Writes the identity `p` to the identity slot not holding the newest valid record and
    /// reads it back (see the module docs). On success it is the stored identity; on failure
    /// the previous one stays what the next boot reads (unless the cut fell after the
    /// commit word, in which case the next boot reads `p`). The record is validated by the
    /// caller (radio id 1–254, name 1–15 bytes): a record the boot would reject is refused
    /// here with [`StoreError::Verify`].
    ///
    /// Erases a sector: call it only in a safe state.
    pub fn provision<F: Flash>(&mut self, flash: &mut F, p: &Provision) -> Result<(), StoreError> {
        if flash.capacity() < STORE_SIZE {
            return Err(StoreError::TooSmall);
        }
        if identity::decode(&identity::encode(p, 0)).is_none() {
            return Err(StoreError::Verify);
        }
        identity::write(flash, p)?;
        self.identity = Some(p.clone());
        Ok(())
    }

    /// The stored identity (what the next boot will read). It contains the swarm key:
    /// never log or send it.
    pub fn identity(&self) -> Option<&Provision> {
        self.identity.as_ref()
    }

    /// Persists the pending station epoch floor (a commit of the unchanged stored set).
    pub fn save_epochs<F: Flash>(&mut self, flash: &mut F) -> Result<(), StoreError> {
        let stored = self.stored.clone();
        self.commit(flash, &stored)
    }

    /// Raises the station epoch floor in RAM (never lowers it); persisted by the next
    /// [`Store::commit`] or [`Store::save_epochs`].
    pub fn note_station_epoch(&mut self, epoch: u32) {
        if epoch > self.station_epoch {
            self.station_epoch = epoch;
        }
    }

    /// True if a station epoch floor is waiting to be persisted.
    pub fn station_epoch_dirty(&self) -> bool {
        self.station_epoch != self.saved_station_epoch
    }

    /// The stored bank (what the next boot will read).
    pub fn stored(&self) -> &Params {
        &self.stored
    }

    /// Values hash of the stored bank (for the heartbeat).
    pub fn stored_hash(&self) -> u32 {
        self.stored_hash
    }

    /// This boot's epoch.
    pub fn boot_epoch(&self) -> u32 {
        self.boot_epoch
    }

    /// The station epoch floor: the persisted one, raised by [`Store::note_station_epoch`].
    pub fn station_epoch(&self) -> u32 {
        self.station_epoch
    }

    /// Generation of the newest stored set (0 if none yet).
    pub fn generation(&self) -> u32 {
        self.generation
    }
}
