#![allow(clippy::unwrap_used)]
//! Tests of the sans-IO swarm state against fake blimps; time is driven by hand.

use super::*;
use crate::fake::FakeBlimp;
use mochi_params::Params;
use mochi_proto::serial::Hello;

/// Deterministic loss/duplication from a seed (xorshift).
struct Chaos {
    s: u64,
    loss: f64,
    dup: f64,
}

impl Chaos {
    fn roll(&mut self) -> f64 {
        self.s ^= self.s << 13;
        self.s ^= self.s >> 7;
        self.s ^= self.s << 17;
        (self.s >> 11) as f64 / (1u64 << 53) as f64
    }
}

struct Harness {
    st: SwarmState,
    now: Millis,
    fakes: Vec<FakeBlimp>,
    replies: Replies,
    events: Vec<api::Event>,
    sent: Vec<RadioTx>,
    pins: Vec<Outbound>,
    chaos: Option<Chaos>,
    next_req: ReqId,
    roster_changed: bool,
    held_back: Vec<RadioRx>,
    progress: Vec<api::PushProgress>,
    /// Scripted loss: frames of these kinds (either way) are dropped, as many as counted.
    drop: Vec<(u8, u32)>,
}

fn header_of(tx: &RadioTx) -> Header {
    Header {
        dst: tx.dst_id,
        seq: tx.seq,
        ack: tx.ack,
        ack_bits: tx.ack_bits,
        swarm: tx.swarm,
        ..Header::default()
    }
}

