//! # mochi-api — the station's local API
//!
//! The station serves newline-delimited JSON-RPC 2.0 on a Unix socket (mode 0600). This crate
//! holds the types of that API ([`types`], [`methods`], [`rpc`]), the default socket path
//! ([`default_socket_path`]) and an async [`Client`]; the station, the console and the CLI all
//! use it, and any other language can speak the same lines (see `docs/api.md`).
//!
//! [`methods`] is the contract's method table (one type per method, with its params and
//! result), [`vocab`] its closed vocabularies; [`methods::schema`] emits both as JSON Schema
//! (`docs/api.schema.json`).
//!
//! It may depend only on serde, serde_json, schemars, serde_path_to_error, tokio and
//! thiserror: never on the station's internals nor on the protocol crates.

pub mod client;
pub mod methods;
pub mod rpc;
pub mod text;
pub mod types;
pub mod vocab;

pub use client::{Client, ClientError, Notifications};
pub use methods::{API_VERSION, Method};
pub use rpc::{RpcError, codes};
pub use types::*;
pub use vocab::*;

use std::path::PathBuf;

/// Where mochi's programs keep their state (the station's epoch and log, the console's
/// remembered view): `$XDG_STATE_HOME/mochi`, else `~/.local/state/mochi`, else a folder
/// under the temp dir.
pub fn default_state_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("XDG_STATE_HOME").filter(|d| !d.is_empty()) {
        return PathBuf::from(d).join("mochi");
    }
    if let Some(h) = std::env::var_os("HOME").filter(|d| !d.is_empty()) {
        return PathBuf::from(h).join(".local").join("state").join("mochi");
    }
    std::env::temp_dir()
        .join(format!("mochi-{}", user_name()))
        .join("state")
}

/// The default socket path: `$XDG_RUNTIME_DIR/mochi/station.sock`, or, when that variable is
/// unset, `<temp dir>/mochi-<user>/station.sock` (the station creates that folder 0700).
pub fn default_socket_path() -> PathBuf {
    match std::env::var_os("XDG_RUNTIME_DIR") {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir).join("mochi").join("station.sock"),
        _ => std::env::temp_dir()
            .join(format!("mochi-{}", user_name()))
            .join("station.sock"),
    }
}

/// The user's name (`$USER`), or the numeric uid when unset.
pub fn user_name() -> String {
    if let Some(u) = std::env::var_os("USER").filter(|u| !u.is_empty()) {
        return u.to_string_lossy().into_owned();
    }
    use std::os::unix::fs::MetadataExt;
    match std::fs::metadata("/proc/self") {
        Ok(m) => m.uid().to_string(),
        Err(_) => "user".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn response_and_notification_lines_are_told_apart() {
        let r: rpc::ServerMessage =
            serde_json::from_str(r#"{"jsonrpc":"2.0","id":3,"result":{"a":1}}"#).unwrap();
        assert!(matches!(r, rpc::ServerMessage::Response(ref x) if x.id == 3));
        let n: rpc::ServerMessage = serde_json::from_str(
            r#"{"jsonrpc":"2.0","method":"swarm.event","params":{"subscription":1}}"#,
        )
        .unwrap();
        assert!(matches!(n, rpc::ServerMessage::Notification(ref x) if x.method == "swarm.event"));
        let e: rpc::ServerMessage = serde_json::from_str(
            r#"{"jsonrpc":"2.0","id":null,"error":{"code":-32700,"message":"parse error"}}"#,
        )
        .unwrap();
        match e {
            rpc::ServerMessage::Response(x) => {
                assert_eq!(x.error.unwrap().code, codes::PARSE_ERROR)
            }
            _ => panic!("error response read as notification"),
        }
    }

    #[test]
    fn push_defaults_to_commit_and_report_all_ok_needs_every_blimp() {
        let p: methods::ParamPushParams =
            serde_json::from_str(r#"{"blimps":["all"],"profile":"kpz = 1.0"}"#).unwrap();
        assert!(p.commit);
        let mut rep = PushReport {
            results: vec![BlimpResult {
                outcome: Outcome::Committed,
                ..Default::default()
            }],
        };
        assert!(rep.all_ok());
        rep.results.push(BlimpResult {
            outcome: Outcome::NotCommitted,
            ..Default::default()
        });
        assert!(!rep.all_ok());
    }

    #[test]
    fn socket_path_follows_xdg_runtime_dir() {
        // The environment is read, not changed (set_var is unsafe in edition 2024).
        let p = default_socket_path();
        assert_eq!(p.file_name().unwrap(), "station.sock");
        match std::env::var_os("XDG_RUNTIME_DIR") {
            Some(d) if !d.is_empty() => assert!(p.starts_with(d)),
            _ => assert!(p.starts_with(std::env::temp_dir())),
        }
    }
}
