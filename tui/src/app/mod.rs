//! The whole console: [`App`] joins the [`State`] the station feeds and the [`View`] on
//! screen with what this console does itself. Sans-IO: each entry point (`on_action`,
//! `on_station`, `on_tick`, `on_pad`, `on_drive`) takes the time (`now_ms`, the console's own
//! monotonic milliseconds) and returns the [`Request`]s to send.
//!
//! This file holds [`App`], the entry points (each hands its input to the file of its
//! concern), the status line and the queries the drawing reads. One file per concern:
//! - `selection.rs`: the selected blimp (moving, typing its number, keeping it across
//!   snapshots) and the series fetched for it;
//! - `screen.rs`: help, the pane, the swarm's order, filters and layout;
//! - `plot.rs`: the fields the focus chart plots, remembered in the prefs file;
//! - `links.rs`: what the station's links can do (transmit, confirm, read back, replay);
//! - `manual.rs`: this console's Manual control of a blimp: take, drive (keys, pad, the
//!   repeated input), release, autonomy, quitting while holding one;
//! - `commands.rs`: stop one blimp, land all;
//! - `estop.rs`: e-stop all and its release;
//! - `params.rs`: the parameters pane: its rows, staged edits, checking typed values,
//!   fetching the table and the values;
//! - `push.rs`: writing parameters: the commit of staged values, profile pushes to the
//!   marked blimps, their progress and reports;
//! - `replay.rs`: the replay controls (pause, speed, seek);
//! - `events.rs`: the event log fetched on connecting;
//! - `modals.rs`: the keys while a popup is open, each to its popup's concern.

use std::collections::{BTreeMap, BTreeSet};

use mochi_api::codes;
use mochi_api::types::{BlimpView, CommandResult};
use serde_json::Value;

use crate::gamepad::{Drive, Pad, PadMsg, PadNotice};
use crate::request::{CallError, Request};
pub use crate::state::{ConnState, State, StationMsg};
pub use crate::view::{Action, Layout, Level, Modal, Pane, STATUS_MS, Status, View};

mod commands;
mod estop;
mod events;
mod links;
mod manual;
mod modals;
mod params;
mod plot;
mod push;
mod replay;
mod screen;
mod selection;

pub use links::link_limits;
pub use manual::{INPUT_REPEAT_MS, Manual, Steps, wrap_pi};
pub use params::{ParamRow, validate, value_text};
pub use push::PushJob;
pub use replay::{ReplayControl, SEEK_STEP_MS, SPEEDS, next_speed};

/// The action acts on the selected blimp (its mode, its setpoints, its mark, its
/// parameters), so it must wait while a blimp number is being typed.
fn acts_on_selected(a: Action) -> bool {
    matches!(
        a,
        Action::TakeManual
            | Action::Autonomy
            | Action::Stop
            | Action::Height(_)
            | Action::Yaw(_)
            | Action::Thrust(_)
            | Action::ZeroThrust
            | Action::Mark
            | Action::Push
            | Action::ParamUnstage
            | Action::ParamCommit
            | Action::ParamRefresh
    )
}

/// The whole console: the [`State`] the station feeds, the [`View`] on screen, and what
/// this console is doing itself (its Manual control, staged values, marks, a push, the
/// replay controls).
#[derive(Debug, Clone)]
pub struct App {
    /// What the station said.
    pub state: State,
    /// What is on screen.
    pub view: View,
    /// Staged edits (name → value), for the selected blimp.
    pub staged: BTreeMap<String, Value>,
    /// Blimps marked for a push (MACs).
    pub marked: BTreeSet<String>,
    /// Current or last push.
    pub push: Option<PushJob>,
    /// E-stop requested and not answered yet.
    pub estop_pending: bool,
    /// This console's Manual control of a blimp.
    pub manual: Option<Manual>,
    /// Driving steps.
    pub steps: Steps,
    /// Replay controls.
    pub replay: ReplayControl,
    /// The gamepad's notice and tuning.
    pub gamepad: crate::gamepad::PadView,
    /// Set when the console should exit.
    pub quit: bool,
    /// Folder offered for profile files.
    pub profile_dir: String,
    /// Console time of the last update, ms.
    pub now_ms: u64,
    /// Where the plot picks are remembered (none: not remembered).
    pub prefs: Option<crate::prefs::Store>,
}

