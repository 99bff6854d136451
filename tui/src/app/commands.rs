//! The commands to blimps outside Manual: stop the selected blimp, land all; and their
//! answers.

use mochi_api::types::CommandResult;
use serde_json::Value;

use super::App;
use crate::request::{CallError, Request};
use crate::view::Level;

impl App {
    /// Stop the selected blimp (a blimp this console holds is no longer held).
    pub(super) fn stop(&mut self) -> Vec<Request> {
        if !self.can_transmit() {
            return self.unavailable("stop");
        }
        let Some(b) = self.selected_blimp() else {
            return Vec::new();
        };
        let (mac, label) = (b.mac.clone(), b.label().to_string());
        if self.manual.as_ref().is_some_and(|m| m.mac == mac) {
            self.manual = None;
        }
        self.set_status(Level::Info, format!("stopping {label}…"));
        vec![Request::Stop { blimp: mac }]
    }

    /// Land every blimp.
    pub(super) fn land_all(&mut self) -> Vec<Request> {
        if !self.can_transmit() {
            return self.unavailable("land all");
        }
        self.set_status(Level::Info, "landing all…");
        vec![Request::LandAll]
    }

    /// The answers to stop (`blimp.stop`) and land all.
    pub(super) fn on_command_reply(
        &mut self,
        req: Request,
        result: Result<Value, CallError>,
    ) -> Vec<Request> {
        match (req, result) {
            (Request::Stop { blimp }, r) => {
                let label = self.label_of(&blimp);
                let sure = self.confirms_mac(&blimp);
                self.command_status(&label, "stop", sure, r);
                Vec::new()
            }
            (Request::LandAll, Ok(v)) => {
                let Some(rs) = self.answer::<Vec<CommandResult>>(&v) else {
                    return Vec::new();
                };
                let ok = rs.iter().filter(|r| r.confirmed).count();
                self.set_status(
                    if ok == rs.len() {
                        Level::Ok
                    } else {
                        Level::Warn
                    },
                    format!("land all: {ok}/{} confirmed", rs.len()),
                );
                Vec::new()
            }
            (req, r) => self.other_answer(&req, r),
        }
    }
}
