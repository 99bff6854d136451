#![allow(clippy::unwrap_used)]
//! Tests of the sans-IO swarm state against fake blimps; time is driven by hand.
//!
//! The harness here ([`Harness`], [`Drive`]) is shared: the whole-state tests of one machine
//! sit beside it (`leases.rs`, `commands.rs`, `estop.rs`, `steering.rs`, `links.rs`,
//! `roster.rs`); here are those of presence, ingest and the parameter transaction.

use super::*;
use crate::fake::FakeBlimp;
use mochi_params::Params;
use mochi_proto::serial::Hello;

/// Deterministic loss/duplication from a seed (xorshift).
pub(super) struct Chaos {
    pub(super) s: u64,
    pub(super) loss: f64,
    pub(super) dup: f64,
}

impl Chaos {
    fn roll(&mut self) -> f64 {
        self.s ^= self.s << 13;
        self.s ^= self.s >> 7;
        self.s ^= self.s << 17;
        (self.s >> 11) as f64 / (1u64 << 53) as f64
    }
}

pub(super) struct Harness {
    pub(super) st: SwarmState,
    pub(super) now: Millis,
    pub(super) fakes: Vec<FakeBlimp>,
    pub(super) replies: Replies,
    pub(super) events: Vec<api::Event>,
    pub(super) sent: Vec<RadioTx>,
    pub(super) pins: Vec<Outbound>,
    pub(super) chaos: Option<Chaos>,
    pub(super) next_req: ReqId,
    pub(super) roster_changed: bool,
    pub(super) held_back: Vec<RadioRx>,
    pub(super) progress: Vec<api::PushProgress>,
    /// Scripted loss: frames of these kinds (either way) are dropped, as many as counted.
    pub(super) drop: Vec<(u8, u32)>,
}

pub(super) fn header_of(tx: &RadioTx) -> Header {
    Header {
        dst: tx.dst_id,
        seq: tx.seq,
        ack: tx.ack,
        ack_bits: tx.ack_bits,
        swarm: tx.swarm,
        ..Header::default()
    }
}

pub(super) fn roster(n: u8) -> Roster {
    let mut r = Roster::empty(1);
    for k in 1..=n {
        r.add(Member {
            name: format!("b{k}"),
            id: k,
            mac: crate::fake::fake_mac(k),
            channel: 1,
        })
        .unwrap();
    }
    r
}

pub(super) fn hello() -> Hello {
    Hello {
        proto_major: PROTO_MAJOR,
        proto_minor: 0,
        fw_version: (0, 1, 0),
        mac: Mac([9; 6]),
        channel: 1,
        peer_slots: 19,
    }
}

/// A full link: what the native dongle driver declares.
pub(super) fn caps() -> Capabilities {
    crate::native::NATIVE_CAPABILITIES
}

impl Harness {
    pub(super) fn new(n_roster: u8, n_fakes: u8) -> Self {
        Self::with_caps(n_roster, n_fakes, caps())
    }

    pub(super) fn with_caps(n_roster: u8, n_fakes: u8, caps: Capabilities) -> Self {
        let mut st = SwarmState::new(roster(n_roster), Timing::default(), 1);
        st.add_link("fake".into(), caps);
        let mut h = Harness {
            st,
            now: 0,
            fakes: (1..=n_fakes).map(FakeBlimp::new).collect(),
            replies: HashMap::new(),
            events: Vec::new(),
            sent: Vec::new(),
            pins: Vec::new(),
            chaos: None,
            next_req: 1,
            roster_changed: false,
            held_back: Vec::new(),
            progress: Vec::new(),
            drop: Vec::new(),
        };
        h.input(Input::Link(Inbound::Up {
            link: 0,
            hello: hello(),
            name: "fake".into(),
        }));
        h
    }

    pub(super) fn input(&mut self, i: Input) {
        let mut out = Vec::new();
        self.st.handle(i, self.now, &mut out);
        self.dispatch(out);
    }

    pub(super) fn dispatch(&mut self, out: Vec<Output>) {
        let mut queue: VecDeque<Output> = out.into();
        while let Some(o) = queue.pop_front() {
            match o {
                Output::Link(Outbound::Radio(tx)) => {
                    self.sent.push(tx.clone());
                    if self.scripted_drop(tx.body.kind() as u8) {
                        continue;
                    }
                    let copies = match &mut self.chaos {
                        Some(c) => {
                            if c.roll() < c.loss {
                                0
                            } else if c.roll() < c.dup {
                                2
                            } else {
                                1
                            }
                        }
                        None => 1,
                    };
                    for _ in 0..copies {
                        let mut answers = Vec::new();
                        for f in self.fakes.iter_mut() {
                            answers.extend(f.receive(tx.dest, &header_of(&tx), &tx.body));
                        }
                        for a in answers {
                            self.deliver(a, &mut queue);
                        }
                    }
                }
                Output::Link(o) => self.pins.push(o),
                Output::Reply { req, result } => {
                    self.replies.insert(req, result);
                }
                Output::Event(e) => self.events.push(e),
                Output::Progress { progress, .. } => self.progress.push(progress),
                Output::RosterChanged => self.roster_changed = true,
            }
        }
    }

