extern crate std;
use std::vec::Vec;

use super::*;

#[test]
fn typed_accessors_read_defaults() {
    let p = Params::defaults();
    assert_eq!(p.f32(ids::KPZ), 0.9);
    assert_eq!(p.f32(ids::KDPITCH), -0.3);
    assert_eq!(p.i32(ids::LEASE_MS), 500);
    assert_eq!(p.i32(ids::TARGET_COLOR), 0x80);
    assert_eq!(p.i32(ids::BTARGET_COLOR), 0x40);
    assert!(p.bool(ids::Z_EN));
    assert!(!p.bool(ids::ESC_CALIBRATE));
    assert_eq!(p.i32(ids::ESC_MIN_US), 1100);
    assert_eq!(p.i32(ids::ESC_MAX_US), 2000);
}

#[test]
fn keys_point_at_their_own_definition() {
    for d in TABLE.iter() {
        let i = index_of(d.id).unwrap();
        assert_eq!(TABLE[i].id, d.id);
    }
    assert_eq!(ids::KPZ.def().name, "kpz");
    assert_eq!(ids::BRANGE_FWD.def().name, "brange_fwd");
    assert_eq!(index_of(0), None);
    assert_eq!(index_of(u16::MAX), None);
    assert_eq!(def_by_name("lease_ms").unwrap().id, ids::LEASE_MS.id());
}

#[test]
fn set_checks_type_and_range_and_leaves_value_on_error() {
    let mut p = Params::defaults();
    let id = ids::KPZ.id();
    assert_eq!(p.set(id, Value::F32(2.5)), Ok(()));
    assert_eq!(p.f32(ids::KPZ), 2.5);
    assert_eq!(p.set(id, Value::I32(2)), Err(ParamResult::WrongType));
    assert_eq!(p.set(id, Value::F32(10.5)), Err(ParamResult::OutOfRange));
    assert_eq!(p.set(id, Value::F32(-0.1)), Err(ParamResult::OutOfRange));
    assert_eq!(
        p.set(id, Value::F32(f32::NAN)),
        Err(ParamResult::OutOfRange)
    );
    assert_eq!(
        p.set(id, Value::F32(f32::INFINITY)),
        Err(ParamResult::OutOfRange)
    );
    assert_eq!(p.f32(ids::KPZ), 2.5);
    assert_eq!(p.set(9999, Value::F32(1.0)), Err(ParamResult::UnknownId));
    assert_eq!(p.set(ids::Z_EN.id(), Value::Bool(false)), Ok(()));
    assert!(!p.bool(ids::Z_EN));
    assert_eq!(p.set_i32(ids::LEASE_MS, 49), Err(ParamResult::OutOfRange));
    assert_eq!(p.set_i32(ids::LEASE_MS, 50), Ok(()));
    assert_eq!(p.get(ids::LEASE_MS.id()), Some(Value::I32(50)));
    assert_eq!(p.get(1), None);
    p.reset_to_defaults();
    assert_eq!(p, Params::defaults());
}

#[test]
fn negative_zero_is_canonical() {
    let mut a = Params::defaults();
    let mut b = Params::defaults();
    a.set_f32(ids::KDPITCH, -0.0).unwrap();
    b.set_f32(ids::KDPITCH, 0.0).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.hash(), b.hash());
}

#[test]
fn bits_roundtrip_and_bool_bits_checked() {
    let mut p = Params::defaults();
    let i = ids::Z_EN.index();
    assert_eq!(p.set_bits_at(i, 2), Err(ParamResult::OutOfRange));
    assert_eq!(p.set_bits_at(i, 0), Ok(()));
    assert!(!p.bool(ids::Z_EN));
    let j = ids::KPZ.index();
    assert_eq!(p.set_bits_at(j, 1.5f32.to_bits()), Ok(()));
    assert_eq!(p.bits_at(j), Some(1.5f32.to_bits()));
    assert_eq!(p.set_bits_at(COUNT, 0), Err(ParamResult::UnknownId));
}

#[test]
fn values_hash_sees_every_change() {
    let base = Params::defaults().hash();
    for (i, d) in TABLE.iter().enumerate() {
        let mut p = Params::defaults();
        let v = match (d.default, d.min, d.max) {
            (Value::Bool(b), _, _) => Value::Bool(!b),
            (Value::I32(x), Value::I32(lo), _) if x != lo => Value::I32(lo),
            (Value::I32(_), _, Value::I32(hi)) => Value::I32(hi),
            (Value::F32(x), Value::F32(lo), _) if x != lo => Value::F32(lo),
            (Value::F32(_), _, Value::F32(hi)) => Value::F32(hi),
            _ => unreachable!(),
        };
        p.set(d.id, v).unwrap();
        assert_ne!(
            p.hash(),
            base,
            "changing {} (index {i}) must change the hash",
            d.name
        );
        let diffs: Vec<_> = Params::defaults().diff(&p).collect();
        assert_eq!(diffs.len(), 1);
        assert_eq!(diffs[0].def.id, d.id);
        assert_eq!(diffs[0].right, v);
    }
}

