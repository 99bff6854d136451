//! The selected blimp: moving the selection down the swarm as shown, typing a blimp's
//! number, keeping the selection on its blimp across snapshots, and the series fetched for
//! the selected blimp (the focus chart's data).

use mochi_api::types::SeriesPoint;
use serde_json::Value;

use super::App;
use crate::request::{CallError, Request};
use crate::view::{Level, Pane};

impl App {
    /// `Esc`: forget the number being typed.
    pub(super) fn cancel_number(&mut self) -> Vec<Request> {
        self.view.digits.clear();
        Vec::new()
    }

    /// A digit of a blimp number (up to four).
    pub(super) fn type_digit(&mut self, d: u8) -> Vec<Request> {
        if self.view.digits.len() < 4 {
            self.view.digits.push(char::from(b'0' + d));
        }
        // Whatever the status line said was about the selection before this number.
        self.view.status = None;
        Vec::new()
    }

    /// `Enter` after a number: select that blimp.
    pub(super) fn select_typed(&mut self) -> Vec<Request> {
        let n: usize = self.view.digits.parse().unwrap_or(0);
        self.view.digits.clear();
        if n >= 1 && n <= self.state.snapshot.blimps.len() {
            self.select(n - 1)
        } else {
            self.set_status(Level::Warn, format!("no blimp number {n}"));
            Vec::new()
        }
    }

    /// Move the selection `d` rows down the swarm as shown (sorted and filtered); from a
    /// blimp the filter hides, to the first one shown.
    pub(super) fn select_step(&mut self, d: isize) -> Vec<Request> {
        let order = self.view.order(&self.state);
        let Some(&first) = order.first() else {
            return Vec::new();
        };
        let to = match order.iter().position(|&i| i == self.view.selected) {
            Some(p) => order[p.saturating_add_signed(d).min(order.len() - 1)],
            None => first,
        };
        self.select(to)
    }

    /// Select row `i` of the snapshot; another blimp drops the staged edits and fetches its
    /// series (and its parameters when that pane is shown).
    pub(super) fn select(&mut self, i: usize) -> Vec<Request> {
        let Some(b) = self.state.snapshot.blimps.get(i) else {
            return Vec::new();
        };
        let mac = b.mac.clone();
        let changed = self.view.selected_mac.as_deref() != Some(mac.as_str());
        self.view.selected = i;
        self.view.selected_mac = Some(mac);
        if !changed {
            return Vec::new();
        }
        self.staged.clear();
        self.state.expect_params();
        self.view.param_cursor = self
            .view
            .param_cursor
            .min(self.state.param_info.len().saturating_sub(1));
        let mut out = self.series_needed();
        if self.view.pane == Pane::Params {
            out.extend(self.params_needed());
        }
        out
    }

    /// After a snapshot: keep the selection on the same blimp (the first one when none is
    /// selected yet) and ask for its series when the state wants them.
    pub(super) fn follow_selection(&mut self) -> Vec<Request> {
        let n = self.state.snapshot.blimps.len();
        // Keep the selection on the same blimp.
        if let Some(mac) = &self.view.selected_mac
            && let Some(i) = self
                .state
                .snapshot
                .blimps
                .iter()
                .position(|b| &b.mac == mac)
        {
            self.view.selected = i;
        }
        if n > 0 && self.view.selected >= n {
            self.view.selected = n - 1;
        }
        let mut out = Vec::new();
        if self.view.selected_mac.is_none() && n > 0 {
            out.extend(self.select(self.view.selected));
        } else if self.view.selected_mac.is_some() {
            self.view.selected_mac = self.selected_blimp().map(|b| b.mac.clone());
            out.extend(self.series_needed());
        }
        out
    }

    /// The series request for the selected blimp, when the state wants it.
    pub(super) fn series_needed(&mut self) -> Vec<Request> {
        let Some(mac) = self.view.selected_mac.clone() else {
            return Vec::new();
        };
        if !self.state.expect_series(&mac) {
            return Vec::new();
        }
        let since = self
            .state
            .snapshot
            .t_ms
            .saturating_sub(self.state.window_ms);
        vec![Request::Series {
            blimp: mac,
            since_ms: since,
        }]
    }

    /// The answer to `swarm.series`: merged when still about the selected blimp.
    pub(super) fn on_series_reply(
        &mut self,
        req: Request,
        result: Result<Value, CallError>,
    ) -> Vec<Request> {
        match (req, result) {
            (Request::Series { blimp, .. }, Ok(v)) => {
                if self.state.series_mac.as_deref() == Some(blimp.as_str()) {
                    let Some(pts) = self.answer::<Vec<SeriesPoint>>(&v) else {
                        return Vec::new();
                    };
                    self.state.merge_series(&blimp, pts);
                }
                Vec::new()
            }
            (req, r) => self.other_answer(&req, r),
        }
    }
}
