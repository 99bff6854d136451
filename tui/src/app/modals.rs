//! The keys while a popup is open: which popup takes which key, each handed to the
//! popup's concern; typing into a popup's text; `Esc` closes a popup; other keys leave it
//! as it is.

use super::App;
use crate::request::Request;
use crate::view::{Action, Modal};

/// `buffer` after a typed character or a backspace.
fn typed(mut buffer: String, a: Action) -> String {
    match a {
        Action::Input(c) => buffer.push(c),
        Action::InputBackspace => {
            buffer.pop();
        }
        _ => {}
    }
    buffer
}

impl App {
    /// An action while `modal` is open.
    pub(super) fn modal_action(&mut self, modal: Modal, action: Action) -> Vec<Request> {
        match (modal, action) {
            (_, Action::Quit) if self.manual.is_none() => {
                self.quit = true;
                Vec::new()
            }
            (Modal::EstopGrid | Modal::Help | Modal::PushResults, Action::EstopAll) => self.estop(),
            (Modal::EstopGrid, Action::EstopRelease) => self.open_estop_release(),
            (Modal::Fields { cursor }, Action::FieldMove(d)) => self.move_field_cursor(cursor, d),
            (Modal::Fields { cursor }, Action::FieldToggle) => self.toggle_field(cursor),
            (Modal::NameFilter { .. }, Action::Cancel) => self.clear_name_filter(),
            (Modal::NameFilter { buffer }, a @ (Action::Input(_) | Action::InputBackspace)) => {
                self.type_name_filter(typed(buffer, a))
            }
            (Modal::NameFilter { .. }, Action::Confirm) | (_, Action::Cancel) => {
                self.view.modal = None;
                Vec::new()
            }
            (Modal::ConfirmQuit { .. }, Action::Confirm) => self.quit_releasing(),
            (Modal::ConfirmEstopRelease, Action::Confirm) => self.release_estop(),
            (Modal::ConfirmCommit, Action::Confirm) => self.commit_staged(),
            (
                Modal::EditParam { name, buffer, .. },
                a @ (Action::Input(_) | Action::InputBackspace),
            ) => {
                self.view.modal = Some(Modal::EditParam {
                    name,
                    buffer: typed(buffer, a),
                    error: None,
                });
                Vec::new()
            }
            (Modal::EditParam { name, buffer, .. }, Action::Confirm) => {
                self.stage_param(name, buffer)
            }
            (Modal::PushPath { buffer, .. }, a @ (Action::Input(_) | Action::InputBackspace)) => {
                self.view.modal = Some(Modal::PushPath {
                    buffer: typed(buffer, a),
                    error: None,
                });
                Vec::new()
            }
            (Modal::PushPath { buffer, .. }, Action::Confirm) => self.push_profile(buffer),
            (m, _) => {
                self.view.modal = Some(m);
                Vec::new()
            }
        }
    }
}
