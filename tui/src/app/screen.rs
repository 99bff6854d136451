//! What the screen shows: the help popup, the pane (swarm or parameters), the swarm's sort
//! order, its filters (attention only, mode, name) and its layout (table or grid).

use super::App;
use crate::request::Request;
use crate::view::{Layout, Level, Modal, Pane};

impl App {
    /// `?`: the help popup.
    pub(super) fn open_help(&mut self) -> Vec<Request> {
        self.view.modal = Some(Modal::Help);
        Vec::new()
    }

    /// `Tab`: the other pane; the parameters pane fetches what it shows.
    pub(super) fn switch_pane(&mut self) -> Vec<Request> {
        self.view.pane = match self.view.pane {
            Pane::Swarm => Pane::Params,
            Pane::Params => Pane::Swarm,
        };
        if self.view.pane == Pane::Params {
            self.params_needed()
        } else {
            Vec::new()
        }
    }

    /// The next sort order.
    pub(super) fn next_sort(&mut self) -> Vec<Request> {
        self.view.sort = self.view.sort.next();
        self.set_status(Level::Info, format!("sorted by {}", self.view.sort.name()));
        Vec::new()
    }

    /// Show only the blimps that need attention, or all.
    pub(super) fn toggle_attention_only(&mut self) -> Vec<Request> {
        self.view.attention_only = !self.view.attention_only;
        self.filter_changed()
    }

    /// The next mode filter.
    pub(super) fn next_mode_filter(&mut self) -> Vec<Request> {
        self.view.mode_filter = self.view.mode_filter.next();
        self.filter_changed()
    }

    /// The popup that types the name filter.
    pub(super) fn open_name_filter(&mut self) -> Vec<Request> {
        self.view.modal = Some(Modal::NameFilter {
            buffer: self.view.name_filter.clone(),
        });
        Vec::new()
    }

    /// The name filter as typed so far (it filters while it is typed).
    pub(super) fn type_name_filter(&mut self, buffer: String) -> Vec<Request> {
        self.view.name_filter = buffer.clone();
        self.view.modal = Some(Modal::NameFilter { buffer });
        self.filter_changed()
    }

    /// `Esc` in the name filter's popup: no name filter.
    pub(super) fn clear_name_filter(&mut self) -> Vec<Request> {
        self.view.modal = None;
        self.view.name_filter.clear();
        self.filter_changed()
    }

    /// Table or grid.
    pub(super) fn toggle_layout(&mut self) -> Vec<Request> {
        self.view.layout = match self.view.layout {
            Layout::Table => Layout::Grid,
            Layout::Grid => Layout::Table,
        };
        Vec::new()
    }

    /// After a filter changed: say what is shown; a selected blimp the filter hides gives
    /// the selection to the first one shown.
    fn filter_changed(&mut self) -> Vec<Request> {
        let order = self.view.order(&self.state);
        let n = self.state.snapshot.blimps.len();
        let text = match self.view.describe() {
            Some(d) => format!("{} of {n} shown · {d}", order.len()),
            None => format!("all {n} shown"),
        };
        self.set_status(Level::Info, text);
        match order.first() {
            Some(&first) if !order.contains(&self.view.selected) => self.select(first),
            _ => Vec::new(),
        }
    }
}
