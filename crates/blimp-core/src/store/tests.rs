extern crate std;
use std::vec::Vec;

use super::*;
use mochi_params::ids;

fn set_a() -> Params {
    let mut p = Params::defaults();
    p.set_f32(ids::KPZ, 1.5).unwrap();
    p.set_i32(ids::LEASE_MS, 700).unwrap();
    p.set_bool(ids::YAW_EN, false).unwrap();
    p
}

fn set_b() -> Params {
    let mut p = Params::defaults();
    p.set_f32(ids::KPZ, 2.5).unwrap();
    p.set_f32(ids::KDPITCH, 0.7).unwrap();
    p.set_i32(ids::MIXER, 0).unwrap();
    p.set_i32(ids::TELEM_HZ, 20).unwrap();
    p
}

/// Flash after first boot and a commit of set A; returns it with the store.
fn flash_with_a() -> (RamFlash, Store) {
    let mut f = RamFlash::strict();
    let (mut s, r) = Store::boot(&mut f);
    assert_eq!(r.epoch_saved, Ok(()));
    s.commit(&mut f, &set_a()).unwrap();
    (f, s)
}

#[test]
fn blank_flash_boots_defaults_at_epoch_1_then_counts_up() {
    let mut f = RamFlash::strict();
    let (s, r) = Store::boot(&mut f);
    assert_eq!(r.source, BootSource::Empty);
    assert_eq!(r.epoch, 1);
    assert_eq!(r.epoch_saved, Ok(()));
    assert_eq!(r.params, Params::defaults());
    assert_eq!(r.invalid_slots, 0);
    assert!(!r.migrated);
    assert_eq!(s.boot_epoch(), 1);
    assert_eq!(s.stored_hash(), Params::defaults().hash());
    for expect in 2..12u32 {
        let (s, r) = Store::boot(&mut f);
        assert_eq!(r.epoch, expect);
        assert_eq!(s.boot_epoch(), expect);
        assert!(matches!(r.source, BootSource::Slot { .. }));
        assert_eq!(r.params, Params::defaults());
        assert!(!r.migrated && r.fallbacks.is_empty() && r.dropped == 0 && r.defaulted == 0);
    }
    // every boot wrote one slot: 11 erases, alternating
    assert_eq!(f.total_erases(), 11);
}

#[test]
fn commit_survives_reboot_and_alternates_slots() {
    let (mut f, mut s) = flash_with_a();
    assert_eq!(s.stored(), &set_a());
    assert_eq!(s.stored_hash(), set_a().hash());
    let g = s.generation();
    s.commit(&mut f, &set_b()).unwrap();
    assert_eq!(s.generation(), g + 1);
    let (s2, r) = Store::boot(&mut f);
    assert_eq!(r.params, set_b());
    assert_eq!(s2.stored(), &set_b());
    assert_eq!(s2.stored_hash(), set_b().hash());
    assert_eq!(
        r.source,
        BootSource::Slot {
            index: 0,
            generation: g + 1
        }
    );
    assert_eq!(r.epoch, 2);
}

#[test]
fn station_epoch_floor_is_persisted_and_never_lowered() {
    let (mut f, mut s) = flash_with_a();
    assert_eq!(s.station_epoch(), 0);
    s.note_station_epoch(41);
    s.note_station_epoch(7);
    assert!(s.station_epoch_dirty());
    assert_eq!(s.station_epoch(), 41);
    s.save_epochs(&mut f).unwrap();
    assert!(!s.station_epoch_dirty());
    let (s2, r) = Store::boot(&mut f);
    assert_eq!(r.station_epoch, 41);
    assert_eq!(s2.station_epoch(), 41);
    assert_eq!(r.params, set_a(), "saving epochs keeps the stored set");
    // a commit persists a pending floor too
    let mut s3 = s2;
    s3.note_station_epoch(50);
    s3.commit(&mut f, &set_b()).unwrap();
    assert_eq!(Store::boot(&mut f).1.station_epoch, 50);
}

/// Bytes programmed and erases done by `op` on a copy of `f`.
fn measure(f: &RamFlash, op: impl FnOnce(&mut RamFlash)) -> (usize, usize) {
    let mut c = f.clone();
    c.power_on();
    op(&mut c);
    (c.bytes_written(), c.erases())
}