    /// Deliver a blimp frame to the state (with chaos: loss, duplication, reordering).
    pub(super) fn deliver(&mut self, rx: RadioRx, queue: &mut VecDeque<Output>) {
        if self.scripted_drop(rx.body.kind() as u8) {
            return;
        }
        let mut frames = vec![rx];
        if let Some(c) = &mut self.chaos {
            if c.roll() < c.loss {
                return;
            }
            if c.roll() < c.dup {
                frames.push(frames[0].clone());
            }
            if c.roll() < 0.2 {
                // Reorder: hold this one back until the next delivery.
                self.held_back.append(&mut frames);
                return;
            }
            frames.append(&mut self.held_back);
        }
        for f in frames {
            let mut out = Vec::new();
            self.st
                .handle(Input::Link(Inbound::Radio(f)), self.now, &mut out);
            queue.extend(out);
        }
    }

    /// Drop this frame (of kind `kind`) by the script?
    fn scripted_drop(&mut self, kind: u8) -> bool {
        match self.drop.iter_mut().find(|(k, n)| *k == kind && *n > 0) {
            Some((_, n)) => {
                *n -= 1;
                true
            }
            None => false,
        }
    }

    pub(super) fn hear(&mut self, rx: RadioRx) {
        let mut q = VecDeque::new();
        self.deliver(rx, &mut q);
        self.dispatch(q.into());
    }

    pub(super) fn request(&mut self, client: ClientId, cmd: Command) -> ReqId {
        let req = self.next_req;
        self.next_req += 1;
        self.input(Input::Request { client, req, cmd });
        req
    }

    pub(super) fn view(&self, name: &str) -> api::BlimpView {
        self.st
            .snapshot(self.now)
            .blimps
            .into_iter()
            .find(|b| b.name.as_deref() == Some(name) || b.mac == name)
            .unwrap()
    }
}

pub(super) type Replies = HashMap<ReqId, Result<serde_json::Value, RpcError>>;

/// A test world driven by hand in 10 ms ticks, collecting the replies to its requests.
pub(super) trait Drive {
    /// Advance time by `ms`.
    fn run(&mut self, ms: u64);
    /// The replies received and not yet taken.
    fn replies(&mut self) -> &mut Replies;

    /// Run until request `req` is answered (at most `max_ms`) and take its reply.
    fn run_until(&mut self, req: ReqId, max_ms: u64) -> Result<serde_json::Value, RpcError> {
        let mut t = 0;
        while !self.replies().contains_key(&req) && t < max_ms {
            self.run(10);
            t += 10;
        }
        self.replies()
            .remove(&req)
            .unwrap_or_else(|| panic!("no reply to {req} within {max_ms} ms"))
    }
}

impl Drive for Harness {
    /// Each blimp sends a heartbeat every 500 ms and telemetry every 100 ms.
    fn run(&mut self, ms: u64) {
        for _ in 0..ms / 10 {
            self.now += 10;
            if self.now.is_multiple_of(100) {
                for k in 0..self.fakes.len() {
                    if self.fakes[k].dead {
                        continue;
                    }
                    let f = if self.now.is_multiple_of(500) {
                        self.fakes[k].heartbeat()
                    } else {
                        self.fakes[k].telemetry()
                    };
                    self.hear(f);
                }
            }
            self.input(Input::Tick);
        }
    }

    fn replies(&mut self) -> &mut Replies {
        &mut self.replies
    }
}

#[test]
fn events_from_the_start_include_those_stamped_at_0_ms_and_a_poll_gets_only_newer_ones() {
    let mut h = Harness::new(1, 1);
    let mut out = Vec::new();
    h.st.event(0, "info", None, "note", "at 0 ms".into(), &mut out);
    h.st.event(7, "info", None, "note", "at 7 ms".into(), &mut out);
    let ask = |h: &mut Harness, since_ms| {
        let req = h.request(1, Command::Events { since_ms });
        let v = h.run_until(req, 100).unwrap();
        serde_json::from_value::<Vec<api::Event>>(v)
            .unwrap()
            .into_iter()
            .filter(|e| e.kind == "note")
            .map(|e| e.message)
            .collect::<Vec<_>>()
    };
    assert_eq!(ask(&mut h, 0), ["at 0 ms", "at 7 ms"]);
    assert_eq!(ask(&mut h, 1), ["at 7 ms"]);
    assert!(ask(&mut h, 7).is_empty());
}

#[test]
fn roster_blimps_come_online_with_telemetry_and_go_offline() {
    let mut h = Harness::new(3, 3);
    assert!(!h.view("b1").online);
    h.run(600);
    let v = h.view("b2");
    assert!(v.online);
    assert_eq!(v.mode.map(|w| w.as_str()), Some("auto"));
    assert_eq!(v.telemetry.as_ref().unwrap().height, 2.0);
    assert!(v.battery_v.unwrap() > 3.8);
    assert!(!v.params.schema_drift);
    assert!(
        h.events
            .iter()
            .any(|e| e.kind == "joined" && e.blimp.as_deref() == Some("b2"))
    );
    // b3 dies: after the offline timeout it is shown offline and an event says so.
    h.fakes[2].dead = true;
    h.run(2500);
    assert!(!h.view("b3").online);
    assert!(h.view("b1").online);
    assert!(
        h.events
            .iter()
            .any(|e| e.kind == "left" && e.blimp.as_deref() == Some("b3"))
    );
    let series = h.st.blimps[0].series.len();
    assert!(series > 20, "time series has {series} points");
}