#[test]
fn schema_hash_covers_definition_but_not_docs() {
    let mut t = table::TABLE_CONST;
    assert_eq!(schema_hash_of(&t), SCHEMA_HASH);
    t[0].doc = "changed";
    t[0].unit = "x";
    assert_eq!(schema_hash_of(&t), SCHEMA_HASH);
    let mut t2 = table::TABLE_CONST;
    t2[3].max = Value::Bool(false);
    assert_ne!(schema_hash_of(&t2), SCHEMA_HASH);
    let mut t3 = table::TABLE_CONST;
    t3[5].name = "other";
    assert_ne!(schema_hash_of(&t3), SCHEMA_HASH);
    let mut t4 = table::TABLE_CONST;
    t4[7].id += 1000;
    assert_ne!(schema_hash_of(&t4), SCHEMA_HASH);
}

#[test]
fn fnv_matches_reference_vectors() {
    // Published FNV-1a 32-bit test vectors.
    assert_eq!(fnv(FNV_OFFSET, b""), 0x811C_9DC5);
    assert_eq!(fnv(FNV_OFFSET, b"a"), 0xE40C_292C);
    assert_eq!(fnv(FNV_OFFSET, b"foobar"), 0xBF9C_F968);
}

#[test]
#[should_panic(expected = "1-15 chars")]
fn table_check_rejects_long_names() {
    let mut t = table::TABLE_CONST;
    t[0].name = "range_for_forward";
    check_table(&t);
}

#[test]
#[should_panic(expected = "ascending")]
fn table_check_rejects_duplicate_ids() {
    let mut t = table::TABLE_CONST;
    t[1].id = t[0].id;
    check_table(&t);
}

#[test]
#[should_panic(expected = "unique")]
fn table_check_rejects_duplicate_names() {
    let mut t = table::TABLE_CONST;
    t[1].name = t[0].name;
    check_table(&t);
}

#[test]
#[should_panic(expected = "[min, max]")]
fn table_check_rejects_default_out_of_range() {
    let mut t = table::TABLE_CONST;
    let i = ids::KPZ.index();
    t[i].default = Value::F32(11.0);
    check_table(&t);
}

#[test]
fn the_original_keys_are_kept_as_legacy_names() {
    assert_eq!(ids::YAWRATE_INT.def().legacy, "yawRateIntRange");
    assert_eq!(ids::ESC_CALIBRATE.def().legacy, "calibrate");
    // The two keys the original could never store have no legacy key.
    assert_eq!(ids::RANGE_FWD.def().legacy, "");
    assert_eq!(ids::BRANGE_FWD.def().legacy, "");
    for d in TABLE.iter() {
        assert!(d.legacy.len() <= MAX_NAME_LEN);
    }
}

#[test]
fn radio_entries_describe_every_parameter() {
    for (i, d) in TABLE.iter().enumerate() {
        let e = entry(i).unwrap();
        assert_eq!((e.index as usize, e.count as usize, e.id), (i, COUNT, d.id));
        assert_eq!(e.name.as_str(), d.name);
        assert_eq!(e.unit.as_str(), d.unit);
        assert_eq!(
            (e.ty, e.default, e.min, e.max, e.flags),
            (d.kind, d.default, d.min, d.max, d.flags)
        );
    }
    assert!(entry(COUNT).is_none());
    assert_ne!(ids::MIXER.def().flags & param_flags::SAFE_ONLY, 0);
    assert_ne!(ids::ESC_CALIBRATE.def().flags & param_flags::REBOOT, 0);
    assert_eq!(ids::KPZ.def().flags, 0);
}

#[test]
fn hashes_follow_the_documented_byte_stream() {
    // An independent FNV-1a over the byte stream the crate docs specify.
    fn fnv1a(bytes: &[u8]) -> u32 {
        let mut h: u32 = 0x811C_9DC5;
        for b in bytes {
            h ^= u32::from(*b);
            h = h.wrapping_mul(0x0100_0193);
        }
        h
    }
    let mut schema = Vec::new();
    let mut values = Vec::new();
    for d in TABLE.iter() {
        let code = match d.kind {
            Kind::Bool => 0u8,
            Kind::I32 => 1,
            Kind::F32 => 2,
        };
        schema.extend_from_slice(&d.id.to_le_bytes());
        schema.push(d.name.len() as u8);
        schema.extend_from_slice(d.name.as_bytes());
        schema.push(code);
        for v in [d.default, d.min, d.max] {
            let bits: u32 = match v {
                Value::Bool(b) => u32::from(b),
                Value::I32(i) => i as u32,
                Value::F32(f) => f.to_bits(),
            };
            schema.extend_from_slice(&bits.to_le_bytes());
        }
        schema.push(d.flags);
        values.extend_from_slice(&d.id.to_le_bytes());
        values.push(code);
        values.extend_from_slice(&value_bits(d.default).to_le_bytes());
    }
    assert_eq!(schema_hash(), fnv1a(&schema));
    assert_eq!(values_hash(&Params::defaults()), fnv1a(&values));
}

#[test]
#[should_panic(expected = "retired")]
fn retired_ids_cannot_come_back() {
    check_retired(&table::TABLE_CONST, &[ids::LEASE_MS.id()]);
}