#[test]
fn power_cut_at_every_byte_of_a_commit_leaves_old_or_new() {
    let (base, store) = flash_with_a();
    let (total, erases) = measure(&base, |c| {
        store.clone().commit(c, &set_b()).unwrap();
    });
    assert_eq!(erases, 1);
    assert_eq!(total, HEADER_LEN + COUNT * RECORD_LEN);
    let mut last_epoch = 1;
    let mut saw_old = 0;
    for k in 0..=total {
        let mut f = base.clone();
        f.seed(k as u64 * 7919 + 1);
        f.arm(Cut::AfterBytes(k));
        let mut s = store.clone();
        let res = s.commit(&mut f, &set_b());
        if k < total {
            assert_eq!(res, Err(StoreError::Flash(FlashError::PowerCut)), "k={k}");
        } else {
            assert_eq!(res, Ok(()));
        }
        f.power_on();
        let (_, r) = Store::boot(&mut f);
        assert!(r.params == set_a() || r.params == set_b(), "mix at k={k}");
        if k < total - 4 {
            // the commit word was not started: the old set
            assert_eq!(r.params, set_a(), "k={k}");
            saw_old += 1;
        }
        if k == total {
            assert_eq!(r.params, set_b());
        }
        assert_eq!(r.epoch_saved, Ok(()));
        assert!(r.epoch > 1, "epoch must move past the one in use");
        last_epoch = last_epoch.max(r.epoch);
        // and the set read is complete and consistent for the following boot as well
        let (_, r2) = Store::boot(&mut f);
        assert_eq!(r2.params, r.params);
        assert_eq!(r2.epoch, r.epoch + 1);
    }
    assert_eq!(saw_old, total - 4);
    assert_eq!(last_epoch, 2);
}

#[test]
fn power_cut_in_the_middle_of_an_erase_leaves_the_old_set() {
    let (base, store) = flash_with_a();
    for seed in 0..300u64 {
        let mut f = base.clone();
        f.seed(seed * 0x1234_5677 + 3);
        f.arm(Cut::InErase(0));
        let mut s = store.clone();
        assert_eq!(
            s.commit(&mut f, &set_b()),
            Err(StoreError::Flash(FlashError::PowerCut))
        );
        f.power_on();
        let (_, r) = Store::boot(&mut f);
        assert_eq!(r.params, set_a(), "seed {seed}");
        assert_eq!(r.epoch_saved, Ok(()));
        assert!(r.invalid_slots <= 1);
    }
}

#[test]
fn power_cut_during_the_boot_epoch_write_never_reuses_a_saved_epoch() {
    let (base, _) = flash_with_a();
    // epoch 1 is saved in `base`; every saved epoch after it must be larger
    let (total, _) = measure(&base, |c| {
        let _ = Store::boot(c);
    });
    for k in (0..=total).chain([usize::MAX]) {
        let mut f = base.clone();
        f.seed((k as u64).wrapping_add(99));
        if k == usize::MAX {
            f.arm(Cut::InErase(0));
        } else {
            f.arm(Cut::AfterBytes(k));
        }
        let (_, r1) = Store::boot(&mut f);
        assert_eq!(r1.params, set_a());
        assert_eq!(r1.epoch_saved.is_ok(), k == total, "k={k}");
        f.power_on();
        let (_, r2) = Store::boot(&mut f);
        assert_eq!(r2.params, set_a(), "k={k}");
        assert_eq!(r2.epoch_saved, Ok(()));
        assert!(r2.epoch > 1);
        if r1.epoch_saved.is_ok() {
            assert!(r2.epoch > r1.epoch, "k={k}");
        }
    }
}

#[test]
fn repeated_cuts_then_success() {
    // A commit cut several times in a row, each followed by a boot, then a good commit.
    let (mut f, _) = flash_with_a();
    for (i, k) in [5usize, 300, 900, 17].into_iter().enumerate() {
        f.seed(i as u64 + 1);
        let (mut s, r) = Store::boot(&mut f);
        assert_eq!(r.params, set_a());
        f.arm(Cut::AfterBytes(k));
        assert!(s.commit(&mut f, &set_b()).is_err());
        f.power_on();
    }
    let (mut s, r) = Store::boot(&mut f);
    assert_eq!(r.params, set_a());
    s.commit(&mut f, &set_b()).unwrap();
    assert_eq!(Store::boot(&mut f).1.params, set_b());
}