#[test]
fn the_series_serves_any_telemetry_field_asked_for() {
    let mut h = Harness::new(1, 1);
    h.run(600);
    let t = Telemetry {
        t_ms: 9_000,
        height: 1.5,
        vz: 0.25,
        roll: 0.0,
        pitch: 0.0,
        yaw: 0.0,
        yaw_rate: -0.5,
        height_sp: 1.5,
        yaw_sp: 0.0,
        fx_sp: 0.0,
        motors: [0.3, 0.4],
        servos: [0.0, 0.0],
        balloon: Default::default(),
        goal: Default::default(),
        overruns: 0,
    };
    let f = h.fakes[0].frame(Body::Telemetry(t));
    let heard_at = h.now;
    h.hear(f);
    let ask = |h: &mut Harness, fields: Vec<api::SeriesField>| {
        let req = h.request(
            1,
            Command::Series {
                blimp: "b1".into(),
                since_ms: heard_at - 1,
                fields,
            },
        );
        let v = h.run_until(req, 100).unwrap();
        let pts = serde_json::from_value::<Vec<api::SeriesPoint>>(v).unwrap();
        pts.last().cloned().unwrap()
    };
    // Without fields: the named members only, as every client reads them.
    let plain = ask(&mut h, vec![]);
    assert_eq!(plain.height, 1.5);
    assert_eq!(plain.actuators[..2], [0.3, 0.4]);
    assert!(plain.values.is_empty());
    // Fields outside the named members come in `values`, by name.
    let asked = ask(
        &mut h,
        vec![
            api::SeriesField::Vz,
            api::SeriesField::YawRate,
            api::SeriesField::Motor1,
        ],
    );
    let p = &asked;
    assert_eq!(p.values.len(), 3, "{p:?}");
    assert_eq!(p.values["vz"], 0.25);
    assert_eq!(p.get(api::SeriesField::YawRate), Some(-0.5));
    assert_eq!(p.get(api::SeriesField::Motor1), Some(0.4));
    assert_eq!(plain.get(api::SeriesField::Vz), None);
}

#[test]
fn rx_loss_is_measured_from_sequence_gaps() {
    let mut h = Harness::new(1, 1);
    for k in 0..100 {
        let f = h.fakes[0].telemetry();
        if k % 4 != 3 {
            h.hear(f);
        }
    }
    let loss = h.view("b1").link.rx_loss;
    assert!((loss - 0.25).abs() < 0.03, "loss {loss}");
}

/// A parameter request to the blimps `sel` names.
fn params(sel: &str, plan: ParamPlan) -> Command {
    Command::Params {
        blimps: vec![sel.into()],
        plan,
    }
}

/// Set `values` on the blimps `sel` names, storing them when `commit`.
pub(super) fn set_params(sel: &str, values: Vec<(u16, Value)>, commit: bool) -> Command {
    params(sel, ParamPlan::Set { values, commit })
}

pub(super) fn push_values() -> Vec<(u16, Value)> {
    vec![
        (mochi_params::ids::KPZ.id(), Value::F32(1.25)),
        (mochi_params::ids::KDZ.id(), Value::F32(0.75)),
        (mochi_params::ids::YAW_EN.id(), Value::Bool(false)),
    ]
}

#[test]
fn push_sets_verifies_commits_and_confirms_on_every_blimp() {
    let mut h = Harness::new(5, 5);
    h.run(600);
    h.fakes[2].flying = true;
    let req = h.request(1, set_params("all", push_values(), true));
    let rep: api::PushReport = serde_json::from_value(h.run_until(req, 10_000).unwrap()).unwrap();
    assert_eq!(rep.results.len(), 5);
    for (k, r) in rep.results.iter().enumerate() {
        if k == 2 {
            assert_eq!(r.outcome, api::Outcome::NotCommitted, "{r:?}");
            assert!(r.reason.as_ref().unwrap().contains("safe state"), "{r:?}");
        } else {
            assert_eq!(r.outcome, api::Outcome::Committed, "{r:?}");
            assert_eq!(h.fakes[k].stored.f32(mochi_params::ids::KPZ), 1.25);
            assert!(!h.fakes[k].stored.bool(mochi_params::ids::YAW_EN));
        }
    }
    assert!(!rep.all_ok());
    // The flying blimp has the values active but not stored.
    assert_eq!(h.fakes[2].active.f32(mochi_params::ids::KDZ), 0.75);
    assert_eq!(
        h.fakes[2].stored.f32(mochi_params::ids::KDZ),
        Params::defaults().f32(mochi_params::ids::KDZ)
    );
    h.run(600);
    let v = h.view("b1");
    assert!(!v.params.drift && !v.params.uncommitted);
    assert!(h.view("b3").params.uncommitted);
    // One request in flight per blimp: never two param requests to a blimp without an answer.
}

