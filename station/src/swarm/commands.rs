//! Confirmed commands: each frame sent to a blimp waits for its acknowledgement or for the
//! heartbeat that shows its effect, retried with backoff until a deadline; the commands of one
//! request form a group, answered once every member is confirmed or given up.
//!
//! [`Commands`] is one blimp's commands in flight (`handle(input, now) -> outputs`);
//! [`Groups`] collects their results per request. The swarm state sends the frames and
//! answers the requests.

use mochi_proto::radio::Kind;

use super::*;

/// What confirms a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Expect {
    /// The blimp acknowledged the frame, or its heartbeat shows this mode.
    Mode(Mode),
    /// Acknowledged, or the heartbeat shows it no longer e-stopped.
    Released,
    /// Acknowledged, or the heartbeat shows it stopped.
    Stopped,
    /// A ServiceResult.
    Service,
    /// Only the acknowledgement (e.g. a telemetry rate).
    Acked,
}

impl Expect {
    /// Whether heartbeat `hb` shows the command's effect.
    fn shown_by(self, hb: &Heartbeat) -> bool {
        match self {
            Expect::Mode(m) => hb.mode == m,
            Expect::Released => hb.state != FlightState::EStopped,
            Expect::Stopped => hb.mode == Mode::Stop,
            Expect::Service | Expect::Acked => false,
        }
    }

    /// Whether the frame's acknowledgement confirms it (a service request waits for its
    /// result).
    fn by_ack(self) -> bool {
        !matches!(self, Expect::Service)
    }
}

#[derive(Debug, Clone)]
struct PendingCmd {
    group: u64,
    body: Body,
    seq: u16,
    attempts: u32,
    backoff: Backoff,
    next_at: Millis,
    started: Millis,
    deadline: Millis,
    expect: Expect,
}

impl PendingCmd {
    fn end(self, confirmed: bool, detail: Option<String>, now: Millis) -> Ended {
        Ended {
            group: self.group,
            kind: self.body.kind(),
            confirmed,
            attempts: self.attempts,
            elapsed_ms: now.saturating_sub(self.started),
            detail,
        }
    }
}

/// A command that ended: confirmed, given up, superseded or aborted.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Ended {
    /// The group it belongs to.
    pub(super) group: u64,
    /// What it was.
    pub(super) kind: Kind,
    /// Confirmed by the blimp.
    pub(super) confirmed: bool,
    /// Transmissions, the first included.
    pub(super) attempts: u32,
    /// From the first transmission to the end.
    pub(super) elapsed_ms: Millis,
    /// Why it ended, when not plainly confirmed.
    pub(super) detail: Option<String>,
}

/// An input of a blimp's commands.
#[derive(Debug, Clone, Copy)]
pub(super) enum CmdInput<'a> {
    /// The acknowledgement fields of a frame from the blimp.
    Acks {
        /// Newest sequence number acknowledged.
        ack: u16,
        /// The acknowledgement window below it.
        bits: u32,
    },
    /// A heartbeat: evidence of the mode or state a command asked for.
    Heartbeat(&'a Heartbeat),
    /// The result of a service request.
    ServiceResult(ServiceStatus),
    /// Time passed: retries and deadlines.
    Tick,
    /// Give every command up, for this reason (the e-stop makes them moot).
    Abort(&'a str),
}

/// An output of a blimp's commands.
// A resend carries a radio body (up to a parameter batch); outputs live only until the swarm
// state carries them out, so boxing would only add an allocation per retry.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub(super) enum CmdOutput {
    /// Retransmit `body` with its original `seq`.
    Resend {
        /// The frame.
        body: Body,
        /// Its sequence number.
        seq: u16,
    },
    /// A command ended.
    Ended(Ended),
}

/// One blimp's commands in flight, in the order they were sent.
#[derive(Debug, Clone, Default)]
pub(super) struct Commands {
    pending: Vec<PendingCmd>,
}

