//! # mochi-params — mochi's parameter table
//!
//! One declaration ([`table`]) lists every parameter of the blimp: id (stable forever), name
//! (at most 15 characters, checked at compile time), type, default, range, unit and doc.
//! From it come the firmware's typed accessors ([`Params`], [`ids`]), the hashes the heartbeat
//! carries ([`schema_hash`], [`values_hash`]), and with feature `std` the generated
//! `docs/parameters.md`, the default profile `config/params/default.toml`, and the
//! station's profile parser and validator.
//!
//! ```
//! use mochi_params::{ids, Params, ParamResult, Value};
//!
//! let mut p = Params::defaults();
//! let kpz: f32 = p.f32(ids::KPZ); // typed, no lookup: an array read
//! assert_eq!(kpz, 0.9);
//! // From the radio: by wire id, type and range checked.
//! assert_eq!(p.set(ids::KPZ.id(), Value::F32(1.2)), Ok(()));
//! assert_eq!(p.set(ids::KPZ.id(), Value::I32(1)), Err(ParamResult::WrongType));
//! assert_eq!(p.set(ids::KPZ.id(), Value::F32(99.0)), Err(ParamResult::OutOfRange));
//! assert_ne!(p.hash(), Params::defaults().hash());
//! ```
//!
//! `no_std`, no allocation. May depend on mochi-proto and heapless; with feature `std` also
//! on toml and thiserror (the [`profile`] module).
//!
//! ## Hashes
//! Both hashes are 32-bit FNV-1a (offset basis 0x811C9DC5, prime 0x01000193) over a canonical
//! little-endian byte stream:
//! - schema: for each parameter in id order: `id u16`, `name length u8`, `name bytes`,
//!   `kind u8` (0 bool, 1 i32, 2 f32), then `default`, `min`, `max` as 4 raw bytes each
//!   (bool 0/1 as u32, i32 two's complement, f32 IEEE bits), then `flags u8`. Units, legacy
//!   keys and docs are not included.
//! - values: for each parameter in id order: `id u16`, `kind u8`, `value` as 4 raw bytes.
//!
//! Two value sets under the same schema have the same values hash iff they are equal
//! (up to hash collisions); `-0.0` is stored as `0.0` so text profiles and radio sets agree.
#![cfg_attr(not(feature = "std"), no_std)]

// Angles in the table are written as their f32 values (pi/5 = 0.62831855, ...): plain data.
#[allow(clippy::approx_constant)]
pub mod table;
mod value;

#[cfg(feature = "std")]
pub mod profile;

use core::marker::PhantomData;

pub use table::{COUNT, TABLE, ids};
pub use value::{Bank, ParamEntry, ParamResult, Value, ValueType, param_flags};

/// Longest parameter name (the original's ESP32 NVS key limit, kept for the legacy link).
pub const MAX_NAME_LEN: usize = mochi_proto::radio::MAX_PARAM_NAME;

/// Longest unit (mochi-proto's `MAX_PARAM_UNIT`).
pub const MAX_UNIT_LEN: usize = mochi_proto::radio::MAX_PARAM_UNIT;

/// The type of a parameter (mochi-proto's [`ValueType`]).
pub type Kind = ValueType;

/// The type's name as written in docs and profiles: `bool`, `i32`, `f32`.
pub const fn kind_name(k: Kind) -> &'static str {
    match k {
        Kind::Bool => "bool",
        Kind::I32 => "i32",
        Kind::F32 => "f32",
    }
}

const fn kind_code(k: Kind) -> u8 {
    match k {
        Kind::Bool => 0,
        Kind::I32 => 1,
        Kind::F32 => 2,
    }
}

/// The kind of a value.
pub const fn kind_of(v: Value) -> Kind {
    match v {
        Value::Bool(_) => Kind::Bool,
        Value::I32(_) => Kind::I32,
        Value::F32(_) => Kind::F32,
    }
}

