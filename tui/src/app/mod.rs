//! The console's State (what the station said), View (selection, pane, modal) and the manual
//! session, with the sans-IO logic that turns actions and station messages into requests.
//! Time is a parameter (`now_ms`, the console's own monotonic milliseconds).

use std::collections::{BTreeMap, BTreeSet};

use mochi_api::ParamKind;
use mochi_api::codes;
use mochi_api::methods::ManualInputParams;
use mochi_api::types::*;
use serde_json::Value;

use crate::gamepad::{Drive, Pad, PadMsg, PadNotice};
use crate::request::{CallError, Request};
pub use crate::state::{ConnState, State, StationMsg};
pub use crate::view::{Action, Layout, Level, Modal, Pane, STATUS_MS, Status, View};

/// While holding a blimp the console repeats its latest input this often.
pub const INPUT_REPEAT_MS: u64 = 250;

/// Keyboard driving steps (each key press moves a setpoint by one step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Steps {
    /// Height step, m.
    pub height: f32,
    /// Yaw step, rad.
    pub yaw: f32,
    /// Thrust step (of -1…1).
    pub thrust: f32,
}

impl Default for Steps {
    fn default() -> Self {
        Steps {
            height: 0.1,
            yaw: 10f32.to_radians(),
            thrust: 0.1,
        }
    }
}

/// This console's Manual session on one blimp.
#[derive(Debug, Clone, PartialEq)]
pub struct Manual {
    /// Blimp MAC.
    pub mac: String,
    /// Blimp label.
    pub label: String,
    /// Height setpoint, m.
    pub height: f32,
    /// Yaw setpoint, rad.
    pub yaw: f32,
    /// Forward thrust, -1…1.
    pub forward: f32,
    /// Auxiliary (reel), -1…1.
    pub aux: f32,
    /// `manual.take` answered (true: the blimp confirmed).
    pub granted: bool,
    /// A snapshot has shown this console's lease on the blimp.
    pub seen: bool,
    /// Last input sent, console ms.
    pub sent_ms: u64,
}

impl Manual {
    /// The input to send.
    pub fn input(&self) -> ManualInputParams {
        ManualInputParams {
            blimp: self.mac.clone(),
            height: self.height,
            yaw: self.yaw,
            forward: self.forward,
            aux: self.aux,
        }
    }
}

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

/// The replay controls as this console last asked them (what `p` and `[ ]` start from when
/// the station reports no replay status).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayControl {
    /// Paused.
    pub paused: bool,
    /// Speed factor.
    pub speed: f32,
}

impl Default for ReplayControl {
    fn default() -> Self {
        ReplayControl {
            paused: false,
            speed: 1.0,
        }
    }
}

/// Replay speeds `[`/`]` step through (the station takes 0.1…64).
pub const SPEEDS: &[f32] = &[0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0];

/// How far `{`/`}` seek, ms.
pub const SEEK_STEP_MS: u64 = 10_000;

/// The speed `d` steps faster (`d > 0`) or slower than `speed` in [`SPEEDS`]; a speed
/// between two steps moves to the neighbouring step in that direction.
pub fn next_speed(speed: f32, d: i8) -> f32 {
    let last = SPEEDS.len() - 1;
    let i = if d > 0 {
        // The last step not faster than `speed`, then up.
        SPEEDS.iter().rposition(|s| *s <= speed + 1e-4).unwrap_or(0)
    } else {
        // The first step not slower than `speed`, then down.
        SPEEDS
            .iter()
            .position(|s| *s >= speed - 1e-4)
            .unwrap_or(last)
    };
    let j = (i as isize + isize::from(d)).clamp(0, last as isize) as usize;
    SPEEDS[j]
}