#[test]
fn push_under_loss_duplication_and_reordering_never_commits_a_wrong_value() {
    for seed in [1u64, 7, 42] {
        let mut h = Harness::new(6, 6);
        h.run(600);
        h.chaos = Some(Chaos {
            s: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1,
            loss: 0.3,
            dup: 0.15,
        });
        let req = h.request(1, set_params("all", push_values(), true));
        let rep: api::PushReport =
            serde_json::from_value(h.run_until(req, 60_000).unwrap()).unwrap();
        assert_eq!(rep.results.len(), 6);
        let mut committed = 0;
        for (k, r) in rep.results.iter().enumerate() {
            match r.outcome {
                api::Outcome::Committed => {
                    committed += 1;
                    let s = &h.fakes[k].stored;
                    assert_eq!(s.f32(mochi_params::ids::KPZ), 1.25, "seed {seed} blimp {k}");
                    assert_eq!(s.f32(mochi_params::ids::KDZ), 0.75, "seed {seed} blimp {k}");
                    assert!(!s.bool(mochi_params::ids::YAW_EN), "seed {seed} blimp {k}");
                }
                api::Outcome::Failed => assert!(r.reason.is_some()),
                o => panic!("unexpected {o:?}"),
            }
        }
        assert!(
            committed >= 4,
            "seed {seed}: only {committed} of 6 committed: {rep:?}"
        );
    }
}

#[test]
fn param_get_reads_both_banks_and_a_dead_blimp_is_named_failed() {
    let mut h = Harness::new(2, 2);
    h.run(600);
    h.fakes[0]
        .active
        .set(mochi_params::ids::KPZ.id(), Value::F32(2.0))
        .unwrap();
    h.fakes[1].dead = true;
    let ids = vec![mochi_params::ids::KPZ.id()];
    let req = h.request(1, params("b1,b2", ParamPlan::Get { ids }));
    let got: Vec<api::BlimpParams> =
        serde_json::from_value(h.run_until(req, 30_000).unwrap()).unwrap();
    assert_eq!(got[0].entries[0].active, Some(json!(2.0)));
    assert_eq!(got[0].entries[0].stored, Some(json!(0.9)));
    assert!(got[0].error.is_none());
    assert!(
        got[1].error.as_ref().unwrap().contains("no answer"),
        "{:?}",
        got[1]
    );
}

// ---- several links ---------------------------------------------------------------------

// ---- airtime ---------------------------------------------------------------------------

// ---- honest capabilities ---------------------------------------------------------------

/// What the legacy transceiver declares (crates/legacy): transmit only, 1 slot at 3 Hz.
pub(super) fn legacy_caps() -> Capabilities {
    Capabilities {
        transmit: true,
        max_telemetry_hz: Some(3.0),
        telemetry_slots: Some(1),
        ..Capabilities::default()
    }
}

#[test]
fn without_read_back_param_get_and_revert_are_refused_with_the_reason() {
    let mut h = Harness::with_caps(2, 2, legacy_caps());
    h.run(600);
    let ids = vec![mochi_params::ids::KPZ.id()];
    let req = h.request(1, params("b1", ParamPlan::Get { ids }));
    let e = h.run_until(req, 100).unwrap_err();
    assert_eq!(e.code, codes::UNSUPPORTED);
    assert!(
        e.message.contains("cannot read parameters back"),
        "{}",
        e.message
    );
    assert!(e.message.contains("fake"), "names the link: {}", e.message);
    let req = h.request(1, params("all", ParamPlan::RevertStored));
    let e = h.run_until(req, 100).unwrap_err();
    assert!(e.message.contains("cannot revert"), "{}", e.message);
    assert!(
        !h.sent
            .iter()
            .any(|t| matches!(t.body, Body::ParamGet { .. } | Body::ParamRevert))
    );
}

#[test]
fn without_read_back_a_push_is_sent_once_and_reported_unverified() {
    let mut h = Harness::with_caps(2, 2, legacy_caps());
    h.run(600);
    let kpz = mochi_params::ids::KPZ.id();
    let req = h.request(1, set_params("b1", vec![(kpz, Value::F32(1.3))], true));
    let rep: api::PushReport = serde_json::from_value(h.run_until(req, 100).unwrap()).unwrap();
    let r = &rep.results[0];
    assert_eq!(
        (r.outcome, r.stage.as_str()),
        (api::Outcome::Applied, "sent")
    );
    assert!(r.reason.as_ref().unwrap().contains("not verified"), "{r:?}");
    h.run(3000);
    let sets = h
        .sent
        .iter()
        .filter(|t| matches!(t.body, Body::ParamSet { id, .. } if id == kpz))
        .count();
    assert_eq!(sets, 1, "sent once, never retried");
    assert_eq!(
        h.sent
            .iter()
            .filter(|t| t.body == Body::ParamCommit)
            .count(),
        1
    );
    assert!(
        !h.sent
            .iter()
            .any(|t| matches!(t.body, Body::ParamGet { .. }))
    );
}

#[test]
fn a_battery_reading_outside_heartbeats_is_shown() {
    let mut h = Harness::with_caps(2, 0, legacy_caps());
    assert_eq!(h.view("b1").battery_v, None);
    h.input(Input::Link(Inbound::Battery {
        mac: crate::fake::fake_mac(1),
        volts: 3.9,
    }));
    assert_eq!(h.view("b1").battery_v, Some(3.9));
    assert_eq!(h.view("b2").battery_v, None);
}

// ---- work of clients that left --------------------------------------------------------

fn param_frames_since(h: &Harness, from: usize) -> Vec<Body> {
    h.sent[from..]
        .iter()
        .map(|t| t.body.clone())
        .filter(|b| b.priority() == mochi_proto::serial::Priority::Param)
        .collect()
}

