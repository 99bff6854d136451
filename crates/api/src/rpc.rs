//! JSON-RPC 2.0 envelopes (one JSON object per line) and the error codes the station uses.

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// The protocol tag every envelope carries.
pub const JSONRPC: &str = "2.0";

/// Largest request line the station accepts, in bytes (newline excluded). Longer lines are
/// refused with [`codes::INVALID_REQUEST`] and skipped; the connection stays up.
pub const MAX_LINE: usize = 1 << 20;

/// Error codes: the specification's own, then the station's (-32000 … -32099, "server error").
pub mod codes {
    /// Invalid JSON was received.
    pub const PARSE_ERROR: i64 = -32700;
    /// The JSON is not a valid request object (also: an oversized line).
    pub const INVALID_REQUEST: i64 = -32600;
    /// The method does not exist.
    pub const METHOD_NOT_FOUND: i64 = -32601;
    /// Invalid method parameters.
    pub const INVALID_PARAMS: i64 = -32602;
    /// Internal error of the station.
    pub const INTERNAL_ERROR: i64 = -32603;
    /// The named blimp is not known (neither in the roster nor heard).
    pub const UNKNOWN_BLIMP: i64 = -32001;
    /// Another client holds the blimp in Manual; `data.holder` names it.
    pub const LEASE_HELD: i64 = -32002;
    /// This client does not hold the blimp it tries to drive or release.
    pub const NOT_HOLDER: i64 = -32003;
    /// No link to a dongle right now.
    pub const LINK_DOWN: i64 = -32004;
    /// The blimp did not confirm in time.
    pub const TIMEOUT: i64 = -32005;
    /// The current link cannot do this (for example a replay cannot transmit).
    pub const UNSUPPORTED: i64 = -32006;
    /// A parameter profile or value is invalid; `data` carries the errors with file:line.
    pub const BAD_PROFILE: i64 = -32007;
    /// The command needs `"confirm": true`.
    pub const NEEDS_CONFIRM: i64 = -32008;
    /// The station is busy with a conflicting operation (for example a second e-stop).
    pub const BUSY: i64 = -32009;
}

/// A request (with `id`) or notification (without) from a client.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Request {
    /// Always `"2.0"`.
    pub jsonrpc: String,
    /// Request id; absent for a notification (no answer is sent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<Value>,
    /// Method name, e.g. `swarm.snapshot`.
    pub method: String,
    /// Parameters (an object).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params: Option<Value>,
}

/// An error object.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, thiserror::Error)]
#[error("{message} (code {code})")]
pub struct RpcError {
    /// One of [`codes`].
    pub code: i64,
    /// Human-readable message.
    pub message: String,
    /// Structured detail (holder name, profile errors…).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub data: Option<Value>,
}

impl RpcError {
    /// An error without data.
    pub fn new(code: i64, message: impl Into<String>) -> Self {
        Self {
            code,
            message: message.into(),
            data: None,
        }
    }
    /// An error with structured data.
    pub fn with_data(code: i64, message: impl Into<String>, data: Value) -> Self {
        Self {
            code,
            message: message.into(),
            data: Some(data),
        }
    }
    /// `-32602` invalid params.
    pub fn invalid_params(message: impl Into<String>) -> Self {
        Self::new(codes::INVALID_PARAMS, message)
    }
}

/// A response to a request.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Response {
    /// Always `"2.0"`.
    pub jsonrpc: String,
    /// The request's id (`null` when the request could not be parsed).
    pub id: Value,
    /// The result, on success.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub result: Option<Value>,
    /// The error, on failure.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<RpcError>,
}

impl Response {
    /// A success.
    pub fn ok(id: Value, result: Value) -> Self {
        Self {
            jsonrpc: JSONRPC.into(),
            id,
            result: Some(result),
            error: None,
        }
    }
    /// A failure.
    pub fn err(id: Value, error: RpcError) -> Self {
        Self {
            jsonrpc: JSONRPC.into(),
            id,
            result: None,
            error: Some(error),
        }
    }
}

/// A notification from the station (subscriptions, progress).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Notification {
    /// Always `"2.0"`.
    pub jsonrpc: String,
    /// Notification name, see [`crate::methods::notify`].
    pub method: String,
    /// Payload.
    pub params: Value,
}

impl Notification {
    /// A notification with a payload.
    pub fn new(method: &str, params: Value) -> Self {
        Self {
            jsonrpc: JSONRPC.into(),
            method: method.into(),
            params,
        }
    }
}

/// Any line a client may receive.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum ServerMessage {
    /// The answer to a request.
    Response(Response),
    /// A notification.
    Notification(Notification),
}