/// What a link cannot do that an operator would expect (for a link that can transmit; a
/// replay's limits are shown by its timeline bar). Short phrases, most important first.
pub fn link_limits(c: &Capabilities) -> Vec<String> {
    let mut v = Vec::new();
    if !c.transmit {
        return v;
    }
    if !c.leases {
        v.push("no lease".to_string());
    }
    if !c.confirmations {
        v.push("no confirmations".to_string());
    }
    let slots = match c.telemetry_slots {
        Some(1) => Some("one telemetry slot".to_string()),
        Some(n) => Some(format!("{n} telemetry slots")),
        None => None,
    };
    let hz = c.max_telemetry_hz.map(|h| format!("≤ {h:.0} Hz"));
    match (slots, hz) {
        (Some(s), Some(h)) => v.push(format!("{s} {h}")),
        (Some(s), None) => v.push(s),
        (None, Some(h)) => v.push(format!("telemetry {h}")),
        (None, None) => {}
    }
    if !c.read_back {
        v.push("no parameter read-back".to_string());
    }
    v
}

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
/// this console is doing itself (its Manual session, staged values, marks, a push, the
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
    /// This console's Manual session.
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

    /// The station's link can transmit (false for a replay).
    pub fn can_transmit(&self) -> bool {
        self.state.snapshot.links.is_empty()
            || self
                .state
                .snapshot
                .links
                .iter()
                .any(|l| l.capabilities.transmit)
    }

    /// The station serves a replay (it reports a replay clock, or its only links are ones
    /// that can seek and cannot transmit).
    pub fn is_replay(&self) -> bool {
        self.state.snapshot.replay.is_some()
            || (!self.state.snapshot.links.is_empty()
                && self
                    .state
                    .snapshot
                    .links
                    .iter()
                    .all(|l| !l.capabilities.transmit)
                && self
                    .state
                    .snapshot
                    .links
                    .iter()
                    .any(|l| l.capabilities.seek))
    }

    /// The replay's clock, when the station reports one.
    pub fn replay_status(&self) -> Option<&ReplayStatus> {
        self.state.snapshot.replay.as_ref()
    }

    /// The capabilities of the link `b` is reached through: its own link, or the only link.
    pub fn caps_of(&self, b: &BlimpView) -> Option<Capabilities> {
        let links = &self.state.snapshot.links;
        match b.link_index {
            Some(i) => links.get(i).map(|l| l.capabilities),
            None if links.len() == 1 => Some(links[0].capabilities),
            None => None,
        }
    }

    /// What `b`'s link cannot do ([`link_limits`]); empty when it can do everything or the
    /// link is unknown.
    pub fn limits_of(&self, b: &BlimpView) -> Vec<String> {
        self.caps_of(b).map(|c| link_limits(&c)).unwrap_or_default()
    }

    /// `b`'s link confirms what it sends (a link the console does not know is assumed to; a
    /// replay sends nothing, so this is about live links that transmit without confirming).
    pub fn confirms(&self, b: &BlimpView) -> bool {
        self.caps_of(b)
            .is_none_or(|c| !c.transmit || c.confirmations)
    }

    /// `b`'s parameter values can be read back: its link can transmit and read back.
    pub fn can_read_params(&self, b: &BlimpView) -> bool {
        self.caps_of(b).is_none_or(|c| c.transmit && c.read_back)
    }

    fn set_status(&mut self, level: Level, text: impl Into<String>) {
        self.view.status = Some(Status {
            text: text.into(),
            level,
            at_ms: self.now_ms,
        });
    }

    /// The status line, if still fresh.
    pub fn current_status(&self) -> Option<&Status> {
        self.view.current_status(self.now_ms)
    }

    fn unavailable(&mut self, what: &str) -> Vec<Request> {
        self.set_status(
            Level::Warn,
            format!("{what}: unavailable, this link cannot transmit (replay)"),
        );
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
            Action::Quit => {
                if let Some(m) = &self.manual {
                    self.view.modal = Some(Modal::ConfirmQuit {
                        label: m.label.clone(),
                    });
                } else {
                    self.quit = true;
                }
                Vec::new()
            }
            Action::Help => {
                self.view.modal = Some(Modal::Help);
                Vec::new()
            }
            Action::Cancel => {
                self.view.digits.clear();
                Vec::new()
            }
            Action::Confirm | Action::Input(_) | Action::InputBackspace => Vec::new(),
            Action::SwitchPane => {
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
            Action::SelectNext => self.select_step(1),
            Action::SelectPrev => self.select_step(-1),
            Action::Digit(d) => {
                if self.view.digits.len() < 4 {
                    self.view.digits.push(char::from(b'0' + d));
                }
                // Whatever the status line said was about the selection before this number.
                self.view.status = None;
                Vec::new()
            }
            Action::SelectTyped => {
                let n: usize = self.view.digits.parse().unwrap_or(0);
                self.view.digits.clear();
                if n >= 1 && n <= self.state.snapshot.blimps.len() {
                    self.select(n - 1)
                } else {
                    self.set_status(Level::Warn, format!("no blimp number {n}"));
                    Vec::new()
                }
            }
            Action::TakeManual => self.take_manual(),
            Action::Autonomy => self.autonomy(),
            Action::Stop => {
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
            Action::LandAll => {
                if !self.can_transmit() {
                    return self.unavailable("land all");
                }
                self.set_status(Level::Info, "landing all…");
                vec![Request::LandAll]
            }
            Action::EstopAll => self.estop(),
            Action::EstopRelease => {
                if !self.can_transmit() {
                    return self.unavailable("e-stop release");
                }
                self.view.modal = Some(Modal::ConfirmEstopRelease);
                Vec::new()
            }
            Action::Height(k) => self.drive(|m, s| m.height += f32::from(k) * s.height),
            Action::Yaw(k) => self.drive(|m, s| m.yaw = wrap_pi(m.yaw + f32::from(k) * s.yaw)),
            Action::Thrust(k) => self.drive(|m, s| {
                m.forward = round2((m.forward + f32::from(k) * s.thrust).clamp(-1.0, 1.0))
            }),
            Action::ZeroThrust => self.drive(|m, _| m.forward = 0.0),
            Action::Mark => {
                if let Some(b) = self.selected_blimp() {
                    let mac = b.mac.clone();
                    if !self.marked.remove(&mac) {
                        self.marked.insert(mac);
                    }
                }
                Vec::new()
            }
            Action::ParamNext => {
                let n = self.param_rows().len();
                if n > 0 {
                    self.view.param_cursor = (self.view.param_cursor + 1).min(n - 1);
                }
                Vec::new()
            }
            Action::ParamPrev => {
                self.view.param_cursor = self.view.param_cursor.saturating_sub(1);
                Vec::new()
            }
            Action::ParamEdit => {
                if !self.can_transmit() {
                    return self.unavailable("editing a parameter");
                }
                if let Some(row) = self.param_rows().get(self.view.param_cursor) {
                    let buffer = row.shown().map(value_text).unwrap_or_default();
                    self.view.modal = Some(Modal::EditParam {
                        name: row.name.clone(),
                        buffer,
                        error: None,
                    });
                }
                Vec::new()
            }
            Action::ParamUnstage => {
                if let Some(row) = self.param_rows().get(self.view.param_cursor) {
                    let name = row.name.clone();
                    self.staged.remove(&name);
                }
                Vec::new()
            }
            Action::ParamCommit => {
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
            Action::ParamRefresh => {
                self.state.expect_params();
                self.params_needed()
            }
            Action::Push => {
                if !self.can_transmit() {
                    return self.unavailable("push");
                }
                self.view.modal = Some(Modal::PushPath {
                    buffer: self.profile_dir.clone(),
                    error: None,
                });
                Vec::new()
            }
            Action::ReplayPause => {
                if !self.is_replay() {
                    self.set_status(Level::Warn, "p pauses a replay; this is a live link");
                    return Vec::new();
                }
                let paused = !self
                    .replay_status()
                    .map(|r| r.paused)
                    .unwrap_or(self.replay.paused);
                self.replay.paused = paused;
                if let Some(r) = self.state.snapshot.replay.as_mut() {
                    r.paused = paused;
                }
                vec![Request::ReplayPause { paused }]
            }
            Action::ReplaySpeed(d) => {
                if !self.is_replay() {
                    self.set_status(
                        Level::Warn,
                        "[ ] change a replay's speed; this is a live link",
                    );
                    return Vec::new();
                }
                let now = self
                    .replay_status()
                    .map(|r| r.speed)
                    .unwrap_or(self.replay.speed);
                let speed = next_speed(now, d);
                self.replay.speed = speed;
                if let Some(r) = self.state.snapshot.replay.as_mut() {
                    r.speed = speed;
                }
                vec![Request::ReplaySpeed { speed }]
            }
            Action::Sort => {
                self.view.sort = self.view.sort.next();
                self.set_status(Level::Info, format!("sorted by {}", self.view.sort.name()));
                Vec::new()
            }
            Action::AttentionOnly => {
                self.view.attention_only = !self.view.attention_only;
                self.filter_changed()
            }
            Action::ModeFilter => {
                self.view.mode_filter = self.view.mode_filter.next();
                self.filter_changed()
            }
            Action::NameFilter => {
                self.view.modal = Some(Modal::NameFilter {
                    buffer: self.view.name_filter.clone(),
                });
                Vec::new()
            }
            Action::Fields => {
                self.view.modal = Some(Modal::Fields { cursor: 0 });
                Vec::new()
            }
            Action::FieldMove(_) | Action::FieldToggle => Vec::new(),
            Action::Layout => {
                self.view.layout = match self.view.layout {
                    Layout::Table => Layout::Grid,
                    Layout::Grid => Layout::Table,
                };
                Vec::new()
            }
            Action::ReplaySeek(d) => {
                if !self.is_replay() {
                    self.set_status(Level::Warn, "{ } seek in a replay; this is a live link");
                    return Vec::new();
                }
                // Relative to where the replay stands, within the recording.
                let (pos, end) = match self.replay_status() {
                    Some(r) => (r.position_ms, Some(r.duration_ms)),
                    None => (self.state.snapshot.t_ms, None),
                };
                let t = if d < 0 {
                    pos.saturating_sub(SEEK_STEP_MS * u64::from(d.unsigned_abs()))
                } else {
                    let t = pos.saturating_add(SEEK_STEP_MS * d as u64);
                    end.map_or(t, |e| t.min(e))
                };
                vec![Request::ReplaySeek { t_ms: t }]
            }
        }
    }

    fn modal_action(&mut self, modal: Modal, action: Action) -> Vec<Request> {
        match (modal, action) {
            (_, Action::Quit) if self.manual.is_none() => {
                self.quit = true;
                Vec::new()
            }
            (Modal::EstopGrid | Modal::Help | Modal::PushResults, Action::EstopAll) => self.estop(),
            (Modal::EstopGrid, Action::EstopRelease) => {
                self.view.modal = Some(Modal::ConfirmEstopRelease);
                Vec::new()
            }
            (Modal::Fields { cursor }, Action::FieldMove(d)) => {
                let n = SeriesField::KNOWN.len();
                let cursor = (cursor + n).saturating_add_signed(isize::from(d)) % n;
                self.view.modal = Some(Modal::Fields { cursor });
                Vec::new()
            }
            (Modal::Fields { cursor }, Action::FieldToggle) => {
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
            (Modal::NameFilter { .. }, Action::Cancel) => {
                self.view.modal = None;
                self.view.name_filter.clear();
                self.filter_changed()
            }
            (Modal::NameFilter { mut buffer }, Action::Input(c)) => {
                buffer.push(c);
                self.view.name_filter = buffer.clone();
                self.view.modal = Some(Modal::NameFilter { buffer });
                self.filter_changed()
            }
            (Modal::NameFilter { mut buffer }, Action::InputBackspace) => {
                buffer.pop();
                self.view.name_filter = buffer.clone();
                self.view.modal = Some(Modal::NameFilter { buffer });
                self.filter_changed()
            }
            (Modal::NameFilter { .. }, Action::Confirm) => {
                self.view.modal = None;
                Vec::new()
            }
            (_, Action::Cancel) => {
                self.view.modal = None;
                Vec::new()
            }
            (Modal::ConfirmQuit { .. }, Action::Confirm) => {
                self.view.modal = None;
                self.quit = true;
                match self.manual.take() {
                    Some(m) => vec![Request::Release {
                        blimp: m.mac,
                        mode: mochi_api::Mode::Auto,
                    }],
                    None => Vec::new(),
                }
            }
            (Modal::ConfirmEstopRelease, Action::Confirm) => {
                self.view.modal = None;
                self.set_status(Level::Info, "releasing the e-stop…");
                vec![Request::EstopRelease]
            }
            (Modal::ConfirmCommit, Action::Confirm) => {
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
            (
                Modal::EditParam {
                    name, mut buffer, ..
                },
                Action::Input(c),
            ) => {
                buffer.push(c);
                self.view.modal = Some(Modal::EditParam {
                    name,
                    buffer,
                    error: None,
                });
                Vec::new()
            }
            (
                Modal::EditParam {
                    name, mut buffer, ..
                },
                Action::InputBackspace,
            ) => {
                buffer.pop();
                self.view.modal = Some(Modal::EditParam {
                    name,
                    buffer,
                    error: None,
                });
                Vec::new()
            }
            (Modal::EditParam { name, buffer, .. }, Action::Confirm) => {
                let info = self.state.param_info.iter().find(|p| p.name == name);
                match info.map(|i| validate(i, &buffer)) {
                    Some(Ok(v)) => {
                        self.set_status(
                            Level::Info,
                            format!("{name} = {} staged; c commits", value_text(&v)),
                        );
                        self.staged.insert(name, v);
                        self.view.modal = None;
                    }
                    Some(Err(e)) => {
                        self.view.modal = Some(Modal::EditParam {
                            name,
                            buffer,
                            error: Some(e),
                        })
                    }
                    None => {
                        self.view.modal = Some(Modal::EditParam {
                            name,
                            buffer,
                            error: Some("unknown parameter (table not loaded)".into()),
                        })
                    }
                }
                Vec::new()
            }
            (Modal::PushPath { mut buffer, .. }, Action::Input(c)) => {
                buffer.push(c);
                self.view.modal = Some(Modal::PushPath {
                    buffer,
                    error: None,
                });
                Vec::new()
            }
            (Modal::PushPath { mut buffer, .. }, Action::InputBackspace) => {
                buffer.pop();
                self.view.modal = Some(Modal::PushPath {
                    buffer,
                    error: None,
                });
                Vec::new()
            }
            (Modal::PushPath { buffer, .. }, Action::Confirm) => {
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
            (m, _) => {
                self.view.modal = Some(m);
                Vec::new()
            }
        }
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

    /// Move the selection `d` rows down the swarm as shown (sorted and filtered); from a
    /// blimp the filter hides, to the first one shown.
    fn select_step(&mut self, d: isize) -> Vec<Request> {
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

    fn select(&mut self, i: usize) -> Vec<Request> {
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

    fn series_needed(&mut self) -> Vec<Request> {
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

    fn params_needed(&mut self) -> Vec<Request> {
        let mut out = Vec::new();
        if self.state.param_info.is_empty() {
            out.push(Request::ParamList);
        }
        // A link without read-back (the original transceiver, a replay) has no values to show:
        // the pane says so instead of asking.
        if let Some(b) = self.selected_blimp()
            && self.can_read_params(b)
            && self.state.params.as_ref().is_none_or(|(m, _)| *m != b.mac)
        {
            out.push(Request::ParamGet {
                blimp: b.mac.clone(),
            });
        }
        out
    }

    fn take_manual(&mut self) -> Vec<Request> {
        if !self.can_transmit() {
            return self.unavailable("Manual");
        }
        let Some(b) = self.selected_blimp() else {
            return Vec::new();
        };
        let (mac, label) = (b.mac.clone(), b.label().to_string());
        let other = b
            .lease
            .as_ref()
            .filter(|_| !self.lease_is_mine(b))
            .map(|l| l.holder.clone());
        let (height, yaw) = b
            .telemetry
            .as_ref()
            .map(|t| (t.height, t.yaw))
            .unwrap_or((0.0, 0.0));
        if let Some(h) = other {
            // Ask anyway: the station decides, and names the holder in its refusal.
            self.set_status(Level::Warn, format!("{label} is held in Manual by {h}"));
        }
        let mut out = Vec::new();
        if let Some(old) = self.manual.take() {
            if old.mac == mac {
                self.manual = Some(old);
                self.set_status(Level::Info, format!("{label}: already in Manual"));
                return Vec::new();
            }
            out.push(Request::Release {
                blimp: old.mac,
                mode: mochi_api::Mode::Auto,
            });
        }
        self.manual = Some(Manual {
            mac: mac.clone(),
            label: label.clone(),
            height: round2(height),
            yaw,
            forward: 0.0,
            aux: 0.0,
            granted: false,
            seen: false,
            sent_ms: self.now_ms,
        });
        self.set_status(Level::Info, format!("taking {label} into Manual…"));
        out.push(Request::TakeManual { blimp: mac });
        out
    }

    fn autonomy(&mut self) -> Vec<Request> {
        if !self.can_transmit() {
            return self.unavailable("autonomy");
        }
        let Some(b) = self.selected_blimp() else {
            return Vec::new();
        };
        let (mac, label) = (b.mac.clone(), b.label().to_string());
        self.set_status(Level::Info, format!("handing {label} back to autonomy…"));
        if self.manual.as_ref().is_some_and(|m| m.mac == mac) {
            self.manual = None;
            vec![Request::Release {
                blimp: mac,
                mode: mochi_api::Mode::Auto,
            }]
        } else {
            vec![Request::SetMode {
                blimp: mac,
                mode: mochi_api::Mode::Auto,
            }]
        }
    }

    fn estop(&mut self) -> Vec<Request> {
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

    fn drive(&mut self, f: impl FnOnce(&mut Manual, &Steps)) -> Vec<Request> {
        let steps = self.steps;
        let now = self.now_ms;
        match self.manual.as_mut() {
            Some(m) => {
                f(m, &steps);
                m.height = round2(m.height);
                m.sent_ms = now;
                vec![Request::ManualInput(m.input())]
            }
            None => {
                let msg = if self.can_transmit() {
                    "not driving: m takes the selected blimp into Manual first"
                } else {
                    "driving: unavailable, this link cannot transmit (replay)"
                };
                self.set_status(Level::Warn, msg);
                Vec::new()
            }
        }
    }

    // ---- station messages --------------------------------------------------------------

    /// Apply what the station sent; returns follow-up requests.
    pub fn on_station(&mut self, msg: StationMsg, now_ms: u64) -> Vec<Request> {
        self.now_ms = now_ms;
        self.state.apply(&msg);
        match msg {
            StationMsg::Conn(c) => {
                if matches!(c, ConnState::Connected) {
                    // Fresh connection: reload what depends on it. A lease does not survive a
                    // disconnection (the station ends it), so the session is over.
                    if let Some(m) = self.manual.take() {
                        self.set_status(
                            Level::Warn,
                            format!("{}: Manual ended by the disconnection", m.label),
                        );
                    }
                    let mut out = vec![Request::Events { since_ms: 0 }];
                    out.extend(self.series_needed());
                    if self.view.pane == Pane::Params {
                        self.state.expect_params();
                        out.extend(self.params_needed());
                    }
                    return out;
                }
                Vec::new()
            }
            StationMsg::Info(_) | StationMsg::Event(_) => Vec::new(),
            StationMsg::Snapshot(_) => self.on_snapshot(),
            StationMsg::Progress(p) => {
                if let Some(job) = self.push.as_mut() {
                    job.stages.insert(p.blimp.clone(), p.stage.clone());
                    job.done = p.done;
                }
                Vec::new()
            }
            StationMsg::Reply { req, result } => self.on_reply(req, result),
        }
    }

    /// After a snapshot: keep the selection on its blimp, notice a lease that ended.
    fn on_snapshot(&mut self) -> Vec<Request> {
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
        // Did our lease end under us (stop, e-stop, land, lapse)? Only once a snapshot has
        // shown it: snapshots and answers travel separately, so one taken just before the
        // lease began may arrive after the grant.
        let mine = self.manual.as_ref().map(|m| {
            self.state
                .snapshot
                .blimps
                .iter()
                .find(|b| b.mac == m.mac)
                .is_some_and(|b| b.lease.is_some() && self.lease_is_mine(b))
        });
        if let (Some(mine), Some(m)) = (mine, self.manual.as_mut()) {
            if mine {
                m.seen = true;
            } else if m.seen {
                let label = m.label.clone();
                self.manual = None;
                self.set_status(
                    Level::Warn,
                    format!("{label}: the station ended this console's Manual lease"),
                );
            }
        }
        out
    }

    fn on_reply(&mut self, req: Request, result: Result<Value, CallError>) -> Vec<Request> {
        match (req, result) {
            (Request::TakeManual { blimp }, Ok(v)) => {
                let r: CommandResult = match decoded(&v) {
                    Ok(x) => x,
                    Err(e) => {
                        self.set_status(Level::Error, e);
                        return Vec::new();
                    }
                };
                if let Some(m) = self.manual.as_mut().filter(|m| m.mac == blimp) {
                    m.granted = true;
                    let label = m.label.clone();
                    let input = m.input();
                    if r.confirmed {
                        self.set_status(
                            Level::Ok,
                            format!(
                                "{label} in Manual, confirmed by the blimp in {} ms",
                                r.elapsed_ms
                            ),
                        );
                    } else if let Some(d) = r.detail.filter(|_| !self.confirms_mac(&blimp)) {
                        // A link without leases or confirmations (the original transceiver).
                        self.set_status(
                            Level::Warn,
                            format!("{label} in Manual: {d}; it has no lease"),
                        );
                    } else {
                        self.set_status(
                            Level::Info,
                            format!("{label}: Manual granted, waiting for the blimp to confirm"),
                        );
                    }
                    return vec![Request::ManualInput(input)];
                }
                Vec::new()
            }
            (Request::TakeManual { blimp }, Err(e)) => {
                if self.manual.as_ref().is_some_and(|m| m.mac == blimp) {
                    self.manual = None;
                }
                let label = self.label_of(&blimp);
                let text = match (&e.holder, e.code) {
                    (Some(h), _) => format!("{label} is held in Manual by {h}: not taken"),
                    (None, Some(codes::UNSUPPORTED)) => {
                        format!("Manual: unavailable ({})", e.message)
                    }
                    _ => format!("{label}: Manual refused: {}", e.message),
                };
                self.set_status(Level::Warn, text);
                Vec::new()
            }
            (Request::ManualInput(p), Err(e)) => {
                if self.manual.as_ref().is_some_and(|m| m.mac == p.blimp) {
                    if matches!(e.code, Some(codes::NOT_HOLDER) | Some(codes::LEASE_HELD)) {
                        self.manual = None;
                    }
                    self.set_status(Level::Warn, format!("input refused: {}", e.message));
                }
                Vec::new()
            }
            (Request::ManualInput(_), Ok(_)) => Vec::new(),
            (Request::Release { blimp, mode } | Request::SetMode { blimp, mode }, r) => {
                let label = self.label_of(&blimp);
                let sure = self.confirms_mac(&blimp);
                self.command_status(&label, &format!("mode {mode}"), sure, r);
                Vec::new()
            }
            (Request::Stop { blimp }, r) => {
                let label = self.label_of(&blimp);
                let sure = self.confirms_mac(&blimp);
                self.command_status(&label, "stop", sure, r);
                Vec::new()
            }
            (Request::LandAll, Ok(v)) => {
                let rs: Vec<CommandResult> = match decoded(&v) {
                    Ok(x) => x,
                    Err(e) => {
                        self.set_status(Level::Error, e);
                        return Vec::new();
                    }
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
            (Request::EstopAll, Ok(v)) => {
                self.estop_pending = false;
                let r: EstopReport = match decoded(&v) {
                    Ok(x) => x,
                    Err(e) => {
                        self.set_status(Level::Error, e);
                        return Vec::new();
                    }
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
                        let rs: Vec<CommandResult> = match decoded(&v) {
                            Ok(x) => x,
                            Err(e) => {
                                self.set_status(Level::Error, e);
                                return Vec::new();
                            }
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
            (Request::ParamList, Ok(v)) => {
                match decoded(&v) {
                    Ok(x) => self.state.param_info = x,
                    Err(e) => self.set_status(Level::Error, e),
                }
                Vec::new()
            }
            (Request::ParamGet { blimp }, Ok(v)) => {
                let mut list: Vec<BlimpParams> = match decoded(&v) {
                    Ok(x) => x,
                    Err(e) => {
                        self.set_status(Level::Error, e);
                        return Vec::new();
                    }
                };
                if self.view.selected_mac.as_deref() == Some(blimp.as_str()) && !list.is_empty() {
                    self.state.params = Some((blimp, list.remove(0)));
                }
                Vec::new()
            }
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
            (Request::Series { blimp, .. }, Ok(v)) => {
                if self.state.series_mac.as_deref() == Some(blimp.as_str()) {
                    let pts: Vec<SeriesPoint> = match decoded(&v) {
                        Ok(x) => x,
                        Err(e) => {
                            self.set_status(Level::Error, e);
                            return Vec::new();
                        }
                    };
                    self.state.merge_series(&blimp, pts);
                }
                Vec::new()
            }
            (Request::Events { .. }, Ok(v)) => {
                let evs: Vec<Event> = match decoded(&v) {
                    Ok(x) => x,
                    Err(e) => {
                        self.set_status(Level::Error, e);
                        return Vec::new();
                    }
                };
                for e in evs {
                    if !self.state.events.contains(&e) {
                        self.state.push_event(e);
                    }
                }
                Vec::new()
            }
            (
                Request::ReplayPause { .. }
                | Request::ReplaySpeed { .. }
                | Request::ReplaySeek { .. },
                Ok(v),
            ) => {
                // The answer is the replay's status: show it at once, before the next snapshot.
                if let Ok(r) = serde_json::from_value::<ReplayStatus>(v) {
                    self.replay.paused = r.paused;
                    self.replay.speed = r.speed;
                    self.state.snapshot.replay = Some(r);
                }
                Vec::new()
            }
            (
                Request::ReplayPause { .. }
                | Request::ReplaySpeed { .. }
                | Request::ReplaySeek { .. },
                Err(e),
            ) => {
                let text = if e.code == Some(codes::METHOD_NOT_FOUND) {
                    "replay control is not offered by this station".to_string()
                } else {
                    format!("replay: {}", e.message)
                };
                self.set_status(Level::Warn, text);
                Vec::new()
            }
            (req, Err(e)) => {
                let what = req.method();
                let text = if e.code == Some(codes::UNSUPPORTED) {
                    format!("{what}: unavailable ({})", e.message)
                } else {
                    format!("{what}: {}", e.message)
                };
                self.set_status(Level::Warn, text);
                Vec::new()
            }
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

    /// The blimp with this MAC is on a link that confirms (or is unknown).
    fn confirms_mac(&self, mac: &str) -> bool {
        self.state
            .snapshot
            .blimps
            .iter()
            .find(|b| b.mac == mac)
            .is_none_or(|b| self.confirms(b))
    }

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

    fn label_of(&self, mac: &str) -> String {
        self.state
            .snapshot
            .blimps
            .iter()
            .find(|b| b.mac == mac)
            .map(|b| b.label().to_string())
            .unwrap_or_else(|| mac.to_string())
    }

    // ---- time --------------------------------------------------------------------------

    /// Time passed: repeats the Manual input so its age stays low while this console lives.
    pub fn on_tick(&mut self, now_ms: u64) -> Vec<Request> {
        self.now_ms = now_ms;
        match self.manual.as_mut() {
            Some(m) if m.granted && now_ms.saturating_sub(m.sent_ms) >= INPUT_REPEAT_MS => {
                m.sent_ms = now_ms;
                vec![Request::ManualInput(m.input())]
            }
            _ => Vec::new(),
        }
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
        let Some(m) = self.manual.as_mut() else {
            return Vec::new();
        };
        let before = (m.height, m.yaw, m.forward, m.aux);
        m.height += d.d_height;
        m.yaw = wrap_pi(m.yaw + d.d_yaw);
        m.forward = d.forward.clamp(-1.0, 1.0);
        m.aux = d.aux.clamp(-1.0, 1.0);
        if (m.height, m.yaw, m.forward, m.aux) == before {
            return Vec::new();
        }
        m.sent_ms = now_ms;
        vec![Request::ManualInput(m.input())]
    }

    // ---- parameters --------------------------------------------------------------------

    /// Rows of the parameters pane for the selected blimp.
    pub fn param_rows(&self) -> Vec<ParamRow> {
        let values = self
            .state
            .params
            .as_ref()
            .filter(|(m, _)| Some(m) == self.view.selected_mac.as_ref());
        self.state
            .param_info
            .iter()
            .map(|info| {
                let e = values.and_then(|(_, v)| v.entries.iter().find(|e| e.name == info.name));
                ParamRow {
                    name: info.name.clone(),
                    unit: info.unit.clone(),
                    default: info.default.clone(),
                    active: e.and_then(|e| e.active.clone()),
                    stored: e.and_then(|e| e.stored.clone()),
                    staged: self.staged.get(&info.name).cloned(),
                    min: info.min.clone(),
                    max: info.max.clone(),
                }
            })
            .collect()
    }
}

/// One row of the parameters pane.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamRow {
    /// Name.
    pub name: String,
    /// Unit.
    pub unit: String,
    /// Table default.
    pub default: Value,
    /// Value in RAM.
    pub active: Option<Value>,
    /// Value in flash.
    pub stored: Option<Value>,
    /// Staged edit.
    pub staged: Option<Value>,
    /// Minimum.
    pub min: Option<Value>,
    /// Maximum.
    pub max: Option<Value>,
}

impl ParamRow {
    /// The value shown for editing: staged, else active.
    pub fn shown(&self) -> Option<&Value> {
        self.staged.as_ref().or(self.active.as_ref())
    }
    /// Drift marks: `≠flash` (uncommitted) and `≠default`.
    pub fn drift(&self) -> &'static str {
        let uncommitted =
            self.active.is_some() && self.stored.is_some() && !same(&self.active, &self.stored);
        let off_default = self
            .active
            .as_ref()
            .is_some_and(|a| !same_v(a, &self.default));
        match (uncommitted, off_default) {
            (true, _) => "≠flash",
            (false, true) => "≠def",
            _ => "",
        }
    }
}

fn same(a: &Option<Value>, b: &Option<Value>) -> bool {
    match (a, b) {
        (Some(a), Some(b)) => same_v(a, b),
        _ => a == b,
    }
}

fn same_v(a: &Value, b: &Value) -> bool {
    match (a.as_f64(), b.as_f64()) {
        (Some(x), Some(y)) => (x - y).abs() <= 1e-6 * x.abs().max(y.abs()).max(1.0),
        _ => a == b,
    }
}

/// A parameter value as short text.
pub fn value_text(v: &Value) -> String {
    match v {
        Value::Number(n) => match n.as_f64() {
            Some(f) if n.is_f64() => {
                let s = format!("{f:.4}");
                let s = s.trim_end_matches('0');
                if s.ends_with('.') {
                    format!("{s}0")
                } else {
                    s.to_string()
                }
            }
            _ => n.to_string(),
        },
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Check a typed value against the parameter's type and bounds.
pub fn validate(info: &ParamInfo, text: &str) -> Result<Value, String> {
    let t = text.trim();
    let v: Value = match info.ty {
        ParamKind::Bool => match t {
            "true" | "1" | "on" | "yes" => Value::Bool(true),
            "false" | "0" | "off" | "no" => Value::Bool(false),
            _ => return Err(format!("{}: expected true or false", info.name)),
        },
        ParamKind::I32 => {
            let i: i64 = t
                .parse()
                .map_err(|_| format!("{}: expected a whole number", info.name))?;
            Value::from(i)
        }
        ParamKind::Unknown => {
            return Err(format!(
                "{}: this console does not know the parameter's type",
                info.name
            ));
        }
        ParamKind::F32 => {
            let f: f64 = t
                .parse()
                .map_err(|_| format!("{}: expected a number", info.name))?;
            if !f.is_finite() {
                return Err(format!("{}: expected a finite number", info.name));
            }
            Value::from(f)
        }
    };
    if let Some(x) = v.as_f64() {
        if let Some(min) = info.min.as_ref().and_then(Value::as_f64)
            && x < min
        {
            return Err(format!(
                "{}: {} is below the minimum {}",
                info.name,
                value_text(&v),
                min
            ));
        }
        if let Some(max) = info.max.as_ref().and_then(Value::as_f64)
            && x > max
        {
            return Err(format!(
                "{}: {} is above the maximum {}",
                info.name,
                value_text(&v),
                max
            ));
        }
    }
    Ok(v)
}

/// Wrap an angle to (-π, π].
pub fn wrap_pi(a: f32) -> f32 {
    let tau = std::f32::consts::TAU;
    let mut x = a % tau;
    if x > std::f32::consts::PI {
        x -= tau;
    } else if x <= -std::f32::consts::PI {
        x += tau;
    }
    x
}

fn round2(x: f32) -> f32 {
    (x * 100.0).round() / 100.0
}

/// An answer the connection decoded already (`Request::call`), as its type; an error text
/// when it does not fit (a console bug: shown, never replaced by a default).
fn decoded<T: serde::de::DeserializeOwned>(v: &Value) -> Result<T, String> {
    serde_json::from_value(v.clone()).map_err(|e| format!("the console cannot read an answer: {e}"))
}