#[test]
fn the_param_work_of_clients_that_left_is_dropped_and_a_live_set_goes_first() {
    let mut h = Harness::new(3, 3);
    h.run(600);
    // Six clients read every parameter of every blimp; the blimps are silent, so the reads
    // stay queued behind each other.
    for f in &mut h.fakes {
        f.dead = true;
    }
    let reads: Vec<ReqId> = (1..=6)
        .map(|c| {
            h.request(
                c,
                params(
                    "all",
                    ParamPlan::Get {
                        ids: mochi_params::TABLE.iter().map(|d| d.id).collect(),
                    },
                ),
            )
        })
        .collect();
    h.run(100);
    for c in 1..=6 {
        h.input(Input::ClientGone(c));
    }
    for f in &mut h.fakes {
        f.dead = false;
    }
    let mark = h.sent.len();
    let kpz = mochi_params::ids::KPZ.id();
    let set = h.request(7, set_params("b2", vec![(kpz, Value::F32(1.5))], false));
    let rep: api::PushReport = serde_json::from_value(h.run_until(set, 2_000).unwrap()).unwrap();
    assert_eq!(rep.results.len(), 1);
    assert_eq!(rep.results[0].outcome, api::Outcome::Applied, "{rep:?}");
    assert_eq!(h.fakes[1].active.f32(mochi_params::ids::KPZ), 1.5);
    h.run(3_000);
    // Nothing of the left clients' reads went out after they left: only the live set.
    let after = param_frames_since(&h, mark);
    assert!(
        after.iter().all(|b| !matches!(
            b,
            Body::ParamGet {
                bank: Bank::Stored,
                ..
            }
        )),
        "a cancelled read was sent: {after:?}"
    );
    assert!(
        after
            .iter()
            .any(|b| matches!(b, Body::ParamSet { .. } | Body::ParamSetBatch(_)))
    );
    // Each cancelled read is answered (to nobody) and logged for every blimp.
    for r in reads {
        let got: Vec<api::BlimpParams> =
            serde_json::from_value(h.replies.remove(&r).unwrap().unwrap()).unwrap();
        assert_eq!(got.len(), 3);
    }
    let cancelled = h
        .events
        .iter()
        .filter(|e| e.kind == "param_cancelled")
        .count();
    // The clients leave one after the other: each one's read was running on every blimp
    // when it left (the one before it had just been cancelled).
    assert_eq!(cancelled, 6 * 3, "one event per client and blimp");
}

/// A push to b1, which speaks protocol 1.1 (one value at a time), whose first value reached
/// the blimp (its answer lost), then the client left.
fn push_cut_after_first_value(h: &mut Harness) -> ReqId {
    h.fakes[0].minor = 1;
    h.run(600);
    h.fakes[0].dead = true;
    let req = h.request(1, set_params("b1", push_values(), true));
    // The first ParamSet reaches the blimp; its answer is lost.
    let first = h.sent.last().unwrap().clone();
    assert!(matches!(first.body, Body::ParamSet { .. }), "{first:?}");
    h.fakes[0].dead = false;
    let _lost = h.fakes[0].receive(first.dest, &header_of(&first), &first.body);
    h.fakes[0].dead = true;
    assert_eq!(h.fakes[0].active.f32(mochi_params::ids::KPZ), 1.25);
    h.input(Input::ClientGone(1));
    req
}

#[test]
fn a_cancelled_push_restores_what_it_changed_and_the_events_say_so() {
    let mut h = Harness::new(2, 2);
    let req = push_cut_after_first_value(&mut h);
    h.fakes[0].dead = false;
    let rep: api::PushReport = serde_json::from_value(h.run_until(req, 10_000).unwrap()).unwrap();
    let r = &rep.results[0];
    assert_eq!(r.outcome, api::Outcome::Failed, "{r:?}");
    assert_eq!(r.stage, "cancelled");
    assert!(r.reason.as_ref().unwrap().contains("restored"), "{r:?}");
    let default = Params::defaults().f32(mochi_params::ids::KPZ);
    assert_eq!(h.fakes[0].active.f32(mochi_params::ids::KPZ), default);
    assert_eq!(h.fakes[0].stored.f32(mochi_params::ids::KPZ), default);
    // The rest of the push never went out.
    assert!(
        !h.sent.iter().any(|t| matches!(t.body, Body::ParamCommit)),
        "a cancelled push was committed"
    );
    let e = h
        .events
        .iter()
        .find(|e| e.kind == "param_cancelled")
        .expect("an event for the cancelled push");
    assert!(e.message.contains("restored"), "{e:?}");
}

#[test]
fn a_cancelled_push_that_cannot_be_restored_reports_the_active_bank_unverified() {
    let mut h = Harness::new(2, 2);
    let req = push_cut_after_first_value(&mut h);
    let rep: api::PushReport = serde_json::from_value(h.run_until(req, 60_000).unwrap()).unwrap();
    let r = &rep.results[0];
    assert_eq!(r.outcome, api::Outcome::Failed, "{r:?}");
    assert!(
        r.reason
            .as_ref()
            .unwrap()
            .contains("active bank unverified"),
        "{r:?}"
    );
    assert!(h.sent.iter().any(|t| matches!(t.body, Body::ParamRevert)));
    assert!(
        h.events
            .iter()
            .any(|e| e.kind == "param_cancelled" && e.message.contains("unverified"))
    );
}

