//! The View: what is on screen and how input reads: the selection, the pane, the popup, a
//! blimp number being typed, the status line, the swarm's order, filter and layout, and the
//! keys that turn into [`keys::Action`]s (intents the app carries out). It reads the
//! [`crate::state`] and nothing else of the console; the connection and the drawing never
//! reach into it except to read it.

pub mod keys;
pub mod swarm;

use mochi_api::types::{BlimpView, SeriesField};

pub use keys::{Action, HELP, map_key};
pub use swarm::{Attention, Layout, ModeFilter, SortKey, attention};

use crate::state::State;

/// Status messages fade after this long.
pub const STATUS_MS: u64 = 8_000;

/// Which pane the lower part of the screen shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Pane {
    /// The focus pane (charts, camera, events) of the selected blimp.
    #[default]
    Swarm,
    /// The parameters of the selected blimp.
    Params,
}

/// A popup over the screen.
#[derive(Debug, Clone, PartialEq)]
pub enum Modal {
    /// The key list.
    Help,
    /// Quit while holding a blimp?
    ConfirmQuit {
        /// The held blimp.
        label: String,
    },
    /// Release the e-stop?
    ConfirmEstopRelease,
    /// Each blimp's e-stop confirmation.
    EstopGrid,
    /// Commit the staged parameter values?
    ConfirmCommit,
    /// Edit one parameter value.
    EditParam {
        /// Parameter name.
        name: String,
        /// Text typed so far.
        buffer: String,
        /// Why the last submission was refused.
        error: Option<String>,
    },
    /// Type the profile file to push.
    PushPath {
        /// Text typed so far.
        buffer: String,
        /// Why the last submission was refused.
        error: Option<String>,
    },
    /// Progress and per-blimp results of a push or commit.
    PushResults,
    /// Type the name filter (shown in the footer; the swarm follows each key).
    NameFilter {
        /// Text typed so far.
        buffer: String,
    },
    /// Pick the telemetry fields the focus chart plots.
    Fields {
        /// The field under the cursor (index into [`SeriesField::KNOWN`]).
        cursor: usize,
    },
}

impl Modal {
    /// A text field has the keyboard.
    pub fn takes_text(&self) -> bool {
        matches!(
            self,
            Modal::EditParam { .. } | Modal::PushPath { .. } | Modal::NameFilter { .. }
        )
    }
    /// A yes/no question.
    pub fn is_confirm(&self) -> bool {
        matches!(
            self,
            Modal::ConfirmQuit { .. } | Modal::ConfirmEstopRelease | Modal::ConfirmCommit
        )
    }
}

/// How important a status line is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// Went as asked.
    Ok,
    /// Informational.
    Info,
    /// Refused or not possible now.
    Warn,
    /// Failed.
    Error,
}

/// The one-line status under the screen.
#[derive(Debug, Clone, PartialEq)]
pub struct Status {
    /// Text.
    pub text: String,
    /// Level.
    pub level: Level,
    /// When it was set.
    pub at_ms: u64,
}

/// What is on screen.
#[derive(Debug, Clone, Default)]
pub struct View {
    /// Selected blimp: its index in the snapshot (its row number less one).
    pub selected: usize,
    /// Selected blimp's MAC (keeps the selection when rows move).
    pub selected_mac: Option<String>,
    /// Lower pane.
    pub pane: Pane,
    /// Popup.
    pub modal: Option<Modal>,
    /// Blimp number being typed.
    pub digits: String,
    /// Status line.
    pub status: Option<Status>,
    /// Parameter under the cursor.
    pub param_cursor: usize,
    /// The order of the swarm's rows and cells.
    pub sort: SortKey,
    /// Only the blimps that need attention.
    pub attention_only: bool,
    /// Only the blimps in one mode.
    pub mode_filter: ModeFilter,
    /// Only the blimps whose name contains this (case-insensitive; empty: all).
    pub name_filter: String,
    /// Table or grid.
    pub layout: Layout,
    /// The telemetry fields the focus pane plots overlaid, in one chart (empty: the height,
    /// yaw and motor charts).
    pub plot: Vec<SeriesField>,
}

impl View {
    /// The status line, if still fresh at `now_ms`.
    pub fn current_status(&self, now_ms: u64) -> Option<&Status> {
        self.status
            .as_ref()
            .filter(|s| now_ms.saturating_sub(s.at_ms) < STATUS_MS)
    }

    /// A filter hides some blimps.
    pub fn filtered(&self) -> bool {
        self.attention_only || self.mode_filter != ModeFilter::All || !self.name_filter.is_empty()
    }

    /// The blimp passes the filters.
    pub fn shows(&self, b: &BlimpView) -> bool {
        if self.attention_only && attention(b).is_empty() {
            return false;
        }
        if !self.mode_filter.admits(b) {
            return false;
        }
        if !self.name_filter.is_empty() {
            let needle = self.name_filter.to_lowercase();
            if !b.label().to_lowercase().contains(&needle) {
                return false;
            }
        }
        true
    }

    /// The snapshot indices of the blimps shown, in the order shown.
    pub fn order(&self, state: &State) -> Vec<usize> {
        let blimps = &state.snapshot.blimps;
        let mut v: Vec<usize> = (0..blimps.len())
            .filter(|&i| self.shows(&blimps[i]))
            .collect();
        self.sort.sort(&mut v, blimps);
        v
    }

    /// The filters and order in words, for the swarm's title (`None`: roster order, all).
    pub fn describe(&self) -> Option<String> {
        let mut parts = Vec::new();
        if self.sort != SortKey::Roster {
            parts.push(format!("by {}", self.sort.name()));
        }
        if self.attention_only {
            parts.push("attention only".to_string());
        }
        if self.mode_filter != ModeFilter::All {
            parts.push(format!("mode {}", self.mode_filter.name()));
        }
        if !self.name_filter.is_empty() {
            parts.push(format!("name ~ {}", self.name_filter));
        }
        (!parts.is_empty()).then(|| parts.join(" · "))
    }
}