/// The 4 raw bytes of a value (bool as 0/1, i32 two's complement, f32 IEEE bits).
pub const fn value_bits(v: Value) -> u32 {
    match v {
        Value::Bool(b) => b as u32,
        Value::I32(i) => i as u32,
        Value::F32(f) => f.to_bits(),
    }
}

/// A value of the given kind from its raw bits (the inverse of [`value_bits`] for valid bits).
pub const fn value_from_bits(kind: Kind, bits: u32) -> Value {
    match kind {
        Kind::Bool => Value::Bool(bits != 0),
        Kind::I32 => Value::I32(bits as i32),
        Kind::F32 => Value::F32(f32::from_bits(bits)),
    }
}

/// The definition of one parameter (one line of [`table`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamDef {
    /// Wire id, stable forever.
    pub id: u16,
    /// Name, at most 15 characters of `a-z 0-9 _`.
    pub name: &'static str,
    /// Type.
    pub kind: Kind,
    /// Default value (of `kind`).
    pub default: Value,
    /// Smallest allowed value (of `kind`).
    pub min: Value,
    /// Largest allowed value (of `kind`).
    pub max: Value,
    /// Unit, `""` for dimensionless or normalised quantities.
    pub unit: &'static str,
    /// The original MochiSwarm NVS key, `""` if the original had none (or could not store it).
    pub legacy: &'static str,
    /// [`param_flags`] bits (`READ_ONLY`, `REBOOT`, `SAFE_ONLY`).
    pub flags: u8,
    /// One-sentence description.
    pub doc: &'static str,
}

impl ParamDef {
    /// Checks type and range of `v` for this parameter; returns the canonical value
    /// (`-0.0` becomes `0.0`).
    pub fn check(&self, v: Value) -> Result<Value, ParamResult> {
        match (self.kind, v, self.min, self.max) {
            (Kind::Bool, Value::Bool(_), _, _) => Ok(v),
            (Kind::I32, Value::I32(x), Value::I32(lo), Value::I32(hi)) => {
                if x >= lo && x <= hi {
                    Ok(v)
                } else {
                    Err(ParamResult::OutOfRange)
                }
            }
            (Kind::F32, Value::F32(x), Value::F32(lo), Value::F32(hi)) => {
                // NaN fails both comparisons.
                if x >= lo && x <= hi {
                    Ok(Value::F32(if x == 0.0 { 0.0 } else { x }))
                } else {
                    Err(ParamResult::OutOfRange)
                }
            }
            _ => Err(ParamResult::WrongType),
        }
    }

    /// The block (section) this parameter belongs to, from its id.
    pub const fn group(&self) -> &'static str {
        group_of(self.id)
    }
}

/// The section name of an id block (`1xx` controller, ...).
pub const fn group_of(id: u16) -> &'static str {
    match id / 100 {
        1 => "Controller",
        2 => "Mixer and actuators",
        3 => "Estimation",
        4 => "Goal set",
        5 => "Balloon set",
        6 => "Random walk and charge",
        7 => "Safety",
        8 => "Link and rates",
        9 => "Detection",
        _ => "Other",
    }
}

/// A typed key: the id of a parameter of type `T` plus its position in the table.
///
/// Only [`ids`] creates keys, so the type and position are right by construction.
#[derive(Debug)]
pub struct Key<T> {
    id: u16,
    index: u16,
    _t: PhantomData<fn() -> T>,
}

impl<T> Clone for Key<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Key<T> {}

impl<T> Key<T> {
    /// Compile-time only (used by [`ids`]): fails to compile if `id` is not in the table.
    pub(crate) const fn new(id: u16) -> Self {
        match index_of(id) {
            Some(i) => Key {
                id,
                index: i as u16,
                _t: PhantomData,
            },
            None => panic!("parameter id not in table"),
        }
    }

    /// The wire id.
    pub const fn id(self) -> u16 {
        self.id
    }

    /// Position in [`TABLE`].
    pub const fn index(self) -> usize {
        self.index as usize
    }

    /// The definition.
    pub const fn def(self) -> &'static ParamDef {
        &table::TABLE_CONST[self.index as usize]
    }
}