#[test]
fn a_push_of_a_client_that_stays_is_not_cancelled_by_another_leaving() {
    let mut h = Harness::new(2, 2);
    h.run(600);
    let req = h.request(1, set_params("b1", push_values(), true));
    h.input(Input::ClientGone(2));
    let rep: api::PushReport = serde_json::from_value(h.run_until(req, 10_000).unwrap()).unwrap();
    assert_eq!(rep.results[0].outcome, api::Outcome::Committed, "{rep:?}");
    assert!(!h.events.iter().any(|e| e.kind == "param_cancelled"));
}

// ---- batched pushes (protocol 1.2) --------------------------------------------------------

use mochi_proto::radio::{Kind, MAX_PARAM_BATCH};

/// Every parameter of the table, each at a value other than its default.
pub(super) fn whole_table() -> Vec<(u16, Value)> {
    mochi_params::TABLE
        .iter()
        .map(|d| {
            let v = match (d.default, d.min, d.max) {
                (Value::Bool(b), _, _) => Value::Bool(!b),
                (Value::I32(x), Value::I32(lo), Value::I32(hi)) => {
                    Value::I32(if x < hi { x + 1 } else { lo })
                }
                (Value::F32(x), Value::F32(lo), Value::F32(hi)) => {
                    Value::F32(if x < hi { (x + hi) / 2.0 } else { lo })
                }
                (v, _, _) => v,
            };
            (d.id, v)
        })
        .collect()
}

pub(super) fn bank_with(values: &[(u16, Value)]) -> Params {
    let mut p = Params::defaults();
    for &(id, v) in values {
        p.set(id, v).unwrap();
    }
    p
}

/// Parameter frames sent to blimp `mac`, retransmissions included.
fn param_frames_to(h: &Harness, mac: Mac) -> Vec<Body> {
    h.sent
        .iter()
        .filter(|t| t.dest == Dest::Unicast(mac))
        .map(|t| t.body.clone())
        .filter(|b| b.priority() == mochi_proto::serial::Priority::Param)
        .collect()
}

fn landed(h: &mut Harness) {
    for f in &mut h.fakes {
        f.mode = Mode::Stop;
        f.state = FlightState::Landed;
    }
}

#[test]
fn the_whole_table_travels_in_a_few_batches_and_is_verified_by_hash_without_read_back() {
    let mut h = Harness::new(2, 2);
    landed(&mut h);
    h.run(600);
    let values = whole_table();
    let req = h.request(1, set_params("all", values.clone(), true));
    let rep: api::PushReport = serde_json::from_value(h.run_until(req, 10_000).unwrap()).unwrap();
    let want = bank_with(&values);
    for (k, r) in rep.results.iter().enumerate() {
        assert_eq!(r.outcome, api::Outcome::Committed, "{r:?}");
        assert_eq!(h.fakes[k].active, want);
        assert_eq!(h.fakes[k].stored, want);
        let frames = param_frames_to(&h, h.fakes[k].mac);
        let batches = frames
            .iter()
            .filter(|b| matches!(b, Body::ParamSetBatch(_)))
            .count();
        assert_eq!(
            batches,
            values.len().div_ceil(MAX_PARAM_BATCH),
            "{frames:?}"
        );
        assert!(batches > 1, "the table spans several frames");
        assert!(
            !frames.iter().any(|b| matches!(
                b,
                Body::ParamGet { .. } | Body::ParamRead(_) | Body::ParamSet { .. }
            )),
            "verified by hash, nothing read back: {frames:?}"
        );
        assert_eq!(frames.len(), batches, "the commit rides on the last batch");
        assert!(
            matches!(frames.last(), Some(Body::ParamSetBatch(b)) if b.commit == Some(want.hash())),
            "the last batch asks for the commit of the expected bank: {frames:?}"
        );
    }
    // Progress per blimp in parameters.
    let p: Vec<&api::PushProgress> = h
        .progress
        .iter()
        .filter(|p| p.blimp == "b1" && p.values_done.is_some())
        .collect();
    assert!(p.len() >= 2, "{:?}", h.progress);
    assert!(p.iter().all(|p| p.values_total == Some(values.len())));
    assert_eq!(p.last().unwrap().values_done, Some(values.len()));
    // The station's expected hash is the blimp's: no drift.
    h.run(600);
    assert!(!h.view("b1").params.drift);
}