#[test]
fn store_never_writes_a_one_over_a_zero() {
    // strict flash refuses such writes: many commits and boots all succeed
    let mut f = RamFlash::strict();
    let (mut s, _) = Store::boot(&mut f);
    for i in 0..20 {
        let p = if i % 2 == 0 { set_a() } else { set_b() };
        s.commit(&mut f, &p).unwrap();
        let (s2, r) = Store::boot(&mut f);
        assert_eq!(r.epoch_saved, Ok(()));
        assert_eq!(r.params, p);
        s = s2;
    }
}

#[test]
fn a_flipped_byte_in_the_newest_slot_falls_back_to_the_previous_set() {
    let (base, mut store) = flash_with_a();
    let mut f0 = base.clone();
    store.commit(&mut f0, &set_b()).unwrap(); // slot 0 now newest (B), slot 1 holds A
    let BootSource::Slot { index, .. } = Store::boot(&mut f0.clone()).1.source else {
        panic!()
    };
    let start = usize::from(index) * SECTOR_SIZE;
    let used = HEADER_LEN + COUNT * RECORD_LEN;
    for off in 0..used {
        let mut f = f0.clone();
        f.data_mut()[start + off] ^= 0x10;
        let (_, r) = Store::boot(&mut f);
        assert_eq!(r.params, set_a(), "flip at {off}");
        assert_eq!(r.invalid_slots, 1);
    }
    // bytes past the records are not part of the set
    let mut f = f0.clone();
    f.data_mut()[start + used] = 0;
    assert_eq!(Store::boot(&mut f).1.params, set_b());
}

#[test]
fn garbage_flash_boots_defaults_without_panic() {
    for seed in 0..50u64 {
        let mut f = RamFlash::new();
        let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        for b in f.data_mut().iter_mut() {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            *b = x as u8;
        }
        // also plant a plausible header with a huge count in slot 1
        f.data_mut()[SECTOR_SIZE..SECTOR_SIZE + 4].copy_from_slice(&MAGIC);
        f.data_mut()[SECTOR_SIZE + 4] = VERSION;
        f.data_mut()[SECTOR_SIZE + 5] = HEADER_LEN as u8;
        f.data_mut()[SECTOR_SIZE + 6..SECTOR_SIZE + 8].copy_from_slice(&u16::MAX.to_le_bytes());
        f.data_mut()[SECTOR_SIZE + 28..SECTOR_SIZE + 32].copy_from_slice(&COMMIT.to_le_bytes());
        let (_, r) = Store::boot(&mut f);
        assert_eq!(r.source, BootSource::Empty);
        assert_eq!(r.params, Params::defaults());
        assert_eq!(r.invalid_slots, 2);
        assert_eq!(r.epoch, 1);
        assert_eq!(r.epoch_saved, Ok(()));
        assert_eq!(r.identity, None, "garbage is never an identity");
    }
}

