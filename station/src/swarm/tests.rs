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
    replies: HashMap<ReqId, Result<serde_json::Value, RpcError>>,
    events: Vec<api::Event>,
    sent: Vec<RadioTx>,
    pins: Vec<Outbound>,
    chaos: Option<Chaos>,
    next_req: ReqId,
    roster_changed: bool,
    held_back: Vec<RadioRx>,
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

fn caps() -> Capabilities {
    Capabilities {
        transmit: true,
        leases: true,
        confirmations: true,
        read_back: true,
        commit: true,
        seek: false,
        authenticated: true,
    }
}

impl Harness {
    fn new(n_roster: u8, n_fakes: u8) -> Self {
        let mut st = SwarmState::new(roster(n_roster), Timing::default(), 1);
        st.add_link("fake".into(), caps());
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
                Output::Progress { .. } => {}
                Output::RosterChanged => self.roster_changed = true,
            }
        }
    }

    /// Deliver a blimp frame to the state (with chaos: loss, duplication, reordering).
    fn deliver(&mut self, rx: RadioRx, queue: &mut VecDeque<Output>) {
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

    /// Advance time in 10 ms ticks; each blimp sends a heartbeat every 500 ms and telemetry
    /// every 100 ms.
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

    fn run_until(&mut self, req: ReqId, max_ms: u64) -> Result<serde_json::Value, RpcError> {
        let mut t = 0;
        while !self.replies.contains_key(&req) && t < max_ms {
            self.run(10);
            t += 10;
        }
        self.replies
            .remove(&req)
            .unwrap_or_else(|| panic!("no reply to {req} within {max_ms} ms"))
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

#[test]
fn roster_blimps_come_online_with_telemetry_and_go_offline() {
    let mut h = Harness::new(3, 3);
    assert!(!h.view("b1").online);
    h.run(600);
    let v = h.view("b2");
    assert!(v.online);
    assert_eq!(v.mode.as_deref(), Some("auto"));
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
    let req = h.request(
        1,
        Command::RosterAdd {
            mac: stranger.mac,
            name: None,
        },
    );
    let r: api::RosterEntry =
        serde_json::from_value(h.replies.remove(&req).unwrap().unwrap()).unwrap();
    // It keeps the id it already uses when that id is free.
    assert_eq!(r.id, 77);
    assert_eq!(r.name, "blimp-77");
    assert!(h.roster_changed);
    assert!(h.view("blimp-77").known);
    assert_eq!(h.st.roster().members.len(), 3);
    // Adopting twice is refused.
    let req = h.request(
        1,
        Command::RosterAdd {
            mac: stranger.mac,
            name: None,
        },
    );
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
    let r: api::CommandResult = serde_json::from_value(h.run_until(ok, 500).unwrap()).unwrap();
    assert!(r.confirmed);
    assert_eq!(r.attempts, 1);
    assert_eq!(h.fakes[1].mode, Mode::AutoBalloon);
    // A silent blimp: retried with backoff, then reported unconfirmed.
    h.fakes[0].dead = true;
    let sent_before = h.sent.len();
    let bad = h.request(1, Command::Stop { blimp: "b1".into() });
    let r: api::CommandResult = serde_json::from_value(h.run_until(bad, 5000).unwrap()).unwrap();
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
    let req = h.request(
        1,
        Command::Params {
            blimps: vec!["all".into()],
            plan: ParamPlan::Set {
                values: push_values(),
                commit: true,
            },
        },
    );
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
        let req = h.request(
            1,
            Command::Params {
                blimps: vec!["all".into()],
                plan: ParamPlan::Set {
                    values: push_values(),
                    commit: true,
                },
            },
        );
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
    let req = h.request(
        1,
        Command::Params {
            blimps: vec!["b1,b2".into()],
            plan: ParamPlan::Get { ids },
        },
    );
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
