//! The State: what the station said, and nothing else. It changes through [`State::apply`],
//! the decoded answers the app hands it, and the `expect_*` calls (the console asked for
//! something newer, so what is held is stale); never from a key directly.
//! It depends on `mochi-api` and on [`crate::request`] (an answer names its request); the
//! view, the connection and the drawing read it, it reads none of them.

use std::collections::VecDeque;

use mochi_api::rpc::Notification;
use mochi_api::types::*;
use serde_json::Value;

use crate::request::{CallError, Request};

/// Events kept for the log.
pub const EVENTS_KEPT: usize = 500;

/// What the header shows about the connection.
#[derive(Debug, Clone, PartialEq)]
pub enum ConnState {
    /// Trying to connect.
    Connecting {
        /// Attempt number (1 = first).
        attempt: u32,
    },
    /// Connected and subscribed.
    Connected,
    /// Lost or refused; next attempt after a delay.
    Reconnecting {
        /// Attempts so far.
        attempt: u32,
        /// Delay before the next one, ms.
        retry_ms: u64,
        /// Why the last attempt failed.
        error: String,
    },
}

/// What the station sent (or what happened to the connection).
#[derive(Debug, Clone, PartialEq)]
pub enum StationMsg {
    /// The connection changed state.
    Conn(ConnState),
    /// `station.info` after connecting.
    Info(StationInfo),
    /// A new snapshot.
    Snapshot(Box<SwarmSnapshot>),
    /// An event.
    Event(Event),
    /// Progress of a parameter transaction.
    Progress(PushProgress),
    /// The answer to a request.
    Reply {
        /// What was asked.
        req: Request,
        /// The answer.
        result: Result<Value, CallError>,
    },
}

impl StationMsg {
    /// Decode a notification; `None` for one the console does not use.
    pub fn from_notification(n: &Notification) -> Option<StationMsg> {
        use mochi_api::methods::notify;
        match n.method.as_str() {
            notify::SNAPSHOT => serde_json::from_value(n.params.get("snapshot")?.clone())
                .ok()
                .map(|s| StationMsg::Snapshot(Box::new(s))),
            notify::EVENT => serde_json::from_value(n.params.get("event")?.clone())
                .ok()
                .map(StationMsg::Event),
            notify::PARAM_PROGRESS => serde_json::from_value(n.params.clone())
                .ok()
                .map(StationMsg::Progress),
            _ => None,
        }
    }
}

/// What the station said: connection, info, the latest snapshot, the event log, the series
/// of one blimp, the parameter table and values, the last e-stop report.
#[derive(Debug, Clone)]
pub struct State {
    /// Connection to the station.
    pub conn: ConnState,
    /// `station.info`.
    pub info: Option<StationInfo>,
    /// Latest snapshot.
    pub snapshot: SwarmSnapshot,
    /// Event log, oldest first.
    pub events: VecDeque<Event>,
    /// Series of one blimp (`series_mac`), oldest first.
    pub series: VecDeque<SeriesPoint>,
    /// Whose series it is.
    pub series_mac: Option<String>,
    /// Chart window, ms.
    pub window_ms: u64,
    /// Parameter table.
    pub param_info: Vec<ParamInfo>,
    /// Parameter values of one blimp (MAC, values).
    pub params: Option<(String, BlimpParams)>,
    /// Last e-stop report.
    pub estop_report: Option<EstopReport>,
}

impl Default for State {
    fn default() -> Self {
        State {
            conn: ConnState::Connecting { attempt: 1 },
            info: None,
            snapshot: SwarmSnapshot::default(),
            events: VecDeque::new(),
            series: VecDeque::new(),
            series_mac: None,
            window_ms: 60_000,
            param_info: Vec::new(),
            params: None,
            estop_report: None,
        }
    }
}

impl State {
    /// Take in a connection change, `station.info`, a snapshot or an event (answers and
    /// progress are the app's to decode: they belong to what it asked).
    pub fn apply(&mut self, msg: &StationMsg) {
        match msg {
            StationMsg::Conn(c) => {
                if matches!(c, ConnState::Connected) {
                    // What depended on the last connection is asked again.
                    self.series_mac = None;
                    self.param_info.clear();
                }
                self.conn = c.clone();
            }
            StationMsg::Info(i) => self.info = Some(i.clone()),
            StationMsg::Snapshot(s) => self.on_snapshot((**s).clone()),
            StationMsg::Event(e) => self.push_event(e.clone()),
            StationMsg::Progress(_) | StationMsg::Reply { .. } => {}
        }
    }

    /// Add an event to the log (a repeat of the newest one is dropped).
    pub fn push_event(&mut self, e: Event) {
        if self.events.back().is_some_and(|l| *l == e) {
            return;
        }
        self.events.push_back(e);
        while self.events.len() > EVENTS_KEPT {
            self.events.pop_front();
        }
    }

    /// Keep the snapshot; append the telemetry of the blimp whose series is loaded.
    fn on_snapshot(&mut self, s: SwarmSnapshot) {
        self.snapshot = s;
        if let Some(mac) = self.series_mac.as_deref()
            && let Some(b) = self.snapshot.blimps.iter().find(|b| b.mac == mac)
            && let Some(t) = &b.telemetry
            && self.series.back().is_none_or(|p| t.rx_ms > p.t_ms)
        {
            let p = SeriesSample::of(t.rx_ms, t, b.battery_v);
            self.series.push_back(p.point(&SeriesField::beyond_point()));
        }
        self.trim_series();
    }

    /// The console asks for `mac`'s series: a series of another blimp is dropped. `false`
    /// when `mac`'s is held already (nothing to ask).
    pub fn expect_series(&mut self, mac: &str) -> bool {
        if self.series_mac.as_deref() == Some(mac) {
            return false;
        }
        self.series.clear();
        self.series_mac = Some(mac.to_string());
        true
    }

    /// The console asks for parameter values (another blimp's, or again): the held ones are
    /// stale until the answer.
    pub fn expect_params(&mut self) {
        self.params = None;
    }

    /// The console sent an e-stop: the held report is of the one before.
    pub fn expect_estop_report(&mut self) {
        self.estop_report = None;
    }

    /// The answer to `swarm.series` for `mac`: its points, then those the snapshots added
    /// since (ignored when the series held is another blimp's).
    pub fn merge_series(&mut self, mac: &str, points: Vec<SeriesPoint>) {
        if self.series_mac.as_deref() != Some(mac) {
            return;
        }
        let mut merged = points;
        let last = merged.last().map(|p| p.t_ms).unwrap_or(0);
        merged.extend(self.series.iter().filter(|p| p.t_ms > last).cloned());
        self.series = merged.into();
        self.trim_series();
    }

    /// Drop points older than the window.
    pub fn trim_series(&mut self) {
        let t = self
            .snapshot
            .t_ms
            .max(self.series.back().map(|p| p.t_ms).unwrap_or(0));
        let from = t.saturating_sub(self.window_ms);
        while self.series.front().is_some_and(|p| p.t_ms < from) {
            self.series.pop_front();
        }
    }
}