#[test]
fn another_schema_is_migrated_by_id() {
    let mut f = RamFlash::strict();
    let foreign: Vec<(u16, Value)> = std::vec![
        (ids::KDZ.id(), Value::F32(2.0)),      // kept
        (ids::KPZ.id(), Value::F32(50.0)),     // out of range -> default
        (ids::LEASE_MS.id(), Value::F32(1.0)), // wrong type -> default
        (9999, Value::I32(1)),                 // no longer in the table -> dropped
        (ids::Z_EN.id(), Value::I32(0)),       // wrong type -> default
        (ids::HB_HZ.id(), Value::I32(5)),      // kept
    ];
    write_slot(&mut f, 0, 7, 0xDEAD_BEEF, 33, 12, foreign.iter().copied()).unwrap();
    let (s, r) = Store::boot(&mut f);
    assert!(r.migrated);
    assert_eq!(
        r.source,
        BootSource::Slot {
            index: 0,
            generation: 7
        }
    );
    assert_eq!(r.epoch, 34);
    assert_eq!(r.station_epoch, 12);
    assert_eq!(r.dropped, 1);
    assert_eq!(r.defaulted as usize, COUNT - 5);
    assert_eq!(
        r.fallbacks.as_slice(),
        &[
            Fallback {
                id: ids::KPZ.id(),
                reason: FallbackReason::OutOfRange
            },
            Fallback {
                id: ids::LEASE_MS.id(),
                reason: FallbackReason::WrongType
            },
            Fallback {
                id: ids::Z_EN.id(),
                reason: FallbackReason::WrongType
            },
        ]
    );
    let d = Params::defaults();
    assert_eq!(r.params.f32(ids::KDZ), 2.0);
    assert_eq!(r.params.i32(ids::HB_HZ), 5);
    assert_eq!(r.params.f32(ids::KPZ), d.f32(ids::KPZ));
    assert_eq!(r.params.i32(ids::LEASE_MS), d.i32(ids::LEASE_MS));
    assert_eq!(r.params.bool(ids::Z_EN), d.bool(ids::Z_EN));
    assert_eq!(s.stored(), &r.params);
    // the boot rewrote it under this schema: the next boot is clean and keeps the values
    let (_, r2) = Store::boot(&mut f);
    assert!(!r2.migrated && r2.fallbacks.is_empty() && r2.dropped == 0 && r2.defaulted == 0);
    assert_eq!(r2.params, r.params);
    assert_eq!(r2.epoch, 35);
}

#[test]
fn same_schema_with_invalid_values_still_falls_back() {
    // defence in depth: a CRC-valid set with a bad value under the current schema
    let mut f = RamFlash::strict();
    let recs = Params::defaults()
        .iter()
        .map(|(d, v)| {
            if d.id == ids::LX.id() {
                (d.id, Value::F32(f32::NAN))
            } else {
                (d.id, v)
            }
        })
        .collect::<Vec<_>>();
    write_slot(&mut f, 1, 3, SCHEMA_HASH, 1, 0, recs.into_iter()).unwrap();
    let (_, r) = Store::boot(&mut f);
    assert!(!r.migrated);
    assert_eq!(
        r.fallbacks.as_slice(),
        &[Fallback {
            id: ids::LX.id(),
            reason: FallbackReason::OutOfRange
        }]
    );
    assert_eq!(r.params, Params::defaults());
}

#[test]
fn generation_order_wraps() {
    let mut f = RamFlash::strict();
    let a = set_a();
    let b = set_b();
    write_slot(
        &mut f,
        0,
        u32::MAX,
        SCHEMA_HASH,
        5,
        0,
        a.iter().map(|(d, v)| (d.id, v)),
    )
    .unwrap();
    write_slot(
        &mut f,
        1,
        0,
        SCHEMA_HASH,
        6,
        0,
        b.iter().map(|(d, v)| (d.id, v)),
    )
    .unwrap();
    let (mut s, r) = Store::boot(&mut f);
    assert_eq!(r.params, b, "generation 0 follows u32::MAX");
    assert_eq!(r.epoch, 7);
    // the boot wrote generation 1 into slot 0; a commit goes to slot 1 as generation 2
    s.commit(&mut f, &a).unwrap();
    assert_eq!(s.generation(), 2);
    assert_eq!(Store::boot(&mut f).1.params, a);
}

#[test]
fn exhausted_epoch_is_reported_not_wrapped() {
    let mut f = RamFlash::strict();
    let d = Params::defaults();
    write_slot(
        &mut f,
        0,
        1,
        SCHEMA_HASH,
        u32::MAX - 1,
        0,
        d.iter().map(|(x, v)| (x.id, v)),
    )
    .unwrap();
    let (_, r) = Store::boot(&mut f);
    assert_eq!(r.epoch_saved, Err(StoreError::EpochExhausted));
    assert_eq!(r.params, d);
}

struct Tiny;
impl Flash for Tiny {
    fn capacity(&self) -> usize {
        SECTOR_SIZE
    }
    fn read(&mut self, _: u32, buf: &mut [u8]) -> Result<(), FlashError> {
        buf.fill(0xFF);
        Ok(())
    }
    fn write(&mut self, _: u32, _: &[u8]) -> Result<(), FlashError> {
        Ok(())
    }
    fn erase(&mut self, _: u32) -> Result<(), FlashError> {
        Ok(())
    }
}

