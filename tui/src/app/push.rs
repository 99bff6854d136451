//! Writing parameters to blimps: the commit of the staged values to the selected blimp,
//! profile pushes to the marked blimps (else the selected one), the job's progress and its
//! report.

use std::collections::BTreeMap;

use mochi_api::types::{Outcome, PushProgress, PushReport};
use serde_json::Value;

use super::{App, decoded};
use crate::request::{CallError, Request};
use crate::view::{Level, Modal, Pane};

/// What a push or commit is doing.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PushJob {
    /// `commit` or the profile path.
    pub what: String,
    /// Blimp labels.
    pub targets: Vec<String>,
    /// Latest stage by blimp.
    pub stages: BTreeMap<String, String>,
    /// Blimps finished.
    pub done: usize,
    /// The final report.
    pub report: Option<PushReport>,
    /// The request failed as a whole.
    pub error: Option<String>,
}

impl App {
    /// Mark the selected blimp for a push, or unmark it.
    pub(super) fn toggle_mark(&mut self) -> Vec<Request> {
        if let Some(b) = self.selected_blimp() {
            let mac = b.mac.clone();
            if !self.marked.remove(&mac) {
                self.marked.insert(mac);
            }
        }
        Vec::new()
    }

    /// The blimps a push goes to: the marked ones, else the selected one (MAC, label).
    pub fn push_targets(&self) -> Vec<(String, String)> {
        let list: Vec<(String, String)> = self
            .state
            .snapshot
            .blimps
            .iter()
            .filter(|b| self.marked.contains(&b.mac))
            .map(|b| (b.mac.clone(), b.label().to_string()))
            .collect();
        if !list.is_empty() {
            return list;
        }
        self.selected_blimp()
            .map(|b| vec![(b.mac.clone(), b.label().to_string())])
            .unwrap_or_default()
    }

    /// `c`: ask to commit the staged values (there must be some).
    pub(super) fn ask_commit(&mut self) -> Vec<Request> {
        if !self.can_transmit() {
            return self.unavailable("commit");
        }
        if self.staged.is_empty() {
            self.set_status(Level::Warn, "nothing staged: Enter edits a value first");
        } else {
            self.view.modal = Some(Modal::ConfirmCommit);
        }
        Vec::new()
    }

    /// The commit confirmed: the staged values go to the selected blimp, set and committed.
    pub(super) fn commit_staged(&mut self) -> Vec<Request> {
        self.view.modal = Some(Modal::PushResults);
        let Some(b) = self.selected_blimp() else {
            return Vec::new();
        };
        let (mac, label) = (b.mac.clone(), b.label().to_string());
        let values: serde_json::Map<String, Value> =
            std::mem::take(&mut self.staged).into_iter().collect();
        self.push = Some(PushJob {
            what: format!("commit {} value(s)", values.len()),
            targets: vec![label],
            ..Default::default()
        });
        vec![Request::ParamSet {
            blimp: mac,
            values,
            commit: true,
        }]
    }

    /// `P`: the popup that asks for a profile file, starting in the profile folder.
    pub(super) fn ask_push_path(&mut self) -> Vec<Request> {
        if !self.can_transmit() {
            return self.unavailable("push");
        }
        self.view.modal = Some(Modal::PushPath {
            buffer: self.profile_dir.clone(),
            error: None,
        });
        Vec::new()
    }

    /// `Enter` in the profile popup: read the file (on this machine) and push its text to
    /// the targets; a file that cannot be read, or no target, is said in the popup.
    pub(super) fn push_profile(&mut self, buffer: String) -> Vec<Request> {
        match std::fs::read_to_string(&buffer) {
            Ok(profile) => {
                let targets = self.push_targets();
                if targets.is_empty() {
                    self.view.modal = Some(Modal::PushPath {
                        buffer,
                        error: Some("no blimp selected".into()),
                    });
                    return Vec::new();
                }
                self.view.modal = Some(Modal::PushResults);
                self.push = Some(PushJob {
                    what: std::path::Path::new(&buffer)
                        .file_name()
                        .map(|f| f.to_string_lossy().into_owned())
                        .unwrap_or_else(|| buffer.clone()),
                    targets: targets.iter().map(|(_, l)| l.clone()).collect(),
                    ..Default::default()
                });
                vec![Request::ParamPush {
                    blimps: targets.into_iter().map(|(m, _)| m).collect(),
                    profile,
                    path: buffer,
                }]
            }
            Err(e) => {
                self.view.modal = Some(Modal::PushPath {
                    buffer,
                    error: Some(format!("cannot read: {e}")),
                });
                Vec::new()
            }
        }
    }

    /// The station's progress on the job (`param.progress`).
    pub(super) fn push_progress(&mut self, p: &PushProgress) {
        if let Some(job) = self.push.as_mut() {
            job.stages.insert(p.blimp.clone(), p.stage.clone());
            job.done = p.done;
        }
    }

    /// The answers to `param.set` (a commit) and `param.push`: the report, then the values
    /// read again.
    pub(super) fn on_push_reply(
        &mut self,
        req: Request,
        result: Result<Value, CallError>,
    ) -> Vec<Request> {
        match (req, result) {
            (Request::ParamSet { blimp, .. }, r) => {
                self.push_finished(r);
                self.state.params = None;
                if self.view.selected_mac.as_deref() == Some(blimp.as_str()) {
                    return self.params_needed();
                }
                Vec::new()
            }
            (Request::ParamPush { .. }, r) => {
                self.push_finished(r);
                self.state.params = None;
                if self.view.pane == Pane::Params {
                    self.params_needed()
                } else {
                    Vec::new()
                }
            }
            (req, r) => self.other_answer(&req, r),
        }
    }

    fn push_finished(&mut self, r: Result<Value, CallError>) {
        let job = self.push.get_or_insert_with(PushJob::default);
        match r {
            Ok(v) => {
                let rep: PushReport = match decoded(&v) {
                    Ok(x) => x,
                    Err(e) => {
                        self.set_status(Level::Error, e);
                        return;
                    }
                };
                job.done = rep.results.len();
                let ok = rep.all_ok();
                let text = format!(
                    "{}: {}/{} ok",
                    job.what,
                    rep.results
                        .iter()
                        .filter(|r| matches!(r.outcome, Outcome::Committed | Outcome::Applied))
                        .count(),
                    rep.results.len()
                );
                job.report = Some(rep);
                self.set_status(if ok { Level::Ok } else { Level::Warn }, text);
            }
            Err(e) => {
                let text = format!("{}: {}", job.what, e.message);
                job.error = Some(e.message);
                self.set_status(Level::Error, text);
            }
        }
    }
}