#[test]
fn a_batch_with_one_refused_value_undoes_the_push_and_names_the_parameter() {
    let mut h = Harness::new(1, 1);
    h.run(600);
    // Flying: the SAFE_ONLY mixer choice, in the second batch, is refused.
    h.fakes[0].flying = true;
    let mut values: Vec<(u16, Value)> = whole_table()
        .into_iter()
        .filter(|(id, _)| {
            mochi_params::def(*id).unwrap().flags & mochi_params::param_flags::SAFE_ONLY == 0
        })
        .take(MAX_PARAM_BATCH + 3)
        .collect();
    let mixer = mochi_params::ids::MIXER.id();
    values.push((mixer, Value::I32(0)));
    let before = h.fakes[0].active.clone();
    let req = h.request(1, set_params("b1", values, true));
    let rep: api::PushReport = serde_json::from_value(h.run_until(req, 10_000).unwrap()).unwrap();
    let r = &rep.results[0];
    assert_eq!(
        (r.outcome, r.stage.as_str()),
        (api::Outcome::Failed, "set"),
        "{r:?}"
    );
    let why = r.reason.as_deref().unwrap();
    assert!(
        why.starts_with(mochi_params::ids::MIXER.def().name),
        "{why}"
    );
    assert!(why.contains("restored (active hash verified)"), "{why}");
    assert_eq!(h.fakes[0].active, before, "the first batch was undone");
    assert_eq!(h.fakes[0].stored, Params::defaults(), "nothing committed");
    assert!(
        !h.sent.iter().any(|t| matches!(t.body, Body::ParamCommit)),
        "nothing committed"
    );
}

#[test]
fn a_bank_the_station_did_not_predict_is_not_stored_by_the_batch_but_after_the_read_back() {
    let mut h = Harness::new(1, 1);
    landed(&mut h);
    h.run(600);
    let req = h.request(1, set_params("b1", whole_table(), true));
    let rep: api::PushReport = serde_json::from_value(h.run_until(req, 10_000).unwrap()).unwrap();
    assert_eq!(rep.results[0].outcome, api::Outcome::Committed, "{rep:?}");
    // A heartbeat confirms the station's view of the whole bank.
    h.run(600);
    // A value changes behind the station's back (no heartbeat has told it yet), then a push
    // of a few other values: the hash the station predicts is not the blimp's.
    let kiz = mochi_params::ids::KIZ.id();
    h.fakes[0].active.set(kiz, Value::F32(0.5)).unwrap();
    let mark = h.sent.len();
    let req = h.request(1, set_params("b1", push_values(), true));
    let rep: api::PushReport = serde_json::from_value(h.run_until(req, 10_000).unwrap()).unwrap();
    let r = &rep.results[0];
    assert_eq!(r.outcome, api::Outcome::Committed, "{r:?}");
    for (id, v) in push_values() {
        assert_eq!(h.fakes[0].stored.get(id), Some(v));
    }
    assert_eq!(
        h.fakes[0].stored, h.fakes[0].active,
        "the bank the blimp has"
    );
    assert_eq!(
        r.stored_hash,
        Some(format!("{:08x}", h.fakes[0].stored.hash()))
    );
    let after: Vec<&Body> = h.sent[mark..].iter().map(|t| &t.body).collect();
    assert!(
        after.iter().any(|b| matches!(b, Body::ParamRead(_))),
        "read back: {after:?}"
    );
    assert_eq!(
        after
            .iter()
            .filter(|b| matches!(b, Body::ParamCommit))
            .count(),
        1,
        "committed once the push's values were verified: {after:?}"
    );
}

#[test]
fn a_push_to_a_flying_blimp_is_active_but_not_stored() {
    let mut h = Harness::new(1, 1);
    h.run(600);
    h.fakes[0].flying = true;
    let values: Vec<(u16, Value)> = whole_table()
        .into_iter()
        .filter(|(id, _)| {
            mochi_params::def(*id).unwrap().flags & mochi_params::param_flags::SAFE_ONLY == 0
        })
        .collect();
    let stored = h.fakes[0].stored.clone();
    let req = h.request(1, set_params("b1", values.clone(), true));
    let rep: api::PushReport = serde_json::from_value(h.run_until(req, 10_000).unwrap()).unwrap();
    let r = &rep.results[0];
    assert_eq!(r.outcome, api::Outcome::NotCommitted, "{r:?}");
    assert!(
        r.reason.as_deref().unwrap().contains("not in a safe state"),
        "{r:?}"
    );
    for (id, v) in &values {
        assert_eq!(h.fakes[0].active.get(*id), Some(*v));
    }
    assert_eq!(h.fakes[0].stored, stored);
}

#[test]
fn a_push_survives_the_loss_of_every_kind_of_frame_in_the_exchange() {
    // A partial push (the station does not know the rest of the bank): read, set, commit.
    let kinds = [
        Kind::ParamRead,
        Kind::ParamValues,
        Kind::ParamSetBatch,
        Kind::ParamBatchResult,
        Kind::ParamCommit,
        Kind::ParamCommitResult,
        Kind::Heartbeat,
        Kind::Ack,
    ];
    for kind in kinds {
        for n in [1, 3] {
            let mut h = Harness::new(1, 1);
            landed(&mut h);
            h.run(600);
            h.drop = vec![(kind as u8, n)];
            let req = h.request(1, set_params("b1", push_values(), true));
            let rep: api::PushReport =
                serde_json::from_value(h.run_until(req, 10_000).unwrap()).unwrap();
            let r = &rep.results[0];
            assert_eq!(r.outcome, api::Outcome::Committed, "{kind:?} ×{n}: {r:?}");
            let want = bank_with(&push_values());
            assert_eq!(h.fakes[0].stored, want, "{kind:?} ×{n}");
            let sent = param_frames_to(&h, h.fakes[0].mac);
            assert!(
                sent.iter().any(|b| matches!(b, Body::ParamRead(_))),
                "{kind:?}"
            );
            assert!(
                !sent.iter().any(|b| matches!(b, Body::ParamSet { .. })),
                "{kind:?}"
            );
        }
    }
}