impl Commands {
    /// Ends the pending command of `kind`, which a newer one replaces.
    pub(super) fn supersede(&mut self, kind: Kind, now: Millis) -> Option<Ended> {
        let p = self.pending.iter().position(|c| c.body.kind() == kind)?;
        let c = self.pending.remove(p);
        Some(c.end(false, Some("superseded by a newer command".into()), now))
    }

    /// Tracks `body`, just sent as `seq` at `now`, for `group`: retried with `backoff` until
    /// `deadline`, confirmed as `expect` says.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn push(
        &mut self,
        group: u64,
        body: Body,
        seq: u16,
        expect: Expect,
        backoff: Backoff,
        deadline: Millis,
        now: Millis,
    ) {
        self.pending.push(PendingCmd {
            group,
            body,
            seq,
            attempts: 1,
            backoff,
            next_at: now + backoff.delay(1),
            started: now,
            deadline,
            expect,
        });
    }

    /// Ends the command pushed last, unconfirmed, with `detail` (a link that cannot confirm).
    pub(super) fn end_last(&mut self, detail: &str, now: Millis) -> Option<Ended> {
        let c = self.pending.pop()?;
        Some(c.end(false, Some(detail.into()), now))
    }

    /// Number of commands in flight.
    #[cfg(test)]
    pub(super) fn len(&self) -> usize {
        self.pending.len()
    }

    /// Takes one input at `now`; the outputs are in the order of the commands.
    pub(super) fn handle(&mut self, input: CmdInput<'_>, now: Millis) -> Vec<CmdOutput> {
        let mut out = Vec::new();
        match input {
            CmdInput::Acks { ack, bits } => {
                self.end_where(
                    |c| c.expect.by_ack() && PeerLink::is_acked_by(c.seq, ack, bits),
                    now,
                    &mut out,
                );
            }
            CmdInput::Heartbeat(hb) => {
                self.end_where(|c| c.expect.shown_by(hb) && c.attempts > 0, now, &mut out);
            }
            CmdInput::ServiceResult(status) => {
                if let Some(p) = self
                    .pending
                    .iter()
                    .position(|c| matches!(c.expect, Expect::Service))
                {
                    let ok = matches!(status, ServiceStatus::Started | ServiceStatus::Done);
                    let c = self.pending.remove(p);
                    out.push(CmdOutput::Ended(c.end(
                        ok,
                        Some(format!("{status:?}")),
                        now,
                    )));
                }
            }
            CmdInput::Tick => {
                let mut k = 0;
                while k < self.pending.len() {
                    let c = &mut self.pending[k];
                    if now >= c.deadline {
                        let detail = format!("no confirmation after {} attempts", c.attempts);
                        let c = self.pending.remove(k);
                        out.push(CmdOutput::Ended(c.end(false, Some(detail), now)));
                        continue;
                    }
                    if now >= c.next_at {
                        out.push(CmdOutput::Resend {
                            body: c.body.clone(),
                            seq: c.seq,
                        });
                        c.attempts += 1;
                        c.next_at = now + c.backoff.delay(sent(c.attempts));
                    }
                    k += 1;
                }
            }
            CmdInput::Abort(why) => {
                for c in self.pending.drain(..) {
                    out.push(CmdOutput::Ended(c.end(false, Some(why.into()), now)));
                }
            }
        }
        out
    }

    /// Ends, confirmed, every command `done` says.
    fn end_where(
        &mut self,
        done: impl Fn(&PendingCmd) -> bool,
        now: Millis,
        out: &mut Vec<CmdOutput>,
    ) {
        let mut k = 0;
        while k < self.pending.len() {
            if done(&self.pending[k]) {
                let c = self.pending.remove(k);
                out.push(CmdOutput::Ended(c.end(true, None, now)));
            } else {
                k += 1;
            }
        }
    }
}

#[derive(Debug, Clone)]
struct Group {
    req: Option<ReqId>,
    single: bool,
    waiting: usize,
    results: Vec<api::CommandResult>,
}