/// Position of `id` in [`TABLE`] (binary search; the table is sorted by id).
pub const fn index_of(id: u16) -> Option<usize> {
    let t = &table::TABLE_CONST;
    let mut lo = 0usize;
    let mut hi = t.len();
    while lo < hi {
        let mid = (lo + hi) / 2;
        let m = t[mid].id;
        if m == id {
            return Some(mid);
        } else if m < id {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    None
}

/// The definition of `id`.
pub fn def(id: u16) -> Option<&'static ParamDef> {
    index_of(id).and_then(|i| TABLE.get(i))
}

/// The radio description of the parameter at table position `index` (for `ParamTable`).
pub fn entry(index: usize) -> Option<ParamEntry> {
    let d = TABLE.get(index)?;
    Some(ParamEntry {
        index: index as u16,
        count: COUNT as u16,
        id: d.id,
        name: heapless::String::try_from(d.name).ok()?,
        ty: d.kind,
        default: d.default,
        min: d.min,
        max: d.max,
        unit: heapless::String::try_from(d.unit).ok()?,
        flags: d.flags,
    })
}

/// The definition of the parameter called `name`.
pub fn def_by_name(name: &str) -> Option<&'static ParamDef> {
    TABLE.iter().find(|d| d.name == name)
}

// ---- compile-time checks -----------------------------------------------------------------

const fn bytes_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

const fn value_le(a: Value, b: Value) -> bool {
    match (a, b) {
        (Value::Bool(x), Value::Bool(y)) => !x || y,
        (Value::I32(x), Value::I32(y)) => x <= y,
        (Value::F32(x), Value::F32(y)) => x <= y,
        _ => false,
    }
}

const fn finite(v: Value) -> bool {
    match v {
        Value::F32(f) => f.is_finite(),
        _ => true,
    }
}

const fn valid_name(n: &[u8], allow_empty: bool, allow_camel: bool) -> bool {
    if n.is_empty() {
        return allow_empty;
    }
    if n.len() > MAX_NAME_LEN {
        return false;
    }
    if !(n[0].is_ascii_lowercase() || (allow_camel && n[0].is_ascii_uppercase())) {
        return false;
    }
    let mut i = 0;
    while i < n.len() {
        let c = n[i];
        let ok = c.is_ascii_lowercase()
            || c.is_ascii_digit()
            || c == b'_'
            || (allow_camel && c.is_ascii_uppercase());
        if !ok {
            return false;
        }
        i += 1;
    }
    true
}

/// Checks the table's rules; evaluated at compile time (a violation fails the build).
pub const fn check_table(t: &[ParamDef]) {
    let mut i = 0;
    while i < t.len() {
        let d = &t[i];
        if !valid_name(d.name.as_bytes(), false, false) {
            panic!("parameter name must be 1-15 chars of a-z 0-9 _ starting with a letter");
        }
        if !valid_name(d.legacy.as_bytes(), true, true) {
            panic!("legacy key must be at most 15 chars");
        }
        if d.unit.len() > MAX_UNIT_LEN || !d.unit.is_ascii() {
            panic!("unit must be at most 7 ASCII chars");
        }
        if i > 0 && t[i - 1].id >= d.id {
            panic!("parameter ids must be strictly ascending");
        }
        if !(matches!(
            (d.kind, kind_of(d.default), kind_of(d.min), kind_of(d.max)),
            (Kind::Bool, Kind::Bool, Kind::Bool, Kind::Bool)
                | (Kind::I32, Kind::I32, Kind::I32, Kind::I32)
                | (Kind::F32, Kind::F32, Kind::F32, Kind::F32)
        )) {
            panic!("parameter default/min/max must have the parameter's type");
        }
        if !(finite(d.default) && finite(d.min) && finite(d.max)) {
            panic!("parameter default/min/max must be finite");
        }
        if !(value_le(d.min, d.default) && value_le(d.default, d.max)) {
            panic!("parameter default must lie in [min, max]");
        }
        let mut j = 0;
        while j < i {
            if bytes_eq(t[j].name.as_bytes(), d.name.as_bytes()) {
                panic!("parameter names must be unique");
            }
            j += 1;
        }
        i += 1;
    }
}