#[test]
fn a_blimp_that_reboots_mid_push_gets_every_value() {
    let mut h = Harness::new(1, 1);
    landed(&mut h);
    h.run(600);
    let values = whole_table();
    // The answers of the first batches are lost, then the blimp reboots: its active bank is
    // its stored bank again, and it forgot the batches.
    h.drop = vec![(Kind::ParamBatchResult as u8, 2)];
    let req = h.request(1, set_params("b1", values.clone(), true));
    h.fakes[0].reboot();
    let rep: api::PushReport = serde_json::from_value(h.run_until(req, 10_000).unwrap()).unwrap();
    assert_eq!(rep.results[0].outcome, api::Outcome::Committed, "{rep:?}");
    assert_eq!(h.fakes[0].stored, bank_with(&values));
}

#[test]
fn a_mixed_swarm_gets_batches_on_1_2_and_single_values_on_1_1() {
    let mut h = Harness::new(2, 2);
    landed(&mut h);
    h.fakes[1].minor = 1;
    h.run(600);
    let values = whole_table();
    let req = h.request(1, set_params("all", values.clone(), true));
    let rep: api::PushReport = serde_json::from_value(h.run_until(req, 30_000).unwrap()).unwrap();
    let want = bank_with(&values);
    for (k, r) in rep.results.iter().enumerate() {
        assert_eq!(r.outcome, api::Outcome::Committed, "{r:?}");
        assert_eq!(h.fakes[k].stored, want);
    }
    let batch = Kind::ParamSetBatch as u8;
    let single = Kind::ParamSet as u8;
    assert!(h.fakes[0].param_rx.contains_key(&batch));
    assert!(!h.fakes[0].param_rx.contains_key(&single));
    assert!(
        !h.fakes[1].param_rx.contains_key(&batch),
        "1.1 never gets a batch"
    );
    assert_eq!(
        h.fakes[1].param_rx.get(&single).copied(),
        Some(values.len() as u32)
    );
}

#[test]
fn a_blimp_lost_mid_push_is_reported_unverified_and_restored_when_heard_again() {
    let mut h = Harness::new(1, 1);
    landed(&mut h);
    h.run(600);
    let before = h.fakes[0].active.clone();
    let values = whole_table();
    // The first batch is applied (its answer is lost), then the blimp falls silent.
    h.fakes[0].dead = true;
    let mark = h.sent.len();
    let req = h.request(1, set_params("b1", values, true));
    let first = h.sent[mark].clone();
    assert!(matches!(first.body, Body::ParamSetBatch(_)), "{first:?}");
    h.fakes[0].dead = false;
    let _lost = h.fakes[0].receive(first.dest, &header_of(&first), &first.body);
    h.fakes[0].dead = true;
    assert_ne!(h.fakes[0].active, before, "the first batch reached it");
    let rep: api::PushReport = serde_json::from_value(h.run_until(req, 30_000).unwrap()).unwrap();
    let r = &rep.results[0];
    assert_eq!(r.outcome, api::Outcome::Failed, "{r:?}");
    assert!(
        r.reason
            .as_deref()
            .unwrap()
            .contains("active bank unverified"),
        "{r:?}"
    );
    // Heard again: the station undoes the push and verifies it by hash.
    h.fakes[0].dead = false;
    h.run(3_000);
    assert_eq!(h.fakes[0].active, before);
    assert!(
        h.events.iter().any(|e| e.kind == "param_restored"),
        "{:?}",
        h.events
    );
}

#[test]
fn batches_waiting_for_the_air_are_not_sent_twice_and_one_the_blimp_missed_goes_again_at_once() {
    let mut h = Harness::new(1, 1);
    landed(&mut h);
    h.run(600);
    // The dongle reports the send status of its frames.
    h.input(Input::Link(Inbound::SendStatus {
        tag: u16::MAX,
        status: SendStatusCode::Acked,
    }));
    // The batches reach no blimp and get no status yet: they are still queued for the air.
    h.fakes[0].dead = true;
    let mark = h.sent.len();
    let req = h.request(1, set_params("b1", whole_table(), true));
    let batches = |h: &Harness| {
        h.sent[mark..]
            .iter()
            .filter(|t| matches!(t.body, Body::ParamSetBatch(_)))
            .count()
    };
    let first_wave = batches(&h);
    assert_eq!(
        first_wave,
        whole_table().len().div_ceil(MAX_PARAM_BATCH) - 1
    );
    h.run(1_500);
    assert_eq!(batches(&h), first_wave, "nothing sent again while queued");
    // The first batch went out and the blimp did not acknowledge it: sent again at once.
    let first = h.sent[mark].clone();
    h.input(Input::Link(Inbound::SendStatus {
        tag: first.tag,
        status: SendStatusCode::NoAck,
    }));
    assert_eq!(batches(&h), first_wave + 1);
    // The blimp hears again: the push completes.
    h.fakes[0].dead = false;
    let rep: api::PushReport = serde_json::from_value(h.run_until(req, 10_000).unwrap()).unwrap();
    assert_eq!(rep.results[0].outcome, api::Outcome::Committed, "{rep:?}");
    assert_eq!(h.fakes[0].stored, bank_with(&whole_table()));
}
