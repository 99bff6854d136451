//! The parameters pane: its rows (table, values in RAM and flash, staged edits, drift), the
//! cursor, editing a value (checked against the table's type and bounds) and staging it,
//! and fetching the table and the selected blimp's values.

use mochi_api::ParamKind;
use mochi_api::types::{BlimpParams, ParamInfo};
use serde_json::Value;

use super::App;
use crate::request::{CallError, Request};
use crate::view::{Level, Modal};

/// One row of the parameters pane.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamRow {
    /// Name.
    pub name: String,
    /// Unit.
    pub unit: String,
    /// Table default.
    pub default: Value,
    /// Value in RAM.
    pub active: Option<Value>,
    /// Value in flash.
    pub stored: Option<Value>,
    /// Staged edit.
    pub staged: Option<Value>,
    /// Minimum.
    pub min: Option<Value>,
    /// Maximum.
    pub max: Option<Value>,
}

impl ParamRow {
    /// The value shown for editing: staged, else active.
    pub fn shown(&self) -> Option<&Value> {
        self.staged.as_ref().or(self.active.as_ref())
    }
    /// Drift marks: `≠flash` (uncommitted) and `≠default`.
    pub fn drift(&self) -> &'static str {
        let uncommitted =
            self.active.is_some() && self.stored.is_some() && !same(&self.active, &self.stored);
        let off_default = self
            .active
            .as_ref()
            .is_some_and(|a| !same_v(a, &self.default));
        match (uncommitted, off_default) {
            (true, _) => "≠flash",
            (false, true) => "≠def",
            _ => "",
        }
    }
}

fn same(a: &Option<Value>, b: &Option<Value>) -> bool {
    match (a, b) {
        (Some(a), Some(b)) => same_v(a, b),
        _ => a == b,
    }
}

fn same_v(a: &Value, b: &Value) -> bool {
    match (a.as_f64(), b.as_f64()) {
        (Some(x), Some(y)) => (x - y).abs() <= 1e-6 * x.abs().max(y.abs()).max(1.0),
        _ => a == b,
    }
}

