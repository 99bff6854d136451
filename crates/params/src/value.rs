//! Parameter values, types, banks and result codes: mochi-proto's radio types, re-exported
//! so the table, the brain and the station share one definition.

pub use mochi_proto::radio::{Bank, ParamEntry, ParamResult, Value, ValueType, param_flags};