/// Fails (at compile time) if a table id is in the retired list.
pub const fn check_retired(t: &[ParamDef], retired: &[u16]) {
    let mut i = 0;
    while i < t.len() {
        let mut j = 0;
        while j < retired.len() {
            if t[i].id == retired[j] {
                panic!("parameter id is retired and must not be reused");
            }
            j += 1;
        }
        i += 1;
    }
}

const _: () = check_table(&table::TABLE_CONST);
const _: () = check_retired(&table::TABLE_CONST, table::RETIRED);

// ---- hashes -----------------------------------------------------------------------------

const FNV_OFFSET: u32 = 0x811C_9DC5;
const FNV_PRIME: u32 = 0x0100_0193;

const fn fnv(mut h: u32, bytes: &[u8]) -> u32 {
    let mut i = 0;
    while i < bytes.len() {
        h ^= bytes[i] as u32;
        h = h.wrapping_mul(FNV_PRIME);
        i += 1;
    }
    h
}

/// Schema hash of a table (see the crate docs for the byte stream).
pub const fn schema_hash_of(t: &[ParamDef]) -> u32 {
    let mut h = FNV_OFFSET;
    let mut i = 0;
    while i < t.len() {
        let d = &t[i];
        h = fnv(h, &d.id.to_le_bytes());
        h = fnv(h, &[d.name.len() as u8]);
        h = fnv(h, d.name.as_bytes());
        h = fnv(h, &[kind_code(d.kind)]);
        h = fnv(h, &value_bits(d.default).to_le_bytes());
        h = fnv(h, &value_bits(d.min).to_le_bytes());
        h = fnv(h, &value_bits(d.max).to_le_bytes());
        h = fnv(h, &[d.flags]);
        i += 1;
    }
    h
}

/// Schema hash of this crate's table, computed at compile time.
pub const SCHEMA_HASH: u32 = schema_hash_of(&table::TABLE_CONST);

/// Schema hash of this crate's table (same as [`SCHEMA_HASH`]).
pub const fn schema_hash() -> u32 {
    SCHEMA_HASH
}

/// Hash of a value set (see the crate docs for the byte stream).
pub fn values_hash(p: &Params) -> u32 {
    let mut h = FNV_OFFSET;
    for (d, bits) in TABLE.iter().zip(p.raw.iter()) {
        h = fnv(h, &d.id.to_le_bytes());
        h = fnv(h, &[kind_code(d.kind)]);
        h = fnv(h, &bits.to_le_bytes());
    }
    h
}

// ---- value set -----------------------------------------------------------------------------

/// One complete value set (a bank): every parameter's value, indexed by table position.
///
/// Always valid: every value has its parameter's type and lies in its range.
#[derive(Clone, PartialEq, Eq)]
pub struct Params {
    raw: [u32; COUNT],
}

impl core::fmt::Debug for Params {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let mut m = f.debug_map();
        for (d, v) in self.iter() {
            m.entry(&d.name, &v);
        }
        m.finish()
    }
}

impl Default for Params {
    fn default() -> Self {
        Self::defaults()
    }
}

const DEFAULT_RAW: [u32; COUNT] = {
    let mut raw = [0u32; COUNT];
    let mut i = 0;
    while i < COUNT {
        raw[i] = value_bits(table::TABLE_CONST[i].default);
        i += 1;
    }
    raw
};

impl Params {
    /// The default bank.
    pub const fn defaults() -> Self {
        Params { raw: DEFAULT_RAW }
    }

    /// Resets every value to its default.
    pub fn reset_to_defaults(&mut self) {
        self.raw = DEFAULT_RAW;
    }

    /// Reads an `f32` parameter (no lookup, no branch on type).
    #[inline]
    pub fn f32(&self, k: Key<f32>) -> f32 {
        f32::from_bits(self.raw.get(k.index()).copied().unwrap_or(0))
    }

