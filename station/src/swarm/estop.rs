//! The e-stop: a latch that refuses commands until released, a burst of broadcasts, and a
//! confirmation from each blimp, retried per blimp until the deadline.
//!
//! [`EstopMark`] is one blimp's part (`handle(input, now) -> output`): pending until its
//! acknowledgement or a heartbeat shows it e-stopped, resent with backoff. [`Estop`] is the
//! swarm's latch and the operation that waits for every blimp, then reports. The swarm state
//! sends the frames and answers the request.

use super::*;

/// One blimp's part in the e-stop.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum EstopMark {
    /// No e-stop sent to it.
    None,
    /// Sent as `seq`, waiting for its confirmation; resent at `next_at`.
    Pending {
        seq: u16,
        attempts: u32,
        next_at: Millis,
        backoff: Backoff,
    },
    /// It confirmed.
    Confirmed,
    /// It did not confirm before the deadline.
    Unreachable,
    /// Sent, on a link whose blimps cannot confirm (the legacy link): neither confirmed nor
    /// unreachable, and not waited for.
    Unconfirmable,
}

/// An input of a blimp's e-stop.
#[derive(Debug, Clone, Copy)]
pub(super) enum MarkInput {
    /// The acknowledgement fields of a frame from the blimp.
    Acks {
        /// Newest sequence number acknowledged.
        ack: u16,
        /// The acknowledgement window below it.
        bits: u32,
    },
    /// A heartbeat showing this state.
    Heartbeat(FlightState),
    /// Time passed.
    Tick,
}

/// An output of a blimp's e-stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum MarkOutput {
    /// Resend the e-stop with its original `seq`.
    Resend(u16),
    /// The blimp confirmed.
    Confirmed,
}

impl EstopMark {
    /// The e-stop was sent as `seq` at `now`: waited for (retried with `backoff`) when the
    /// link can confirm.
    pub(super) fn sent(seq: u16, confirmable: bool, backoff: Backoff, now: Millis) -> Self {
        if confirmable {
            EstopMark::Pending {
                seq,
                attempts: 1,
                next_at: now + backoff.delay(1),
                backoff,
            }
        } else {
            EstopMark::Unconfirmable
        }
    }

    /// Still waiting for the blimp.
    pub(super) fn is_pending(&self) -> bool {
        matches!(self, EstopMark::Pending { .. })
    }

    /// Takes one input at `now`.
    pub(super) fn handle(&mut self, input: MarkInput, now: Millis) -> Option<MarkOutput> {
        let EstopMark::Pending {
            seq,
            attempts,
            next_at,
            backoff,
        } = self
        else {
            return None;
        };
        let confirmed = match input {
            MarkInput::Acks { ack, bits } => PeerLink::is_acked_by(*seq, ack, bits),
            MarkInput::Heartbeat(state) => state == FlightState::EStopped,
            MarkInput::Tick => {
                if now < *next_at {
                    return None;
                }
                *attempts += 1;
                *next_at = now + backoff.delay(sent(*attempts));
                return Some(MarkOutput::Resend(*seq));
            }
        };
        if !confirmed {
            return None;
        }
        *self = EstopMark::Confirmed;
        Some(MarkOutput::Confirmed)
    }

    /// As the API shows it.
    pub(super) fn view(&self) -> api::EstopState {
        match self {
            EstopMark::None => api::EstopState::None,
            EstopMark::Pending { .. } => api::EstopState::Pending,
            EstopMark::Confirmed => api::EstopState::Confirmed,
            EstopMark::Unreachable => api::EstopState::Unreachable,
            EstopMark::Unconfirmable => api::EstopState::Sent,
        }
    }
}

#[derive(Debug, Clone)]
struct EstopOp {
    req: Option<ReqId>,
    deadline: Millis,
    burst: u32,
}

/// The swarm's e-stop: the latch, and the operation waiting for every blimp's confirmation.
#[derive(Debug, Clone, Default)]
pub(super) struct Estop {
    latched: bool,
    op: Option<EstopOp>,
}

impl Estop {
    /// Latch, answering `req` when every blimp has confirmed or `deadline` passed; returns
    /// the request of an e-stop still waiting, which this one supersedes.
    pub(super) fn latch(
        &mut self,
        req: Option<ReqId>,
        burst: u32,
        deadline: Millis,
    ) -> Option<ReqId> {
        self.latched = true;
        let old = self.op.take().and_then(|op| op.req);
        self.op = Some(EstopOp {
            req,
            deadline,
            burst,
        });
        old
    }

    /// Release the latch; returns the request of an e-stop still waiting, which ends
    /// unanswered by its blimps.
    pub(super) fn release(&mut self) -> Option<ReqId> {
        self.latched = false;
        self.op.take().and_then(|op| op.req)
    }

    /// The latch is on: commands are refused.
    pub(super) fn latched(&self) -> bool {
        self.latched
    }

    /// An e-stop is waiting for confirmations.
    pub(super) fn waiting(&self) -> bool {
        self.op.is_some()
    }