#[test]
fn too_small_flash_is_reported() {
    let (mut s, r) = Store::boot(&mut Tiny);
    assert_eq!(r.epoch_saved, Err(StoreError::TooSmall));
    assert_eq!(r.params, Params::defaults());
    assert_eq!(s.commit(&mut Tiny, &set_a()), Err(StoreError::TooSmall));
}

#[test]
fn ram_flash_behaves_like_nor() {
    let mut f = RamFlash::new();
    f.write(0, &[0x0F, 0xF0, 0xFF, 0x00]).unwrap();
    f.write(0, &[0xFF, 0xFF, 0x3C, 0xFF]).unwrap(); // 1s over 0s: no effect
    let mut b = [0u8; 4];
    f.read(0, &mut b).unwrap();
    assert_eq!(b, [0x0F, 0xF0, 0x3C, 0x00]);
    assert_eq!(f.write(1, &[0; 4]), Err(FlashError::Unaligned));
    assert_eq!(f.write(0, &[0; 3]), Err(FlashError::Unaligned));
    assert_eq!(f.erase(100), Err(FlashError::Unaligned));
    assert_eq!(
        f.write(STORE_SIZE as u32 - 4, &[0; 8]),
        Err(FlashError::OutOfBounds)
    );
    assert_eq!(f.read(u32::MAX, &mut b), Err(FlashError::OutOfBounds));
    f.erase(0).unwrap();
    f.read(0, &mut b).unwrap();
    assert_eq!(b, [0xFF; 4]);
    let mut s = RamFlash::strict();
    s.write(0, &[0x00; 4]).unwrap();
    assert_eq!(s.write(0, &[0x01, 0, 0, 0]), Err(FlashError::NotErased));
    // a cut after 5 bytes: 5 bytes written, the 6th torn, the rest untouched, then dead
    let mut c = RamFlash::new();
    c.arm(Cut::AfterBytes(5));
    assert_eq!(c.write(0, &[0u8; 12]), Err(FlashError::PowerCut));
    assert!(c.is_dead());
    assert_eq!(c.read(0, &mut b), Err(FlashError::PowerCut));
    c.power_on();
    let mut all = [0u8; 12];
    c.read(0, &mut all).unwrap();
    assert_eq!(&all[..5], &[0; 5]);
    assert_eq!(&all[6..], &[0xFF; 6]);
}

#[derive(Debug, Clone, Copy)]
enum Op {
    /// Commit set `0..3`, optionally cut after that many bytes (or in the erase if `None`).
    Commit(u8, Option<Option<u16>>),
    /// Reboot, optionally cut during the boot's epoch write.
    Boot(Option<Option<u16>>),
    /// The station was heard with this epoch.
    Station(u8),
}

fn sets() -> [Params; 3] {
    [Params::defaults(), set_a(), set_b()]
}

fn arb_cut() -> impl proptest::strategy::Strategy<Value = Option<Option<u16>>> {
    use proptest::prelude::*;
    prop_oneof![
        3 => Just(None),
        1 => Just(Some(None)),
        3 => (0u16..1200).prop_map(|k| Some(Some(k))),
    ]
}

fn arb_op() -> impl proptest::strategy::Strategy<Value = Op> {
    use proptest::prelude::*;
    prop_oneof![
        (0u8..3, arb_cut()).prop_map(|(s, c)| Op::Commit(s, c)),
        arb_cut().prop_map(Op::Boot),
        any::<u8>().prop_map(Op::Station),
    ]
}

