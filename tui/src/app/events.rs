//! The event log: fetched whole when the console connects, merged with the events the
//! station sends as they happen.

use mochi_api::types::Event;
use serde_json::Value;

use super::App;
use crate::request::{CallError, Request};

impl App {
    /// The whole event log (on connecting).
    pub(super) fn events_needed(&self) -> Vec<Request> {
        vec![Request::Events { since_ms: 0 }]
    }

    /// The answer to `swarm.events`: each event not in the log yet is added.
    pub(super) fn on_events_reply(
        &mut self,
        req: Request,
        result: Result<Value, CallError>,
    ) -> Vec<Request> {
        match (req, result) {
            (Request::Events { .. }, Ok(v)) => {
                let Some(evs) = self.answer::<Vec<Event>>(&v) else {
                    return Vec::new();
                };
                for e in evs {
                    if !self.state.events.contains(&e) {
                        self.state.push_event(e);
                    }
                }
                Vec::new()
            }
            (req, r) => self.other_answer(&req, r),
        }
    }
}