fn roster(n: u8) -> Roster {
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

fn hello() -> Hello {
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
fn caps() -> Capabilities {
    crate::native::NATIVE_CAPABILITIES
}

impl Harness {
    fn new(n_roster: u8, n_fakes: u8) -> Self {
        Self::with_caps(n_roster, n_fakes, caps())
    }

    fn with_caps(n_roster: u8, n_fakes: u8, caps: Capabilities) -> Self {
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

    fn input(&mut self, i: Input) {
        let mut out = Vec::new();
        self.st.handle(i, self.now, &mut out);
        self.dispatch(out);
    }

    fn dispatch(&mut self, out: Vec<Output>) {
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
    fn deliver(&mut self, rx: RadioRx, queue: &mut VecDeque<Output>) {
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

    fn hear(&mut self, rx: RadioRx) {
        let mut q = VecDeque::new();
        self.deliver(rx, &mut q);
        self.dispatch(q.into());
    }

    fn request(&mut self, client: ClientId, cmd: Command) -> ReqId {
        let req = self.next_req;
        self.next_req += 1;
        self.input(Input::Request { client, req, cmd });
        req
    }

    fn view(&self, name: &str) -> api::BlimpView {
        self.st
            .snapshot(self.now)
            .blimps
            .into_iter()
            .find(|b| b.name.as_deref() == Some(name) || b.mac == name)
            .unwrap()
    }
}

type Replies = HashMap<ReqId, Result<serde_json::Value, RpcError>>;

/// A test world driven by hand in 10 ms ticks, collecting the replies to its requests.
trait Drive {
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
fn unknown_blimp_is_flagged_then_adopted_with_a_free_id() {
    let mut h = Harness::new(2, 2);
    let mut stranger = FakeBlimp::new(9);
    stranger.id = 77;
    // Telemetry alone does not make it appear; a heartbeat does.
    let t = stranger.telemetry();
    h.hear(t);
    assert_eq!(h.st.len(), 2);
    let hb = stranger.heartbeat();
    h.hear(hb);
    let v = h.view("02:4d:42:00:00:08");
    assert!(!v.known);
    assert!(h.events.iter().any(|e| e.kind == "unknown_blimp"));
    let adopt = Command::RosterAdd {
        mac: stranger.mac,
        name: None,
    };
    let req = h.request(1, adopt.clone());
    let r: api::RosterEntry =
        serde_json::from_value(h.replies.remove(&req).unwrap().unwrap()).unwrap();
    // It keeps the id it already uses when that id is free.
    assert_eq!(r.id, 77);
    assert_eq!(r.name, "blimp-77");
    assert!(h.roster_changed);
    assert!(h.view("blimp-77").known);
    assert_eq!(h.st.roster().members.len(), 3);
    // Adopting twice is refused.
    let req = h.request(1, adopt);
    assert_eq!(
        h.replies.remove(&req).unwrap().unwrap_err().code,
        codes::INVALID_PARAMS
    );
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

#[test]
fn manual_is_one_holder_renewed_at_20hz_and_stops_with_the_client() {
    let mut h = Harness::new(2, 2);
    h.run(600);
    h.request(
        1,
        Command::Hello {
            name: "console-A".into(),
        },
    );
    let take = h.request(1, Command::ManualTake { blimp: "b1".into() });
    let r: api::CommandResult = serde_json::from_value(h.run_until(take, 1000).unwrap()).unwrap();
    assert!(r.confirmed);
    assert_eq!(h.fakes[0].mode, Mode::Manual);
    assert!(h.pins.contains(&Outbound::Pin(h.fakes[0].mac)));
    // It starts from where the blimp is (telemetry height 2.0), not from zero.
    assert_eq!(h.fakes[0].last_control.unwrap().manual.height_sp, 2.0);
    // A second client is refused and told who holds it.
    h.request(
        2,
        Command::Hello {
            name: "script-B".into(),
        },
    );
    let other = h.request(2, Command::ManualTake { blimp: "b1".into() });
    let e = h.replies.remove(&other).unwrap().unwrap_err();
    assert_eq!(e.code, codes::LEASE_HELD);
    assert!(e.message.contains("console-A"), "{}", e.message);
    let drive = h.request(
        2,
        Command::ManualInput {
            blimp: "b1".into(),
            inputs: ManualInputs::default(),
        },
    );
    assert_eq!(
        h.replies.remove(&drive).unwrap().unwrap_err().code,
        codes::LEASE_HELD
    );
    // Inputs of the holder reach the blimp; renewals run at >= 20 Hz.
    let inp = ManualInputs {
        height_sp: 3.5,
        yaw_sp: 1.0,
        fx: 2.0,
        aux: 0.0,
    };
    let ok = h.request(
        1,
        Command::ManualInput {
            blimp: "b1".into(),
            inputs: inp,
        },
    );
    assert!(h.replies.remove(&ok).unwrap().is_ok());
    let before = h.fakes[0].controls;
    h.run(1000);
    let per_s = h.fakes[0].controls - before;
    assert!(per_s >= 20, "{per_s} lease renewals in 1 s");
    let c = h.fakes[0].last_control.unwrap();
    assert_eq!(c.manual.height_sp, 3.5);
    assert_eq!(c.manual.fx, 1.0, "forward is clamped to 1");
    assert_eq!(
        h.fakes[1].controls, 0,
        "only the held blimp gets Control frames"
    );
    // The holder disconnects: the stream stops, the pin is released.
    h.input(Input::ClientGone(1));
    let at = h.fakes[0].controls;
    h.run(500);
    assert_eq!(h.fakes[0].controls, at);
    assert!(h.pins.contains(&Outbound::Unpin(h.fakes[0].mac)));
    assert!(h.view("b1").lease.is_none());
    // Now B may take it.
    let take_b = h.request(2, Command::ManualTake { blimp: "b1".into() });
    assert!(h.run_until(take_b, 1000).is_ok());
    assert_eq!(h.view("b1").lease.unwrap().holder, "script-B");
}

#[test]
fn release_hands_back_and_confirms_the_mode() {
    let mut h = Harness::new(1, 1);
    h.run(600);
    let t = h.request(1, Command::ManualTake { blimp: "1".into() });
    h.run_until(t, 1000).unwrap();
    let r = h.request(
        1,
        Command::ManualRelease {
            blimp: "b1".into(),
            mode: Mode::AutoGoal,
        },
    );
    let res: api::CommandResult = serde_json::from_value(h.run_until(r, 1000).unwrap()).unwrap();
    assert!(res.confirmed);
    assert_eq!(h.fakes[0].mode, Mode::AutoGoal);
    let at = h.fakes[0].controls;
    h.run(300);
    assert_eq!(h.fakes[0].controls, at, "no renewals after release");
}

#[test]
fn commands_retry_then_report_unconfirmed_and_refuse_without_link() {
    let mut h = Harness::new(2, 2);
    h.run(600);
    let ok = h.request(
        1,
        Command::SetMode {
            blimp: "b2".into(),
            mode: Mode::AutoBalloon,
        },
    );
    let rs: Vec<api::CommandResult> =
        serde_json::from_value(h.run_until(ok, 500).unwrap()).unwrap();
    let r = &rs[0];
    assert!(r.confirmed);
    assert_eq!(r.attempts, 1);
    assert_eq!(h.fakes[1].mode, Mode::AutoBalloon);
    // A silent blimp: retried with backoff, then reported unconfirmed.
    h.fakes[0].dead = true;
    let sent_before = h.sent.len();
    let bad = h.request(1, Command::Stop { blimp: "b1".into() });
    let rs: Vec<api::CommandResult> =
        serde_json::from_value(h.run_until(bad, 5000).unwrap()).unwrap();
    let r = &rs[0];
    assert!(!r.confirmed);
    let tries = h.sent[sent_before..]
        .iter()
        .filter(|t| t.body == Body::Stop)
        .count();
    assert!((3..=10).contains(&tries), "{tries} attempts in 3 s");
    // Retransmissions keep the seq (the blimp acts once).
    let seqs: std::collections::BTreeSet<u16> = h.sent[sent_before..]
        .iter()
        .filter(|t| t.body == Body::Stop)
        .map(|t| t.seq)
        .collect();
    assert_eq!(seqs.len(), 1);
    // Without a link, commands are refused at once with a typed error.
    h.input(Input::Link(Inbound::Down {
        link: 0,
        reason: "unplugged".into(),
    }));
    let r = h.request(
        1,
        Command::SetMode {
            blimp: "b2".into(),
            mode: Mode::Auto,
        },
    );
    assert_eq!(
        h.replies.remove(&r).unwrap().unwrap_err().code,
        codes::LINK_DOWN
    );
    let r = h.request(
        1,
        Command::SetMode {
            blimp: "nobody".into(),
            mode: Mode::Auto,
        },
    );
    h.input(Input::Link(Inbound::Up {
        link: 0,
        hello: hello(),
        name: "fake".into(),
    }));
    let r2 = h.request(
        1,
        Command::SetMode {
            blimp: "nobody".into(),
            mode: Mode::Auto,
        },
    );
    assert!(h.replies.remove(&r).unwrap().is_err());
    assert_eq!(
        h.replies.remove(&r2).unwrap().unwrap_err().code,
        codes::UNKNOWN_BLIMP
    );
}

#[test]
fn estop_bursts_then_confirms_each_blimp_and_backs_off_from_the_unreachable() {
    let mut h = Harness::new(4, 4);
    h.run(600);
    h.fakes[3].dead = true;
    let t = h.request(1, Command::ManualTake { blimp: "b1".into() });
    h.run_until(t, 1000).unwrap();
    let before = h.sent.len();
    let req = h.request(1, Command::EstopAll);
    let burst = h.sent[before..]
        .iter()
        .filter(|t| t.dest == Dest::Broadcast && t.body == Body::EStop(EStopAction::Latch))
        .count();
    assert_eq!(burst, 15);
    assert!(
        h.sent[before..]
            .iter()
            .all(|t| t.priority == mochi_proto::serial::Priority::EStop)
    );
    let rep: api::EstopReport = serde_json::from_value(h.run_until(req, 8000).unwrap()).unwrap();
    assert_eq!(rep.confirmed, vec!["b1", "b2", "b3"]);
    assert_eq!(rep.unreachable, vec!["b4"]);
    // Backoff: over 5 s the unreachable blimp got a handful of unicasts, not hundreds.
    let to_dead = h.sent[before..]
        .iter()
        .filter(|t| t.dest == Dest::Unicast(h.fakes[3].mac))
        .count();
    assert!(
        (3..=15).contains(&to_dead),
        "{to_dead} frames to the unreachable blimp"
    );
    assert!(
        h.fakes[..3]
            .iter()
            .all(|f| f.state == FlightState::EStopped)
    );
    assert!(h.view("b1").lease.is_none(), "e-stop ends leases");
    assert_eq!(h.view("b4").estop, "unreachable");
    // Latched: Manual is refused until release.
    let t = h.request(1, Command::ManualTake { blimp: "b2".into() });
    assert_eq!(h.replies.remove(&t).unwrap().unwrap_err().code, codes::BUSY);
    let rel = h.request(1, Command::EstopRelease);
    let res: Vec<api::CommandResult> =
        serde_json::from_value(h.run_until(rel, 5000).unwrap()).unwrap();
    assert_eq!(res.iter().filter(|r| r.confirmed).count(), 3);
    assert!(
        h.fakes[..3]
            .iter()
            .all(|f| f.state != FlightState::EStopped)
    );
    assert!(!h.st.snapshot(h.now).estop_latched);
}

/// A parameter request to the blimps `sel` names.
fn params(sel: &str, plan: ParamPlan) -> Command {
    Command::Params {
        blimps: vec![sel.into()],
        plan,
    }
}

/// Set `values` on the blimps `sel` names, storing them when `commit`.
fn set_params(sel: &str, values: Vec<(u16, Value)>, commit: bool) -> Command {
    params(sel, ParamPlan::Set { values, commit })
}

fn push_values() -> Vec<(u16, Value)> {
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

/// Two dongles (channels 1 and 6) and blimps on channels 1, 6 and 11 (no dongle there).
struct Multi {
    st: SwarmState,
    now: Millis,
    /// (link, fake) pairs: the fake sits on that link's channel.
    fakes: Vec<(usize, FakeBlimp)>,
    /// Frames each link carried.
    carried: Vec<Vec<Outbound>>,
    replies: Replies,
    next_req: ReqId,
}

impl Multi {
    fn new() -> Self {
        let mut r = Roster::empty(1);
        for (k, ch) in [(1u8, 1u8), (2, 6), (3, 11), (4, 6)] {
            r.add(Member {
                name: format!("b{k}"),
                id: k,
                mac: crate::fake::fake_mac(k),
                channel: ch,
            })
            .unwrap();
        }
        let mut st = SwarmState::new(r, Timing::default(), 1);
        assert_eq!(st.add_link("d0".into(), caps()), 0);
        assert_eq!(st.add_link("d1".into(), caps()), 1);
        let mut m = Multi {
            st,
            now: 0,
            fakes: vec![
                (0, FakeBlimp::new(1)),
                (1, FakeBlimp::new(2)),
                (1, FakeBlimp::new(4)),
            ],
            carried: vec![Vec::new(), Vec::new()],
            replies: HashMap::new(),
            next_req: 1,
        };
        for (link, ch) in [(0usize, 1u8), (1, 6)] {
            let mut h = hello();
            h.channel = ch;
            h.mac = Mac([9, 9, 9, 9, 9, link as u8]);
            m.input(Input::LinkAt(
                link,
                Inbound::Up {
                    link,
                    hello: h,
                    name: format!("d{link}"),
                },
            ));
        }
        m
    }

    fn input(&mut self, i: Input) {
        let mut out = Vec::new();
        self.st.handle(i, self.now, &mut out);
        let mut queue: VecDeque<Output> = out.into();
        while let Some(o) = queue.pop_front() {
            match o {
                Output::Link(msg) => {
                    let links: Vec<usize> = match self.st.route(&msg) {
                        Route::Link(k) => vec![k],
                        Route::All => vec![0, 1],
                        Route::Nowhere => vec![],
                    };
                    for k in links {
                        self.carried[k].push(msg.clone());
                        let Outbound::Radio(tx) = &msg else { continue };
                        let mut answers = Vec::new();
                        for (l, f) in self.fakes.iter_mut() {
                            if *l == k {
                                answers.extend(f.receive(tx.dest, &header_of(tx), &tx.body));
                            }
                        }
                        for a in answers {
                            let mut o2 = Vec::new();
                            self.st
                                .handle(Input::LinkAt(k, Inbound::Radio(a)), self.now, &mut o2);
                            queue.extend(o2);
                        }
                    }
                }
                Output::Reply { req, result } => {
                    self.replies.insert(req, result);
                }
                _ => {}
            }
        }
    }

    fn request(&mut self, cmd: Command) -> ReqId {
        let req = self.next_req;
        self.next_req += 1;
        self.input(Input::Request {
            client: 1,
            req,
            cmd,
        });
        req
    }

    fn unicasts_to(&self, link: usize, mac: Mac) -> usize {
        self.carried[link]
            .iter()
            .filter(|m| matches!(m, Outbound::Radio(tx) if tx.dest == Dest::Unicast(mac)))
            .count()
    }
}

impl Drive for Multi {
    fn run(&mut self, ms: u64) {
        for _ in 0..ms / 10 {
            self.now += 10;
            if self.now.is_multiple_of(100) {
                for k in 0..self.fakes.len() {
                    let f = if self.now.is_multiple_of(500) {
                        self.fakes[k].1.heartbeat()
                    } else {
                        self.fakes[k].1.telemetry()
                    };
                    let link = self.fakes[k].0;
                    self.input(Input::LinkAt(link, Inbound::Radio(f)));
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
fn with_two_dongles_each_blimp_is_reached_through_the_dongle_on_its_roster_channel() {
    let mut m = Multi::new();
    m.run(1500);
    let b2 = crate::fake::fake_mac(2);
    let b1 = crate::fake::fake_mac(1);
    // Routes: unicasts and pins to the blimp's link, broadcasts to every link.
    let uni = |mac| {
        Outbound::Radio(RadioTx {
            dest: Dest::Unicast(mac),
            dst_id: 1,
            swarm: 1,
            priority: mochi_proto::serial::Priority::Command,
            seq: 0,
            ack: 0,
            ack_bits: 0,
            tag: 0,
            body: Body::Stop,
        })
    };
    assert_eq!(m.st.route(&uni(b1)), Route::Link(0));
    assert_eq!(m.st.route(&uni(b2)), Route::Link(1));
    assert_eq!(m.st.route(&Outbound::Pin(b2)), Route::Link(1));
    assert_eq!(m.st.route(&uni(crate::fake::fake_mac(3))), Route::Nowhere);
    assert_eq!(m.st.route(&uni(Mac([7; 6]))), Route::All);
    // A mode switch of b2 is confirmed through link 1 and never sent on link 0.
    let req = m.request(Command::SetMode {
        blimp: "b2".into(),
        mode: Mode::Stop,
    });
    let rs: Vec<api::CommandResult> =
        serde_json::from_value(m.run_until(req, 3000).unwrap()).unwrap();
    let r = &rs[0];
    assert!(r.confirmed, "{r:?}");
    assert!(m.unicasts_to(1, b2) >= 1);
    assert_eq!(m.unicasts_to(0, b2), 0);
    // b3's channel 11 has no dongle: refused, naming the channel.
    let req = m.request(Command::SetMode {
        blimp: "b3".into(),
        mode: Mode::Stop,
    });
    let e = m.run_until(req, 100).unwrap_err();
    assert_eq!(e.code, codes::LINK_DOWN);
    assert!(e.message.contains("channel 11"), "{}", e.message);
    // The snapshot lists both links and says which link serves which blimp.
    let s = m.st.snapshot(m.now);
    assert_eq!(s.links.len(), 2);
    assert_eq!(s.links[1].channel, Some(6));
    let li = |n: &str| {
        s.blimps
            .iter()
            .find(|b| b.name.as_deref() == Some(n))
            .unwrap()
            .link_index
    };
    assert_eq!(
        (li("b1"), li("b2"), li("b3"), li("b4")),
        (Some(0), Some(1), None, Some(1))
    );
    // Airtime: one entry per channel with its link and blimps.
    let a6 = s.airtime.iter().find(|a| a.channel == 6).unwrap();
    assert_eq!((a6.link, a6.blimps), (Some(1), 2));
    assert!(a6.used_fps > 15.0 && !a6.throttled, "{a6:?}");
}

#[test]
fn an_estop_goes_to_every_dongle_and_is_confirmed_by_blimps_on_both() {
    let mut m = Multi::new();
    m.run(1000);
    let req = m.request(Command::EstopAll);
    let broadcasts = |m: &Multi, k: usize| {
        m.carried[k]
            .iter()
            .filter(|o| matches!(o, Outbound::Radio(tx) if tx.dest == Dest::Broadcast))
            .count()
    };
    assert!(broadcasts(&m, 0) >= 1 && broadcasts(&m, 0) == broadcasts(&m, 1));
    let rep: api::EstopReport = serde_json::from_value(m.run_until(req, 6000).unwrap()).unwrap();
    for n in ["b1", "b2", "b4"] {
        assert!(rep.confirmed.iter().any(|c| c == n), "{rep:?}");
    }
    // b3 (no dongle on its channel) cannot confirm.
    assert_eq!(rep.unreachable, vec!["b3".to_string()]);
}

#[test]
fn a_blimp_whose_dongle_is_down_is_refused_with_the_link_named() {
    let mut m = Multi::new();
    m.run(600);
    m.input(Input::LinkAt(
        1,
        Inbound::Down {
            link: 1,
            reason: "unplugged".into(),
        },
    ));
    let req = m.request(Command::ManualTake { blimp: "b2".into() });
    let e = m.run_until(req, 100).unwrap_err();
    assert_eq!(e.code, codes::LINK_DOWN);
    assert!(
        e.message.contains("d1") && e.message.contains("down"),
        "{}",
        e.message
    );
    // b1 on the other dongle is still driven.
    let req = m.request(Command::SetMode {
        blimp: "b1".into(),
        mode: Mode::Stop,
    });
    assert!(m.run_until(req, 3000).is_ok());
}

// ---- airtime ---------------------------------------------------------------------------

/// Six blimps on a small channel: 95 frames/s, a budget of 57.
fn small_channel() -> Harness {
    let mut h = Harness::new(6, 6);
    h.st.set_airtime(crate::airtime::AirtimeConfig {
        capacity_fps: 95.0,
        ..Default::default()
    });
    h
}

fn telemetry_rates_sent(h: &Harness, mac: Mac) -> Vec<u8> {
    h.sent
        .iter()
        .filter(|tx| tx.dest == Dest::Unicast(mac))
        .filter_map(|tx| match tx.body {
            Body::TelemetryRate { hz } => Some(hz),
            _ => None,
        })
        .collect()
}

#[test]
fn a_channel_over_its_budget_lowers_telemetry_and_restores_it_when_load_falls() {
    // Six blimps at 10 frames/s (8 telemetry + 2 heartbeat) on the small channel demand
    // 6 × (2 + 10 nominal) = 72: throttled to ⌊(57 − 12) / 6⌋ = 7 Hz at first; the rate
    // commands and their acknowledgements cost air too, so it may settle lower. These fakes
    // ignore the rate, so the plan never sees relief.
    let mut h = small_channel();
    h.run(1100);
    let a = h.st.snapshot(h.now).airtime;
    assert_eq!(a.len(), 1);
    assert!(a[0].throttled, "{a:?}");
    assert_eq!(a[0].telemetry_hz, 7.0);
    h.run(2000);
    let a = h.st.snapshot(h.now).airtime;
    assert!(
        a[0].throttled && (4.0..=7.0).contains(&a[0].telemetry_hz),
        "{a:?}"
    );
    for k in 1..=6 {
        let rates = telemetry_rates_sent(&h, crate::fake::fake_mac(k));
        // Each blimp was told each new level once, going down, ending at the plan's level.
        assert_eq!(rates[0], 7, "b{k}: {rates:?}");
        assert!(rates.windows(2).all(|w| w[1] < w[0]), "b{k}: {rates:?}");
        assert_eq!(f32::from(*rates.last().unwrap()), a[0].telemetry_hz);
    }
    let level = a[0].telemetry_hz as u8;
    assert!(h.events.iter().any(|e| e.kind == "airtime_throttle"));
    // Four blimps leave: 2 × 12 = 24 < 47.5 (50 %): restored to their nominal 10 Hz.
    for k in 2..6 {
        h.fakes[k].dead = true;
    }
    h.run(5000);
    let a = h.st.snapshot(h.now).airtime;
    assert!(!a[0].throttled, "{a:?}");
    let r1 = telemetry_rates_sent(&h, crate::fake::fake_mac(1));
    assert_eq!(r1.last(), Some(&10), "{r1:?}");
    // The dead ones were not told anything more (retries of the last level aside).
    let mut r6 = telemetry_rates_sent(&h, crate::fake::fake_mac(6));
    r6.dedup();
    assert!(!r6.contains(&10), "{r6:?}");
    let _ = level;
    assert!(h.events.iter().any(|e| e.kind == "airtime_restore"));
}

#[test]
fn a_blimp_held_in_manual_keeps_its_full_telemetry_rate() {
    let mut h = small_channel();
    h.run(600);
    let req = h.request(1, Command::ManualTake { blimp: "b1".into() });
    h.run_until(req, 3000).unwrap();
    h.run(3000);
    let a = h.st.snapshot(h.now).airtime;
    assert!(a[0].throttled, "{a:?}");
    // The 25 Hz Manual stream (and its acknowledgements) costs the others: lower than
    // without it (7 Hz).
    assert!(a[0].telemetry_hz < 7.0, "{a:?}");
    assert!(telemetry_rates_sent(&h, crate::fake::fake_mac(1)).is_empty());
    assert!(!telemetry_rates_sent(&h, crate::fake::fake_mac(2)).is_empty());
}

#[test]
fn a_known_telem_hz_parameter_is_the_nominal_rate() {
    let mut h = small_channel();
    h.run(600);
    // The operator set telem_hz = 4 on every blimp: demand 6 × (2 + 4) = 36 < 60.
    let telem_hz = mochi_params::ids::TELEM_HZ.id();
    let req = h.request(1, set_params("all", vec![(telem_hz, Value::I32(4))], false));
    h.run_until(req, 10_000).unwrap();
    // Once the push's own traffic has left the 4 s window, the demand is under 50 %.
    h.run(6000);
    let a = h.st.snapshot(h.now).airtime;
    assert!(!a[0].throttled, "{a:?}");
    assert_eq!(a[0].telemetry_hz, 4.0);
}

// ---- honest capabilities ---------------------------------------------------------------

/// What the legacy transceiver declares (crates/legacy): transmit only, 1 slot at 3 Hz.
fn legacy_caps() -> Capabilities {
    Capabilities {
        transmit: true,
        max_telemetry_hz: Some(3.0),
        telemetry_slots: Some(1),
        ..Capabilities::default()
    }
}

#[test]
fn the_snapshot_shows_each_links_limits() {
    let mut h = Harness::with_caps(2, 2, legacy_caps());
    h.run(600);
    let s = h.st.snapshot(h.now);
    let c = s.links[0].capabilities;
    assert_eq!(
        (c.max_telemetry_hz, c.telemetry_slots),
        (Some(3.0), Some(1))
    );
    assert!(!c.leases && !c.confirmations && !c.read_back);
    assert_eq!(h.view("b1").link_index, Some(0));
    // JSON of an older station (no limits) still parses.
    let old: api::Capabilities = serde_json::from_value(json!({
        "transmit": true, "leases": true, "confirmations": true, "read_back": true,
        "commit": true, "seek": false, "authenticated": true
    }))
    .unwrap();
    assert_eq!(old.max_telemetry_hz, None);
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
fn without_confirmations_a_command_is_sent_once_and_answered_as_unconfirmed() {
    let mut h = Harness::with_caps(2, 2, legacy_caps());
    h.run(600);
    let req = h.request(
        1,
        Command::SetMode {
            blimp: "b2".into(),
            mode: Mode::AutoBalloon,
        },
    );
    let rs: Vec<api::CommandResult> =
        serde_json::from_value(h.run_until(req, 20).unwrap()).unwrap();
    let r = &rs[0];
    assert!(!r.confirmed);
    assert_eq!(r.detail.as_deref(), Some("sent; this link cannot confirm"));
    h.run(3000);
    let n = h
        .sent
        .iter()
        .filter(|t| matches!(t.body, Body::SetMode(_)))
        .count();
    assert_eq!(n, 1, "no retries on a link that cannot confirm");
    assert!(!h.events.iter().any(|e| e.kind == "unconfirmed"));
    // Manual stays allowed, answered the same way (a deliberate choice).
    let req = h.request(1, Command::ManualTake { blimp: "b1".into() });
    let r: api::CommandResult = serde_json::from_value(h.run_until(req, 20).unwrap()).unwrap();
    assert!(!r.confirmed);
    assert_eq!(r.detail.as_deref(), Some("sent; this link cannot confirm"));
    assert!(h.events.iter().any(|e| e.kind == "manual_no_lease"));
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

#[test]
fn on_a_link_that_cannot_confirm_an_estop_is_sent_and_reported_as_such_not_as_unreachable() {
    let mut h = Harness::with_caps(2, 2, legacy_caps());
    h.run(600);
    let before = h.sent.len();
    let req = h.request(1, Command::EstopAll);
    // Answered at once: nothing to wait for on this link.
    let rep: api::EstopReport = serde_json::from_value(h.run_until(req, 50).unwrap()).unwrap();
    assert!(rep.confirmed.is_empty());
    assert!(rep.unreachable.is_empty(), "{:?}", rep.unreachable);
    assert_eq!(rep.unconfirmed, vec!["b1", "b2"]);
    assert!(
        h.sent[before..]
            .iter()
            .any(|t| t.dest == Dest::Broadcast && t.body == Body::EStop(EStopAction::Latch)),
        "the burst still goes out"
    );
    assert_eq!(h.view("b1").estop, "sent");
    assert!(h.st.snapshot(h.now).estop_latched);
    assert!(
        h.events
            .iter()
            .any(|e| e.kind == "estop_report" && e.message.contains("cannot confirm")),
        "the event log says so"
    );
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
fn whole_table() -> Vec<(u16, Value)> {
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

fn bank_with(values: &[(u16, Value)]) -> Params {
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
        assert_eq!(frames.len(), batches + 1, "the batches and one commit");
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
    assert!(
        !h.sent.iter().any(|t| matches!(t.body, Body::ParamCommit)),
        "nothing committed"
    );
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
    // The first batch is applied, then the blimp falls silent (its answer is lost too).
    h.drop = vec![(Kind::ParamBatchResult as u8, 1)];
    let req = h.request(1, set_params("b1", values, true));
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