/// A parameter value as short text.
pub fn value_text(v: &Value) -> String {
    match v {
        Value::Number(n) => match n.as_f64() {
            Some(f) if n.is_f64() => {
                let s = format!("{f:.4}");
                let s = s.trim_end_matches('0');
                if s.ends_with('.') {
                    format!("{s}0")
                } else {
                    s.to_string()
                }
            }
            _ => n.to_string(),
        },
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Check a typed value against the parameter's type and bounds.
pub fn validate(info: &ParamInfo, text: &str) -> Result<Value, String> {
    let t = text.trim();
    let v: Value = match info.ty {
        ParamKind::Bool => match t {
            "true" | "1" | "on" | "yes" => Value::Bool(true),
            "false" | "0" | "off" | "no" => Value::Bool(false),
            _ => return Err(format!("{}: expected true or false", info.name)),
        },
        ParamKind::I32 => {
            let i: i64 = t
                .parse()
                .map_err(|_| format!("{}: expected a whole number", info.name))?;
            Value::from(i)
        }
        ParamKind::Unknown => {
            return Err(format!(
                "{}: this console does not know the parameter's type",
                info.name
            ));
        }
        ParamKind::F32 => {
            let f: f64 = t
                .parse()
                .map_err(|_| format!("{}: expected a number", info.name))?;
            if !f.is_finite() {
                return Err(format!("{}: expected a finite number", info.name));
            }
            Value::from(f)
        }
    };
    if let Some(x) = v.as_f64() {
        if let Some(min) = info.min.as_ref().and_then(Value::as_f64)
            && x < min
        {
            return Err(format!(
                "{}: {} is below the minimum {}",
                info.name,
                value_text(&v),
                min
            ));
        }
        if let Some(max) = info.max.as_ref().and_then(Value::as_f64)
            && x > max
        {
            return Err(format!(
                "{}: {} is above the maximum {}",
                info.name,
                value_text(&v),
                max
            ));
        }
    }
    Ok(v)
}

impl App {
    /// Rows of the parameters pane for the selected blimp.
    pub fn param_rows(&self) -> Vec<ParamRow> {
        let values = self
            .state
            .params
            .as_ref()
            .filter(|(m, _)| Some(m) == self.view.selected_mac.as_ref());
        self.state
            .param_info
            .iter()
            .map(|info| {
                let e = values.and_then(|(_, v)| v.entries.iter().find(|e| e.name == info.name));
                ParamRow {
                    name: info.name.clone(),
                    unit: info.unit.clone(),
                    default: info.default.clone(),
                    active: e.and_then(|e| e.active.clone()),
                    stored: e.and_then(|e| e.stored.clone()),
                    staged: self.staged.get(&info.name).cloned(),
                    min: info.min.clone(),
                    max: info.max.clone(),
                }
            })
            .collect()
    }

    /// The cursor one row down.
    pub(super) fn param_next(&mut self) -> Vec<Request> {
        let n = self.param_rows().len();
        if n > 0 {
            self.view.param_cursor = (self.view.param_cursor + 1).min(n - 1);
        }
        Vec::new()
    }

    /// The cursor one row up.
    pub(super) fn param_prev(&mut self) -> Vec<Request> {
        self.view.param_cursor = self.view.param_cursor.saturating_sub(1);
        Vec::new()
    }

    /// The popup that edits the value under the cursor, starting from the value shown.
    pub(super) fn edit_param(&mut self) -> Vec<Request> {
        if !self.can_transmit() {
            return self.unavailable("editing a parameter");
        }
        if let Some(row) = self.param_rows().get(self.view.param_cursor) {
            let buffer = row.shown().map(value_text).unwrap_or_default();
            self.view.modal = Some(Modal::EditParam {
                name: row.name.clone(),
                buffer,
                error: None,
            });
        }
        Vec::new()
    }

    /// `Enter` in the edit popup: stage the typed value when it fits the table, else say
    /// why in the popup.
    pub(super) fn stage_param(&mut self, name: String, buffer: String) -> Vec<Request> {
        let info = self.state.param_info.iter().find(|p| p.name == name);
        match info.map(|i| validate(i, &buffer)) {
            Some(Ok(v)) => {
                self.set_status(
                    Level::Info,
                    format!("{name} = {} staged; c commits", value_text(&v)),
                );
                self.staged.insert(name, v);
                self.view.modal = None;
            }
            Some(Err(e)) => {
                self.view.modal = Some(Modal::EditParam {
                    name,
                    buffer,
                    error: Some(e),
                })
            }
            None => {
                self.view.modal = Some(Modal::EditParam {
                    name,
                    buffer,
                    error: Some("unknown parameter (table not loaded)".into()),
                })
            }
        }
        Vec::new()
    }

    /// Drop the staged edit under the cursor.
    pub(super) fn unstage_param(&mut self) -> Vec<Request> {
        if let Some(row) = self.param_rows().get(self.view.param_cursor) {
            let name = row.name.clone();
            self.staged.remove(&name);
        }
        Vec::new()
    }

    /// Read the selected blimp's values again.
    pub(super) fn refresh_params(&mut self) -> Vec<Request> {
        self.state.expect_params();
        self.params_needed()
    }

    /// What the parameters pane lacks: the table, the selected blimp's values.
    pub(super) fn params_needed(&mut self) -> Vec<Request> {
        let mut out = Vec::new();
        if self.state.param_info.is_empty() {
            out.push(Request::ParamList);
        }
        // A link without read-back (the original transceiver, a replay) has no values to show:
        // the pane says so instead of asking.
        if let Some(b) = self.selected_blimp()
            && self.can_read_params(b)
            && self.state.params.as_ref().is_none_or(|(m, _)| *m != b.mac)
        {
            out.push(Request::ParamGet {
                blimp: b.mac.clone(),
            });
        }
        out
    }

    /// The answers to `param.list` and `param.get`.
    pub(super) fn on_params_reply(
        &mut self,
        req: Request,
        result: Result<Value, CallError>,
    ) -> Vec<Request> {
        match (req, result) {
            (Request::ParamList, Ok(v)) => {
                if let Some(info) = self.answer(&v) {
                    self.state.param_info = info;
                }
                Vec::new()
            }
            (Request::ParamGet { blimp }, Ok(v)) => {
                let Some(mut list) = self.answer::<Vec<BlimpParams>>(&v) else {
                    return Vec::new();
                };
                if self.view.selected_mac.as_deref() == Some(blimp.as_str()) && !list.is_empty() {
                    self.state.params = Some((blimp, list.remove(0)));
                }
                Vec::new()
            }
            (req, r) => self.other_answer(&req, r),
        }
    }
}