impl Default for App {
    fn default() -> Self {
        App::new()
    }
}

impl App {
    /// An empty console, not yet connected.
    pub fn new() -> App {
        App {
            state: State::default(),
            view: View::default(),
            staged: BTreeMap::new(),
            marked: BTreeSet::new(),
            push: None,
            estop_pending: false,
            manual: None,
            steps: Steps::default(),
            replay: ReplayControl::default(),
            gamepad: crate::gamepad::PadView::default(),
            quit: false,
            profile_dir: "config/params/".into(),
            now_ms: 0,
            prefs: None,
        }
    }

    // ---- queries -----------------------------------------------------------------------

    /// The selected blimp, if any.
    pub fn selected_blimp(&self) -> Option<&BlimpView> {
        self.state.snapshot.blimps.get(self.view.selected)
    }

    /// The blimp number being typed (1-based row number), before `Enter` selects it.
    pub fn pending_number(&self) -> Option<usize> {
        if self.view.digits.is_empty() {
            return None;
        }
        Some(self.view.digits.parse().unwrap_or(0))
    }

    /// The row the number being typed points at (0-based), when there is such a row.
    pub fn pending_row(&self) -> Option<usize> {
        self.pending_number()
            .filter(|n| (1..=self.state.snapshot.blimps.len()).contains(n))
            .map(|n| n - 1)
    }

    /// This console's name as the station knows it.
    pub fn me(&self) -> Option<&str> {
        self.state
            .info
            .as_ref()
            .map(|i| i.client.as_str())
            .filter(|c| !c.is_empty())
    }

    /// The lease on `b` is this console's.
    pub fn lease_is_mine(&self, b: &BlimpView) -> bool {
        match (&b.lease, self.me()) {
            (Some(l), Some(me)) => l.holder == me,
            (Some(_), None) => self.manual.as_ref().is_some_and(|m| m.mac == b.mac),
            _ => false,
        }
    }

    /// The label of the blimp with this MAC (the MAC when the snapshot does not have it).
    fn label_of(&self, mac: &str) -> String {
        self.state
            .snapshot
            .blimps
            .iter()
            .find(|b| b.mac == mac)
            .map(|b| b.label().to_string())
            .unwrap_or_else(|| mac.to_string())
    }

    // ---- the status line ---------------------------------------------------------------

    fn set_status(&mut self, level: Level, text: impl Into<String>) {
        self.view.status = Some(Status {
            text: text.into(),
            level,
            at_ms: self.now_ms,
        });
    }

    /// An answer as its type, or `None` with the reason on the status line.
    fn answer<T: serde::de::DeserializeOwned>(&mut self, v: &Value) -> Option<T> {
        decoded(v)
            .map_err(|e| self.set_status(Level::Error, e))
            .ok()
    }

    /// The status line, if still fresh.
    pub fn current_status(&self) -> Option<&Status> {
        self.view.current_status(self.now_ms)
    }

    /// Say how a command to one blimp went (`confirmable`: its link confirms).
    fn command_status(
        &mut self,
        label: &str,
        what: &str,
        confirmable: bool,
        r: Result<Value, CallError>,
    ) {
        match r {
            Ok(v) => {
                // `blimp.set_mode` and `blimp.stop` answer a list (one blimp here).
                let c: CommandResult = match decoded::<CommandResult>(&v).or_else(|_| {
                    decoded::<Vec<CommandResult>>(&v)?
                        .into_iter()
                        .next()
                        .ok_or_else(|| "the station answered no result".to_string())
                }) {
                    Ok(x) => x,
                    Err(e) => {
                        self.set_status(Level::Error, e);
                        return;
                    }
                };
                if !c.confirmed && !confirmable {
                    // Nothing more can be known: say it was sent, not that it failed.
                    self.set_status(
                        Level::Info,
                        format!("{label}: {what} sent; this link cannot confirm"),
                    );
                } else if c.confirmed {
                    self.set_status(
                        Level::Ok,
                        format!(
                            "{label}: {what} confirmed by the blimp in {} ms",
                            c.elapsed_ms
                        ),
                    );
                } else {
                    self.set_status(
                        Level::Warn,
                        format!(
                            "{label}: {what} NOT confirmed{}",
                            c.detail.map(|d| format!(" ({d})")).unwrap_or_default()
                        ),
                    );
                }
            }
            Err(e) => {
                let text = match &e.holder {
                    Some(h) => format!("{label}: {what} refused: held in Manual by {h}"),
                    None => format!("{label}: {what} failed: {}", e.message),
                };
                self.set_status(Level::Warn, text);
            }
        }
    }