/// The commands of each request: answered once every member has ended.
#[derive(Debug, Clone)]
pub(super) struct Groups {
    open: HashMap<u64, Group>,
    next: u64,
}

impl Default for Groups {
    fn default() -> Self {
        Groups {
            open: HashMap::new(),
            next: 1,
        }
    }
}

impl Groups {
    /// A group of `waiting` commands answered to `req` (if any): with the one result when
    /// `single`, else with the list of results.
    pub(super) fn open(&mut self, req: Option<ReqId>, single: bool, waiting: usize) -> u64 {
        let g = self.next;
        self.next += 1;
        self.open.insert(
            g,
            Group {
                req,
                single,
                waiting,
                results: Vec::new(),
            },
        );
        g
    }

    /// Adds the result of one member of `group`; returns the answer when it was the last.
    pub(super) fn add(
        &mut self,
        group: u64,
        r: api::CommandResult,
    ) -> Option<(ReqId, Result<serde_json::Value, RpcError>)> {
        let g = self.open.get_mut(&group)?;
        g.results.push(r);
        g.waiting = g.waiting.saturating_sub(1);
        if g.waiting > 0 {
            return None;
        }
        let g = self.open.remove(&group)?;
        let req = g.req?;
        let v = if g.single {
            g.results.first().map(to_json).unwrap_or(Ok(json!(null)))
        } else {
            to_json(&g.results)
        };
        Some((req, v))
    }
}

impl SwarmState {
    pub(super) fn new_group(&mut self, req: Option<ReqId>, single: bool, waiting: usize) -> u64 {
        self.groups.open(req, single, waiting)
    }

    /// Send one command to blimp `i` in a group of its own, answered to `req` (if any).
    pub(super) fn start_one(
        &mut self,
        i: usize,
        req: Option<ReqId>,
        body: Body,
        expect: Expect,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let g = self.new_group(req, true, 1);
        self.start_cmd(i, g, body, expect, now, out);
    }

    /// Switch blimp `i` to `mode`, answered to `req` once it is confirmed.
    pub(super) fn start_mode(
        &mut self,
        i: usize,
        req: ReqId,
        mode: Mode,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        self.start_one(
            i,
            Some(req),
            Body::SetMode(mode),
            Expect::Mode(mode),
            now,
            out,
        );
    }

    pub(super) fn start_cmd(
        &mut self,
        i: usize,
        group: u64,
        body: Body,
        expect: Expect,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        // A newer command of the same kind replaces an older one still pending.
        if let Some(e) = self.blimps[i].cmds.supersede(body.kind(), now) {
            self.command_ended(i, e, now, out);
        }
        let seq = self.send_new(i, body.clone(), now, out);
        // Rate changes are not urgent: retried slowly, so that on a crowded channel their
        // retries do not add to the load they are meant to relieve.
        let backoff = match expect {
            Expect::Acked => retry_backoff(self.timing.retry_ms * 4, self.timing.retry_max_ms),
            _ => self.timing.command_backoff(),
        };
        let deadline = now + self.timing.command_deadline_ms;
        self.blimps[i]
            .cmds
            .push(group, body, seq, expect, backoff, deadline, now);
        // A link that cannot confirm (the legacy transceiver): sent once, answered at once,
        // never retried (a retry would repeat the original's canned sequences).
        if !self.caps_of(i).confirmations
            && let Some(e) = self.blimps[i]
                .cmds
                .end_last("sent; this link cannot confirm", now)
        {
            self.command_ended(i, e, now, out);
        }
    }

