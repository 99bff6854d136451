//! The fields the focus chart plots: the popup that picks them, and the prefs file that
//! remembers the picks between runs.

use mochi_api::types::SeriesField;

use super::App;
use crate::request::Request;
use crate::view::{Level, Modal};

impl App {
    /// Take the remembered settings at `path` (a warning about the file goes to the status
    /// line); picks made from here on are written there.
    pub fn load_prefs(&mut self, path: &std::path::Path) {
        let (store, prefs, warning) = crate::prefs::Store::load(path);
        self.view.plot = prefs.plot;
        self.prefs = Some(store);
        if let Some(w) = warning {
            self.set_status(Level::Warn, w);
        }
    }

    fn save_prefs(&mut self) {
        let Some(store) = &self.prefs else {
            return;
        };
        let p = crate::prefs::Prefs {
            format: crate::prefs::FORMAT,
            plot: self.view.plot.clone(),
        };
        if let Err(e) = store.save(&p) {
            let w = format!(
                "{}: {e}; plot picks are not remembered",
                store.path.display()
            );
            self.set_status(Level::Warn, w);
        }
    }

    /// The popup that picks the plotted fields.
    pub(super) fn open_fields(&mut self) -> Vec<Request> {
        self.view.modal = Some(Modal::Fields { cursor: 0 });
        Vec::new()
    }

    /// Move the popup's cursor `d` fields (round the list).
    pub(super) fn move_field_cursor(&mut self, cursor: usize, d: i8) -> Vec<Request> {
        let n = SeriesField::KNOWN.len();
        let cursor = (cursor + n).saturating_add_signed(isize::from(d)) % n;
        self.view.modal = Some(Modal::Fields { cursor });
        Vec::new()
    }

    /// Plot the field under the cursor, or stop plotting it; the picks are remembered.
    pub(super) fn toggle_field(&mut self, cursor: usize) -> Vec<Request> {
        if let Some(&f) = SeriesField::KNOWN.get(cursor) {
            if let Some(i) = self.view.plot.iter().position(|p| *p == f) {
                self.view.plot.remove(i);
            } else {
                self.view.plot.push(f);
            }
            self.save_prefs();
        }
        self.view.modal = Some(Modal::Fields { cursor });
        Vec::new()
    }
}