    /// At `now`, with each blimp's mark: past the deadline the blimps still pending are
    /// unreachable; once none is pending, the report and the request it answers.
    pub(super) fn progress(
        &mut self,
        now: Millis,
        blimps: &mut [Blimp],
    ) -> Option<(Option<ReqId>, api::EstopReport)> {
        let op = self.op.as_ref()?;
        if now >= op.deadline {
            for b in blimps.iter_mut().filter(|b| b.estop.is_pending()) {
                b.estop = EstopMark::Unreachable;
            }
        }
        if blimps.iter().any(|b| b.estop.is_pending()) {
            return None;
        }
        let op = self.op.take()?;
        let mut rep = api::EstopReport {
            burst: op.burst,
            ..Default::default()
        };
        for b in blimps.iter() {
            match b.estop {
                EstopMark::Confirmed => rep.confirmed.push(b.label()),
                EstopMark::Unreachable => rep.unreachable.push(b.label()),
                EstopMark::Unconfirmable => rep.unconfirmed.push(b.label()),
                _ => {}
            }
        }
        Some((op.req, rep))
    }
}

impl SwarmState {
    pub(super) fn start_estop(&mut self, req: Option<ReqId>, now: Millis, out: &mut Vec<Output>) {
        let burst = self.timing.estop_burst.max(1);
        let deadline = now + self.timing.estop_deadline_ms;
        if let Some(r) = self.estop.latch(req, burst, deadline) {
            out.push(Output::Reply {
                req: r,
                result: Err(RpcError::new(codes::BUSY, "superseded by a new e-stop")),
            });
        }
        for _ in 0..burst {
            self.send_broadcast(Body::EStop(EStopAction::Latch), now, out);
        }
        let backoff = self.timing.command_backoff();
        for i in 0..self.blimps.len() {
            self.end_lease(i, "e-stop", now, out);
            // Pending commands are moot now.
            self.commands_input(i, CmdInput::Abort("e-stop"), now, out);
            let seq = self.send_new(i, Body::EStop(EStopAction::Latch), now, out);
            let confirmable = self.caps_of(i).confirmations;
            self.blimps[i].estop = EstopMark::sent(seq, confirmable, backoff, now);
        }
        self.event(
            now,
            "error",
            None,
            "estop",
            format!(
                "E-STOP ALL: {burst} broadcast frames, confirming {} blimps",
                self.blimps.len()
            ),
            out,
        );
        self.estop_progress(now, out);
    }

    /// Feed `input` to blimp `i`'s e-stop and carry out what it says.
    pub(super) fn estop_input(
        &mut self,
        i: usize,
        input: MarkInput,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        match self.blimps[i].estop.handle(input, now) {
            Some(MarkOutput::Resend(seq)) => {
                self.send_seq(i, Body::EStop(EStopAction::Latch), seq, now, out);
            }
            Some(MarkOutput::Confirmed) => self.estop_progress(now, out),
            None => {}
        }
    }

    pub(super) fn estop_progress(&mut self, now: Millis, out: &mut Vec<Output>) {
        let Some((req, rep)) = self.estop.progress(now, &mut self.blimps) else {
            return;
        };
        let msg = format!(
            "e-stop: {} confirmed, {} unreachable{}{}",
            rep.confirmed.len(),
            rep.unreachable.len(),
            if rep.unreachable.is_empty() {
                String::new()
            } else {
                format!(" ({})", rep.unreachable.join(", "))
            },
            if rep.unconfirmed.is_empty() {
                String::new()
            } else {
                format!(
                    ", {} sent on a link that cannot confirm ({})",
                    rep.unconfirmed.len(),
                    rep.unconfirmed.join(", ")
                )
            }
        );
        let lvl = if rep.unreachable.is_empty() {
            "warn"
        } else {
            "error"
        };
        self.event(now, lvl, None, "estop_report", msg, out);
        if let Some(req) = req {
            out.push(Output::Reply {
                req,
                result: to_json(&rep),
            });
        }
    }

    pub(super) fn refuse_if_latched(&self) -> Result<(), RpcError> {
        if self.estop.latched() {
            Err(RpcError::new(
                codes::BUSY,
                "e-stop is latched; release it first",
            ))
        } else {
            Ok(())
        }
    }

    /// Resend the e-stop to blimp `i` when its confirmation is due (per-blimp backoff).
    pub(super) fn estop_tick(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        // Only while an e-stop waits: a released one is not resent.
        if self.estop.waiting() {
            self.estop_input(i, MarkInput::Tick, now, out);
        }
    }