fn arm(f: &mut RamFlash, cut: Option<Option<u16>>) {
    match cut {
        None => {}
        Some(None) => f.arm(Cut::InErase(0)),
        Some(Some(k)) => f.arm(Cut::AfterBytes(usize::from(k))),
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]
    /// Any sequence of commits, boots and power cuts: every boot reads the last set whose
    /// commit succeeded or the one whose commit was cut, saved epochs strictly increase,
    /// and the station floor never goes back.
    #[test]
    fn random_histories_never_mix_or_reuse_epochs(
        seed in proptest::prelude::any::<u64>(),
        ops in proptest::collection::vec(arb_op(), 1..14),
    ) {
        let sets = sets();
        let mut f = RamFlash::strict();
        f.seed(seed);
        let (mut store, r) = Store::boot(&mut f);
        proptest::prop_assert_eq!(r.epoch_saved, Ok(()));
        let mut confirmed = Params::defaults();
        let mut max_saved_epoch = r.epoch;
        let mut floor = 0u32;
        for op in ops {
            let mut inflight = None;
            let mut booted = None;
            match op {
                Op::Station(e) => {
                    store.note_station_epoch(u32::from(e));
                    continue;
                }
                Op::Commit(i, cut) => {
                    let p = &sets[usize::from(i)];
                    arm(&mut f, cut);
                    match store.commit(&mut f, p) {
                        Ok(()) => {
                            confirmed = p.clone();
                            floor = floor.max(store.station_epoch());
                        }
                        Err(_) => inflight = Some(p.clone()),
                    }
                    if !f.is_dead() {
                        f.power_on();
                        continue;
                    }
                }
                Op::Boot(cut) => {
                    f.power_on();
                    arm(&mut f, cut);
                    let (s, r) = Store::boot(&mut f);
                    proptest::prop_assert_eq!(&r.params, &confirmed);
                    proptest::prop_assert!(r.station_epoch >= floor);
                    if r.epoch_saved.is_ok() {
                        proptest::prop_assert!(r.epoch > max_saved_epoch);
                        max_saved_epoch = r.epoch;
                        booted = Some(s);
                    }
                    if !f.is_dead() {
                        if let Some(s) = booted {
                            store = s;
                        }
                        continue;
                    }
                }
            }
            // power was cut: reboot
            f.power_on();
            let (s, r) = Store::boot(&mut f);
            let ok = r.params == confirmed || inflight.as_ref() == Some(&r.params);
            proptest::prop_assert!(ok, "boot after a cut read a set that was never committed");
            proptest::prop_assert_eq!(r.epoch_saved, Ok(()));
            proptest::prop_assert!(r.epoch > max_saved_epoch);
            proptest::prop_assert!(r.station_epoch >= floor);
            max_saved_epoch = r.epoch;
            confirmed = r.params.clone();
            store = s;
        }
    }
}

// ---- provisioned identity (sectors 2 and 3) ----

fn ident(key: u8, id: u8, name: &str) -> Provision {
    Provision {
        swarm_key: [key; 32],
        swarm: 40 + u16::from(key),
        blimp_id: id,
        name: heapless::String::try_from(name).unwrap(),
    }
}

fn identity_region(f: &RamFlash) -> Vec<u8> {
    f.data()[identity::REGION as usize..STORE_SIZE].to_vec()
}

#[test]
fn blank_flash_has_no_identity() {
    let mut f = RamFlash::strict();
    let (s, r) = Store::boot(&mut f);
    assert_eq!(r.identity, None);
    assert_eq!(r.identity_source, BootSource::Empty);
    assert_eq!(r.identity_ok, Ok(()));
    assert_eq!(r.identity_invalid_slots, 0);
    assert_eq!(s.identity(), None);
}

#[test]
fn identity_survives_reboot_alternates_slots_and_is_independent_of_params() {
    let (mut f, mut s) = flash_with_a();
    let a = ident(1, 7, "b07");
    let b = ident(2, 9, "blimp-nine-long");
    s.provision(&mut f, &a).unwrap();
    assert_eq!(s.identity(), Some(&a));
    let (mut s, r) = Store::boot(&mut f);
    assert_eq!(r.identity.as_ref(), Some(&a));
    assert_eq!(
        r.identity_source,
        BootSource::Slot {
            index: 0,
            generation: 1
        }
    );
    assert_eq!(r.params, set_a(), "provisioning keeps the parameters");
    s.provision(&mut f, &b).unwrap();
    let (mut s, r) = Store::boot(&mut f);
    assert_eq!(r.identity.as_ref(), Some(&b));
    assert_eq!(
        r.identity_source,
        BootSource::Slot {
            index: 1,
            generation: 2
        }
    );
    // parameter commits and epoch writes never touch the identity sectors
    let before = identity_region(&f);
    s.commit(&mut f, &set_b()).unwrap();
    s.save_epochs(&mut f).unwrap();
    for _ in 0..5 {
        let (_, r) = Store::boot(&mut f);
        assert_eq!(r.identity.as_ref(), Some(&b));
        assert_eq!(r.params, set_b());
    }
    assert_eq!(identity_region(&f), before);
}