    /// Reads an `i32` parameter.
    #[inline]
    pub fn i32(&self, k: Key<i32>) -> i32 {
        self.raw.get(k.index()).copied().unwrap_or(0) as i32
    }

    /// Reads a `bool` parameter.
    #[inline]
    pub fn bool(&self, k: Key<bool>) -> bool {
        self.raw.get(k.index()).copied().unwrap_or(0) != 0
    }

    /// Sets an `f32` parameter (range checked).
    pub fn set_f32(&mut self, k: Key<f32>, v: f32) -> Result<(), ParamResult> {
        self.set(k.id(), Value::F32(v))
    }

    /// Sets an `i32` parameter (range checked).
    pub fn set_i32(&mut self, k: Key<i32>, v: i32) -> Result<(), ParamResult> {
        self.set(k.id(), Value::I32(v))
    }

    /// Sets a `bool` parameter.
    pub fn set_bool(&mut self, k: Key<bool>, v: bool) -> Result<(), ParamResult> {
        self.set(k.id(), Value::Bool(v))
    }

    /// The value of `id`, `None` if no parameter has that id.
    pub fn get(&self, id: u16) -> Option<Value> {
        let i = index_of(id)?;
        Some(self.value_at(i)?.1)
    }

    /// Sets `id` to `v` after checking type and range; on error nothing changes.
    /// Errors: [`ParamResult::UnknownId`], [`ParamResult::WrongType`], [`ParamResult::OutOfRange`].
    pub fn set(&mut self, id: u16, v: Value) -> Result<(), ParamResult> {
        let i = index_of(id).ok_or(ParamResult::UnknownId)?;
        let d = TABLE.get(i).ok_or(ParamResult::UnknownId)?;
        let v = d.check(v)?;
        if let Some(slot) = self.raw.get_mut(i) {
            *slot = value_bits(v);
        }
        Ok(())
    }

    /// Sets the parameter at table position `index` from raw bits, checked like [`Params::set`].
    pub fn set_bits_at(&mut self, index: usize, bits: u32) -> Result<(), ParamResult> {
        let d = TABLE.get(index).ok_or(ParamResult::UnknownId)?;
        if d.kind == Kind::Bool && bits > 1 {
            return Err(ParamResult::OutOfRange);
        }
        self.set(d.id, value_from_bits(d.kind, bits))
    }

    /// Raw bits at table position `index`.
    pub fn bits_at(&self, index: usize) -> Option<u32> {
        self.raw.get(index).copied()
    }

    /// Definition and value at table position `index`.
    pub fn value_at(&self, index: usize) -> Option<(&'static ParamDef, Value)> {
        let d = TABLE.get(index)?;
        let bits = self.raw.get(index)?;
        Some((d, value_from_bits(d.kind, *bits)))
    }

    /// Every parameter with its value, in id order.
    pub fn iter(&self) -> impl Iterator<Item = (&'static ParamDef, Value)> + Clone + '_ {
        TABLE
            .iter()
            .zip(self.raw.iter())
            .map(|(d, b)| (d, value_from_bits(d.kind, *b)))
    }

    /// Hash of this value set (same as [`values_hash`]).
    pub fn hash(&self) -> u32 {
        values_hash(self)
    }

    /// Ids whose values differ between `self` and `other`, in id order.
    pub fn diff<'a>(&'a self, other: &'a Params) -> impl Iterator<Item = Diff> + 'a {
        TABLE
            .iter()
            .zip(self.raw.iter().zip(other.raw.iter()))
            .filter(|(_, (a, b))| a != b)
            .map(|(d, (a, b))| Diff {
                def: d,
                left: value_from_bits(d.kind, *a),
                right: value_from_bits(d.kind, *b),
            })
    }
}

/// One difference between two value sets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diff {
    /// The parameter.
    pub def: &'static ParamDef,
    /// Its value in the left set.
    pub left: Value,
    /// Its value in the right set.
    pub right: Value,
}

#[cfg(test)]
mod tests;