    /// Release the e-stop latch on every blimp: a broadcast, then a confirmed release to each
    /// blimp, answered to `req` once every one is confirmed or given up.
    pub(super) fn release_estop(
        &mut self,
        req: ReqId,
        now: Millis,
        out: &mut Vec<Output>,
    ) -> Result<Option<serde_json::Value>, RpcError> {
        self.can_transmit()?;
        if let Some(r) = self.estop.release() {
            out.push(Output::Reply {
                req: r,
                result: Err(RpcError::new(
                    codes::BUSY,
                    "e-stop released before every blimp confirmed",
                )),
            });
        }
        let n = self.blimps.len();
        for b in &mut self.blimps {
            b.estop = EstopMark::None;
        }
        self.send_broadcast(Body::EStop(EStopAction::Release), now, out);
        self.event(
            now,
            "warn",
            None,
            "estop_release",
            "e-stop released".into(),
            out,
        );
        if n == 0 {
            return Ok(Some(json!([])));
        }
        let g = self.new_group(Some(req), false, n);
        for i in 0..n {
            self.start_cmd(
                i,
                g,
                Body::EStop(EStopAction::Release),
                Expect::Released,
                now,
                out,
            );
        }
        Ok(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::swarm::tests::{Drive, Harness, legacy_caps};

    const RETRY: Backoff = Backoff {
        base_ms: 50,
        max_ms: 200,
        max_attempts: u8::MAX,
    };

    fn blimps(n: u8) -> Vec<Blimp> {
        (1..=n)
            .map(|k| Blimp::new(crate::fake::fake_mac(k), None, 10_000))
            .collect()
    }

    #[test]
    fn a_pending_mark_is_resent_with_backoff_until_its_own_acknowledgement() {
        let mut m = EstopMark::sent(40, true, RETRY, 0);
        let mut at = Vec::new();
        for now in (0..500).step_by(10) {
            if let Some(o) = m.handle(MarkInput::Tick, now) {
                assert_eq!(o, MarkOutput::Resend(40), "resent with its own seq");
                at.push(now);
            }
        }
        assert_eq!(at, vec![50, 150, 350]);
        assert_eq!(m.handle(MarkInput::Acks { ack: 41, bits: 1 }, 500), None);
        assert!(m.is_pending(), "another frame's acknowledgement");
        assert_eq!(
            m.handle(
                MarkInput::Acks {
                    ack: 41,
                    bits: 0b11
                },
                510
            ),
            Some(MarkOutput::Confirmed)
        );
        assert_eq!(m, EstopMark::Confirmed);
        assert_eq!(
            m.handle(MarkInput::Tick, 2000),
            None,
            "a confirmed mark is quiet"
        );
        assert_eq!(m.view(), api::EstopState::Confirmed);
    }

    #[test]
    fn a_heartbeat_in_estop_confirms_and_an_unconfirmable_link_is_not_waited_for() {
        let mut m = EstopMark::sent(1, true, RETRY, 0);
        assert_eq!(m.handle(MarkInput::Heartbeat(FlightState::Manual), 5), None);
        assert_eq!(
            m.handle(MarkInput::Heartbeat(FlightState::EStopped), 6),
            Some(MarkOutput::Confirmed)
        );
        let mut legacy = EstopMark::sent(1, false, RETRY, 0);
        assert!(!legacy.is_pending());
        assert_eq!(legacy.handle(MarkInput::Tick, 1000), None);
        assert_eq!(legacy.view(), api::EstopState::Sent);
    }

    #[test]
    fn the_latch_holds_until_released_and_a_new_estop_supersedes_the_waiting_one() {
        let mut e = Estop::default();
        assert!(!e.latched() && !e.waiting());
        assert_eq!(e.latch(Some(1), 15, 1000), None);
        assert!(e.latched() && e.waiting());
        assert_eq!(
            e.latch(Some(2), 15, 1500),
            Some(1),
            "the first is superseded"
        );
        assert_eq!(
            e.release(),
            Some(2),
            "released before every blimp confirmed"
        );
        assert!(!e.latched() && !e.waiting());
        assert_eq!(e.release(), None);
    }

    #[test]
    fn the_report_waits_for_every_blimp_and_names_the_unreachable_at_the_deadline() {
        let mut e = Estop::default();
        let mut bs = blimps(3);
        bs[0].estop = EstopMark::sent(1, true, RETRY, 0);
        bs[1].estop = EstopMark::sent(1, true, RETRY, 0);
        bs[2].estop = EstopMark::sent(1, false, RETRY, 0);
        e.latch(Some(9), 15, 1000);
        assert!(e.progress(10, &mut bs).is_none(), "two blimps pending");
        bs[0]
            .estop
            .handle(MarkInput::Heartbeat(FlightState::EStopped), 20);
        assert!(e.progress(20, &mut bs).is_none(), "one blimp pending");
        let (req, rep) = e.progress(1000, &mut bs).expect("the deadline passed");
        assert_eq!(req, Some(9));
        assert_eq!(rep.burst, 15);
        assert_eq!(rep.confirmed, vec![bs[0].label()]);
        assert_eq!(rep.unreachable, vec![bs[1].label()]);
        assert_eq!(rep.unconfirmed, vec![bs[2].label()]);
        assert!(e.latched(), "reported, still latched");
        assert!(e.progress(2000, &mut bs).is_none(), "reported once");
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
        let rep: api::EstopReport =
            serde_json::from_value(h.run_until(req, 8000).unwrap()).unwrap();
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
}