#[test]
fn identity_record_has_the_documented_layout() {
    // Bytes laid out by hand from the module docs (the format mochi-drivers wrote before).
    let mut rec = [0xFFu8; identity::RECORD_LEN];
    rec[0..4].copy_from_slice(b"MOID");
    rec[4] = 1;
    rec[5] = 3;
    rec[6..8].copy_from_slice(&0x1234u16.to_le_bytes());
    rec[8] = 42;
    rec[12..16].copy_from_slice(&5u32.to_le_bytes());
    rec[16..48].copy_from_slice(&[0xA5; 32]);
    rec[48..51].copy_from_slice(b"b42");
    let crc = Crc::<u32>::new(&CRC_32_ISCSI).checksum(&rec[..64]);
    rec[64..68].copy_from_slice(&crc.to_le_bytes());
    rec[68..72].copy_from_slice(&0x1DC0_FFEEu32.to_le_bytes());
    let mut f = RamFlash::new();
    let at = 3 * SECTOR_SIZE;
    f.data_mut()[at..at + rec.len()].copy_from_slice(&rec);
    let (_, r) = Store::boot(&mut f);
    let p = r.identity.unwrap();
    assert_eq!(p.swarm_key, [0xA5; 32]);
    assert_eq!((p.swarm, p.blimp_id, p.name.as_str()), (0x1234, 42, "b42"));
    assert_eq!(
        r.identity_source,
        BootSource::Slot {
            index: 1,
            generation: 5
        }
    );
    assert_eq!(identity::encode(&p, 5), rec);
}

#[test]
fn power_cut_at_every_byte_of_provisioning_leaves_old_or_new() {
    let old = ident(1, 7, "old");
    let new = ident(2, 8, "new-identity");
    // From an identity (old), and from a blimp never provisioned (None).
    for before in [Some(old.clone()), None] {
        let (mut base, mut store) = flash_with_a();
        if let Some(p) = &before {
            store.provision(&mut base, p).unwrap();
        }
        let (total, erases) = measure(&base, |c| {
            store.clone().provision(c, &new).unwrap();
        });
        assert_eq!(erases, 1);
        assert_eq!(total, identity::RECORD_LEN);
        let mut saw_new = 0;
        for k in 0..=total {
            let mut f = base.clone();
            f.seed(k as u64 * 104_729 + 3);
            f.arm(Cut::AfterBytes(k));
            let mut s = store.clone();
            let res = s.provision(&mut f, &new);
            if k < total {
                assert_eq!(res, Err(StoreError::Flash(FlashError::PowerCut)), "k={k}");
                assert_eq!(
                    s.identity(),
                    before.as_ref(),
                    "RAM keeps the old one, k={k}"
                );
            } else {
                assert_eq!(res, Ok(()));
            }
            f.power_on();
            let (_, r) = Store::boot(&mut f);
            let got = r.identity.clone();
            assert!(got == before || got.as_ref() == Some(&new), "mix at k={k}");
            if k < total - 1 {
                // at least the commit word's last byte is still 0xFF
                assert_eq!(got, before, "commit word incomplete, k={k}");
            }
            if got.as_ref() == Some(&new) {
                saw_new += 1;
            }
            assert_eq!(r.params, set_a(), "parameters untouched, k={k}");
            assert_eq!(r.epoch_saved, Ok(()));
            // provisioning again after the cut works and wins
            let (mut s2, _) = Store::boot(&mut f);
            s2.provision(&mut f, &new).unwrap();
            assert_eq!(Store::boot(&mut f).1.identity.as_ref(), Some(&new));
        }
        assert!(
            (1..=2).contains(&saw_new),
            "only a complete commit word yields the new identity ({saw_new})"
        );
        // cut in the middle of the erase
        let mut f = base.clone();
        f.arm(Cut::InErase(0));
        let mut s = store.clone();
        assert_eq!(
            s.provision(&mut f, &new),
            Err(StoreError::Flash(FlashError::PowerCut))
        );
        f.power_on();
        assert_eq!(Store::boot(&mut f).1.identity, before);
    }
}