    /// An answer its concern does not read further: a failure goes on the status line, a
    /// value is dropped.
    fn other_answer(&mut self, req: &Request, result: Result<Value, CallError>) -> Vec<Request> {
        if let Err(e) = result {
            let what = req.method();
            let text = if e.code == Some(codes::UNSUPPORTED) {
                format!("{what}: unavailable ({})", e.message)
            } else {
                format!("{what}: {}", e.message)
            };
            self.set_status(Level::Warn, text);
        }
        Vec::new()
    }

    // ---- actions -----------------------------------------------------------------------

    /// Apply an operator action; returns the requests to send.
    pub fn on_action(&mut self, action: Action, now_ms: u64) -> Vec<Request> {
        self.now_ms = now_ms;
        if let Some(m) = self.view.modal.clone() {
            return self.modal_action(m, action);
        }
        // A blimp number is being typed: a key that acts on one blimp would act on the one
        // selected before, not on the number on screen, so it does nothing but say so.
        let action = match (self.pending_number(), action) {
            (Some(_), Action::ParamEdit) => Action::SelectTyped,
            (Some(n), a) if acts_on_selected(a) => {
                self.set_status(
                    Level::Warn,
                    format!("press Enter to select #{n} first, Esc to cancel"),
                );
                return Vec::new();
            }
            (Some(_), Action::SelectNext | Action::SelectPrev) => {
                self.view.digits.clear();
                action
            }
            (_, a) => a,
        };
        match action {
            // Keys that mean something in a popup only.
            Action::Confirm
            | Action::Input(_)
            | Action::InputBackspace
            | Action::FieldMove(_)
            | Action::FieldToggle => Vec::new(),
            // screen.rs
            Action::Help => self.open_help(),
            Action::SwitchPane => self.switch_pane(),
            Action::Sort => self.next_sort(),
            Action::AttentionOnly => self.toggle_attention_only(),
            Action::ModeFilter => self.next_mode_filter(),
            Action::NameFilter => self.open_name_filter(),
            Action::Layout => self.toggle_layout(),
            // plot.rs
            Action::Fields => self.open_fields(),
            // selection.rs
            Action::Cancel => self.cancel_number(),
            Action::SelectNext => self.select_step(1),
            Action::SelectPrev => self.select_step(-1),
            Action::Digit(d) => self.type_digit(d),
            Action::SelectTyped => self.select_typed(),
            // manual.rs
            Action::Quit => self.ask_quit(),
            Action::TakeManual => self.take_manual(),
            Action::Autonomy => self.autonomy(),
            Action::Height(k) => self.step_height(k),
            Action::Yaw(k) => self.step_yaw(k),
            Action::Thrust(k) => self.step_thrust(k),
            Action::ZeroThrust => self.zero_thrust(),
            // commands.rs
            Action::Stop => self.stop(),
            Action::LandAll => self.land_all(),
            // estop.rs
            Action::EstopAll => self.estop(),
            Action::EstopRelease => self.ask_estop_release(),
            // params.rs
            Action::ParamNext => self.param_next(),
            Action::ParamPrev => self.param_prev(),
            Action::ParamEdit => self.edit_param(),
            Action::ParamUnstage => self.unstage_param(),
            Action::ParamRefresh => self.refresh_params(),
            // push.rs
            Action::Mark => self.toggle_mark(),
            Action::ParamCommit => self.ask_commit(),
            Action::Push => self.ask_push_path(),
            // replay.rs
            Action::ReplayPause => self.toggle_replay_pause(),
            Action::ReplaySpeed(d) => self.step_replay_speed(d),
            Action::ReplaySeek(d) => self.replay_seek(d),
        }
    }

    // ---- station messages --------------------------------------------------------------

