//! E-stop: stopping every blimp at once (the e-stop grid shows who confirmed), releasing
//! it after a confirmation; and their answers.

use mochi_api::types::{CommandResult, EstopReport};
use serde_json::Value;

use super::App;
use crate::request::{CallError, Request};
use crate::view::{Level, Modal};

impl App {
    /// E-stop every blimp; the grid shows the answers. Manual ends with it.
    pub(super) fn estop(&mut self) -> Vec<Request> {
        if !self.can_transmit() {
            return self.unavailable("e-stop");
        }
        self.view.modal = Some(Modal::EstopGrid);
        // Whatever was being typed is moot once everything stops.
        self.view.digits.clear();
        self.manual = None;
        self.estop_pending = true;
        self.state.expect_estop_report();
        self.set_status(Level::Error, "E-STOP ALL sent");
        vec![Request::EstopAll]
    }

    /// Ask to release the e-stop (on a link that can transmit).
    pub(super) fn ask_estop_release(&mut self) -> Vec<Request> {
        if !self.can_transmit() {
            return self.unavailable("e-stop release");
        }
        self.open_estop_release()
    }

    /// The popup that confirms the release.
    pub(super) fn open_estop_release(&mut self) -> Vec<Request> {
        self.view.modal = Some(Modal::ConfirmEstopRelease);
        Vec::new()
    }

    /// The release confirmed.
    pub(super) fn release_estop(&mut self) -> Vec<Request> {
        self.view.modal = None;
        self.set_status(Level::Info, "releasing the e-stop…");
        vec![Request::EstopRelease]
    }

    /// The answers to `estop.all` and `estop.release`.
    pub(super) fn on_estop_reply(
        &mut self,
        req: Request,
        result: Result<Value, CallError>,
    ) -> Vec<Request> {
        match (req, result) {
            (Request::EstopAll, Ok(v)) => {
                self.estop_pending = false;
                let Some(r) = self.answer::<EstopReport>(&v) else {
                    return Vec::new();
                };
                self.set_status(
                    if r.unreachable.is_empty() {
                        Level::Ok
                    } else {
                        Level::Error
                    },
                    format!(
                        "e-stop: {} confirmed, {} unreachable",
                        r.confirmed.len(),
                        r.unreachable.len()
                    ),
                );
                self.state.estop_report = Some(r);
                Vec::new()
            }
            (Request::EstopAll, Err(e)) => {
                self.estop_pending = false;
                self.set_status(Level::Error, format!("E-STOP FAILED: {}", e.message));
                Vec::new()
            }
            (Request::EstopRelease, r) => {
                match r {
                    Ok(v) => {
                        let Some(rs) = self.answer::<Vec<CommandResult>>(&v) else {
                            return Vec::new();
                        };
                        let ok = rs.iter().filter(|r| r.confirmed).count();
                        self.set_status(
                            Level::Ok,
                            format!("e-stop released: {ok}/{} confirmed", rs.len()),
                        );
                        self.state.estop_report = None;
                    }
                    Err(e) => {
                        self.set_status(Level::Error, format!("e-stop release: {}", e.message))
                    }
                }
                Vec::new()
            }
            (req, r) => self.other_answer(&req, r),
        }
    }
}