#[test]
fn repeated_provisioning_cuts_never_lose_the_last_good_identity() {
    let mut f = RamFlash::strict();
    f.seed(99);
    let (mut s, _) = Store::boot(&mut f);
    let ids = [ident(1, 1, "one"), ident(2, 2, "two"), ident(3, 3, "three")];
    let mut good = None;
    for round in 0..60usize {
        let p = &ids[round % 3];
        if round % 4 == 3 {
            f.arm(Cut::InErase(0));
        } else if round % 2 == 1 {
            f.arm(Cut::AfterBytes((round * 13) % identity::RECORD_LEN));
        }
        let res = s.provision(&mut f, p);
        f.power_on();
        let (s2, r) = Store::boot(&mut f);
        if res.is_ok() {
            assert_eq!(r.identity.as_ref(), Some(p), "round {round}");
        } else {
            // a cut: the last good one, or (torn final byte that happened to land) the new
            assert!(
                r.identity == good || r.identity.as_ref() == Some(p),
                "round {round}"
            );
        }
        good = r.identity.clone();
        assert_eq!(s2.identity(), good.as_ref());
        s = s2;
    }
}

#[test]
fn a_corrupt_newest_identity_falls_back_to_the_previous_one() {
    let (mut f, mut s) = flash_with_a();
    let a = ident(1, 7, "a");
    let b = ident(2, 8, "b");
    s.provision(&mut f, &a).unwrap();
    s.provision(&mut f, &b).unwrap();
    // b is in identity slot 1 (sector 3): flip a key bit
    f.data_mut()[3 * SECTOR_SIZE + 20] ^= 0x10;
    let (_, r) = Store::boot(&mut f);
    assert_eq!(r.identity, Some(a));
    assert_eq!(r.identity_invalid_slots, 1);
}

#[test]
fn an_identity_the_boot_would_reject_is_not_written() {
    let (mut f, mut s) = flash_with_a();
    let before = identity_region(&f);
    for bad in [ident(1, 0, "zero"), ident(1, 255, "bcast"), ident(1, 3, "")] {
        assert_eq!(s.provision(&mut f, &bad), Err(StoreError::Verify));
    }
    assert_eq!(identity_region(&f), before);
    assert_eq!(s.identity(), None);
}

/// A flash of two sectors only (the parameter slots).
struct TwoSectors(RamFlash);

impl Flash for TwoSectors {
    fn capacity(&self) -> usize {
        PARAMS_SIZE
    }
    fn read(&mut self, offset: u32, buf: &mut [u8]) -> Result<(), FlashError> {
        if offset as usize + buf.len() > PARAMS_SIZE {
            return Err(FlashError::OutOfBounds);
        }
        self.0.read(offset, buf)
    }
    fn write(&mut self, offset: u32, data: &[u8]) -> Result<(), FlashError> {
        if offset as usize + data.len() > PARAMS_SIZE {
            return Err(FlashError::OutOfBounds);
        }
        self.0.write(offset, data)
    }
    fn erase(&mut self, offset: u32) -> Result<(), FlashError> {
        if offset as usize >= PARAMS_SIZE {
            return Err(FlashError::OutOfBounds);
        }
        self.0.erase(offset)
    }
}

#[test]
fn two_sector_flash_keeps_params_but_has_no_identity() {
    let mut f = TwoSectors(RamFlash::strict());
    let (mut s, r) = Store::boot(&mut f);
    assert_eq!(r.epoch_saved, Ok(()));
    assert_eq!(r.identity_ok, Err(StoreError::TooSmall));
    s.commit(&mut f, &set_a()).unwrap();
    assert_eq!(
        s.provision(&mut f, &ident(1, 7, "b07")),
        Err(StoreError::TooSmall)
    );
    let (_, r) = Store::boot(&mut f);
    assert_eq!(r.params, set_a());
    assert_eq!(r.epoch, 2);
    assert_eq!(r.identity, None);
}