    /// Apply what the station sent; returns follow-up requests.
    pub fn on_station(&mut self, msg: StationMsg, now_ms: u64) -> Vec<Request> {
        self.now_ms = now_ms;
        self.state.apply(&msg);
        match msg {
            StationMsg::Conn(ConnState::Connected) => self.on_connected(),
            StationMsg::Conn(_) | StationMsg::Info(_) | StationMsg::Event(_) => Vec::new(),
            StationMsg::Snapshot(_) => {
                let out = self.follow_selection();
                self.notice_lease_end();
                out
            }
            StationMsg::Progress(p) => {
                self.push_progress(&p);
                Vec::new()
            }
            StationMsg::Reply { req, result } => self.on_reply(req, result),
        }
    }

    /// A fresh connection: reload what depends on it. A lease does not survive a
    /// disconnection (the station ends it), so Manual is over.
    fn on_connected(&mut self) -> Vec<Request> {
        self.end_manual_on_disconnection();
        let mut out = self.events_needed();
        out.extend(self.series_needed());
        if self.view.pane == Pane::Params {
            self.state.expect_params();
            out.extend(self.params_needed());
        }
        out
    }

    /// An answer to a request, read by the concern that sent it.
    fn on_reply(&mut self, req: Request, result: Result<Value, CallError>) -> Vec<Request> {
        match &req {
            Request::TakeManual { .. }
            | Request::ManualInput(_)
            | Request::Release { .. }
            | Request::SetMode { .. } => self.on_manual_reply(req, result),
            Request::Stop { .. } | Request::LandAll => self.on_command_reply(req, result),
            Request::EstopAll | Request::EstopRelease => self.on_estop_reply(req, result),
            Request::ParamList | Request::ParamGet { .. } => self.on_params_reply(req, result),
            Request::ParamSet { .. } | Request::ParamPush { .. } => self.on_push_reply(req, result),
            Request::Series { .. } => self.on_series_reply(req, result),
            Request::Events { .. } => self.on_events_reply(req, result),
            Request::ReplayPause { .. }
            | Request::ReplaySpeed { .. }
            | Request::ReplaySeek { .. } => self.on_replay_reply(req, result),
        }
    }

    // ---- time and the gamepad ----------------------------------------------------------

    /// Time passed: repeats the Manual input so its age stays low while this console lives.
    pub fn on_tick(&mut self, now_ms: u64) -> Vec<Request> {
        self.now_ms = now_ms;
        self.repeat_input()
    }

    /// Feed one backend message to the console: a state drives the held blimp and fires the
    /// actions of pressed buttons; an unplug zeroes the drive (thrust and reel off, setpoints
    /// held: what the blimp does itself when its lease lapses) so a lost pad never leaves a
    /// blimp under thrust; every notice goes on screen. `dt_s` is the time since the last state.
    pub fn on_pad(&mut self, pad: &mut Pad, msg: PadMsg, dt_s: f32, now_ms: u64) -> Vec<Request> {
        let mut out = Vec::new();
        match msg {
            PadMsg::State(s) => {
                let (drive, actions) = pad.update(&s, dt_s, self.manual.is_some());
                for a in actions {
                    out.extend(self.on_action(a, now_ms));
                }
                out.extend(self.on_drive(drive, now_ms));
            }
            PadMsg::Notice(n) => {
                match &n {
                    PadNotice::Unplugged { .. } => {
                        out.extend(self.on_drive(Drive::default(), now_ms))
                    }
                    PadNotice::Connected { .. } => pad.hold_all(),
                    _ => {}
                }
                self.gamepad.notice = Some(n);
            }
        }
        out
    }

    /// Apply a continuous gamepad drive (setpoint deltas and thrust), when holding a blimp.
    pub fn on_drive(&mut self, d: Drive, now_ms: u64) -> Vec<Request> {
        self.now_ms = now_ms;
        self.drive_by(d)
    }
}

/// An answer the connection decoded already (`Request::call`), as its type; an error text
/// when it does not fit (a console bug: shown, never replaced by a default).
fn decoded<T: serde::de::DeserializeOwned>(v: &Value) -> Result<T, String> {
    serde_json::from_value(v.clone()).map_err(|e| format!("the console cannot read an answer: {e}"))
}