    /// Feed `input` to blimp `i`'s commands and carry out what they say.
    pub(super) fn commands_input(
        &mut self,
        i: usize,
        input: CmdInput<'_>,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        for o in self.blimps[i].cmds.handle(input, now) {
            match o {
                CmdOutput::Resend { body, seq } => self.send_seq(i, body, seq, now, out),
                CmdOutput::Ended(e) => self.command_ended(i, e, now, out),
            }
        }
    }

    /// A command of blimp `i` ended: an event when it was not confirmed, the answer of its
    /// request when it was the group's last.
    fn command_ended(&mut self, i: usize, e: Ended, now: Millis, out: &mut Vec<Output>) {
        let r = api::CommandResult {
            blimp: self.blimps[i].label(),
            confirmed: e.confirmed,
            attempts: e.attempts,
            elapsed_ms: e.elapsed_ms,
            detail: e.detail,
        };
        if !e.confirmed && self.caps_of(i).confirmations {
            self.blimp_event(
                i,
                now,
                "warn",
                "unconfirmed",
                |l| format!("{l}: {:?} not confirmed", e.kind),
                out,
            );
        }
        if let Some((req, result)) = self.groups.add(e.group, r) {
            out.push(Output::Reply { req, result });
        }
    }

    /// Retry blimp `i`'s pending commands when due; give up on those past their deadline.
    pub(super) fn commands_tick(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        self.commands_input(i, CmdInput::Tick, now, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::swarm::tests::{Drive, Harness, hello, legacy_caps};

    const RETRY: Backoff = Backoff {
        base_ms: 100,
        max_ms: 400,
        max_attempts: u8::MAX,
    };

    fn hb(mode: Mode, state: FlightState) -> Heartbeat {
        Heartbeat {
            mode,
            state,
            battery_mv: 3900,
            schema_hash: 0,
            active_hash: 0,
            stored_hash: 0,
            rx: 0,
            tx: 0,
            drops: 0,
            uptime_ms: 0,
            faults: 0,
        }
    }

    fn resends(out: &[CmdOutput]) -> Vec<u16> {
        out.iter()
            .filter_map(|o| match o {
                CmdOutput::Resend { seq, .. } => Some(*seq),
                CmdOutput::Ended(_) => None,
            })
            .collect()
    }

    fn ended(out: &[CmdOutput]) -> Vec<Ended> {
        out.iter()
            .filter_map(|o| match o {
                CmdOutput::Ended(e) => Some(e.clone()),
                CmdOutput::Resend { .. } => None,
            })
            .collect()
    }

    #[test]
    fn a_command_retries_with_backoff_then_gives_up_at_its_deadline() {
        let mut c = Commands::default();
        c.push(1, Body::Stop, 7, Expect::Stopped, RETRY, 1000, 0);
        let mut at = Vec::new();
        for now in (0..1000).step_by(10) {
            if !resends(&c.handle(CmdInput::Tick, now)).is_empty() {
                at.push(now);
            }
        }
        // After 100 ms, then 200 and 400 ms apart (the backoff doubles up to its cap).
        assert_eq!(at, vec![100, 300, 700]);
        let out = c.handle(CmdInput::Tick, 1000);
        let e = ended(&out);
        assert_eq!(e.len(), 1);
        assert!(!e[0].confirmed);
        assert_eq!(e[0].attempts, 4);
        assert_eq!(e[0].elapsed_ms, 1000);
        assert_eq!(
            e[0].detail.as_deref(),
            Some("no confirmation after 4 attempts")
        );
        assert_eq!(c.len(), 0);
        assert!(
            c.handle(CmdInput::Tick, 2000).is_empty(),
            "nothing left to send"
        );
    }

    #[test]
    fn an_acknowledgement_confirms_only_the_command_it_covers() {
        let mut c = Commands::default();
        c.push(1, Body::Stop, 10, Expect::Stopped, RETRY, 1000, 0);
        c.push(
            2,
            Body::SetMode(Mode::Auto),
            12,
            Expect::Mode(Mode::Auto),
            RETRY,
            1000,
            0,
        );
        // ack 12 with only its own bit: seq 10 stays pending.
        let out = c.handle(CmdInput::Acks { ack: 12, bits: 1 }, 50);
        let e = ended(&out);
        assert_eq!(e.len(), 1);
        assert_eq!((e[0].group, e[0].confirmed, e[0].elapsed_ms), (2, true, 50));
        assert_eq!(c.len(), 1);
        // The window's bit 2 is seq 10.
        let e = ended(&c.handle(
            CmdInput::Acks {
                ack: 12,
                bits: 0b100,
            },
            60,
        ));
        assert_eq!((e.len(), e[0].group), (1, 1));
    }

    #[test]
    fn a_heartbeat_that_shows_the_effect_confirms_without_an_acknowledgement() {
        let mut c = Commands::default();
        c.push(
            1,
            Body::SetMode(Mode::Land),
            3,
            Expect::Mode(Mode::Land),
            RETRY,
            1000,
            0,
        );
        let other = hb(Mode::Auto, FlightState::RandomWalk);
        assert!(c.handle(CmdInput::Heartbeat(&other), 10).is_empty());
        let land = hb(Mode::Land, FlightState::Landing);
        let e = ended(&c.handle(CmdInput::Heartbeat(&land), 20));
        assert_eq!(e.len(), 1);
        assert!(e[0].confirmed);
    }

    #[test]
    fn a_service_request_waits_for_its_result_not_for_the_acknowledgement() {
        let mut c = Commands::default();
        let req = ServiceRequest::CalibrateEsc;
        c.push(1, Body::Service(req), 5, Expect::Service, RETRY, 1000, 0);
        assert!(c.handle(CmdInput::Acks { ack: 5, bits: 1 }, 10).is_empty());
        let e = ended(&c.handle(CmdInput::ServiceResult(ServiceStatus::NotSafe), 20));
        assert_eq!(e.len(), 1);
        assert!(!e[0].confirmed, "a refused service is not confirmed");
        assert_eq!(e[0].detail.as_deref(), Some("NotSafe"));
    }

    #[test]
    fn a_newer_command_of_the_same_kind_supersedes_and_abort_ends_the_rest() {
        let mut c = Commands::default();
        c.push(
            1,
            Body::SetMode(Mode::Auto),
            1,
            Expect::Mode(Mode::Auto),
            RETRY,
            1000,
            0,
        );
        c.push(2, Body::Stop, 2, Expect::Stopped, RETRY, 1000, 0);
        assert!(c.supersede(Kind::Land, 5).is_none());
        let e = c
            .supersede(Kind::SetMode, 5)
            .expect("a SetMode was pending");
        assert_eq!(e.group, 1);
        assert_eq!(e.detail.as_deref(), Some("superseded by a newer command"));
        let e = ended(&c.handle(CmdInput::Abort("e-stop"), 6));
        assert_eq!(e.len(), 1);
        assert_eq!((e[0].group, e[0].detail.as_deref()), (2, Some("e-stop")));
        assert_eq!(c.len(), 0);
    }

    fn result(blimp: &str, confirmed: bool) -> api::CommandResult {
        api::CommandResult {
            blimp: blimp.into(),
            confirmed,
            attempts: 1,
            elapsed_ms: 0,
            detail: None,
        }
    }

    #[test]
    fn a_group_is_answered_once_with_every_members_result() {
        let mut g = Groups::default();
        let id = g.open(Some(9), false, 2);
        assert!(g.add(id, result("b1", true)).is_none());
        let (req, v) = g
            .add(id, result("b2", false))
            .expect("the last member answers");
        assert_eq!(req, 9);
        let v = v.expect("serialisable");
        assert_eq!(v.as_array().map(Vec::len), Some(2));
        assert_eq!(v[1]["blimp"], "b2");
        assert!(g.add(id, result("b3", true)).is_none(), "answered once");
        let one = g.open(Some(10), true, 1);
        let (_, v) = g.add(one, result("b1", true)).expect("answered");
        assert_eq!(v.expect("serialisable")["confirmed"], true);
        let silent = g.open(None, true, 1);
        assert!(
            g.add(silent, result("b1", true)).is_none(),
            "no request, no answer"
        );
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
}
