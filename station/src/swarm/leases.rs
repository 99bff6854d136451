//! Manual leases: one client holds a blimp in Manual, its setpoints renewed at the lease rate;
//! a lease ends on release, stop, landing, e-stop or when its client goes.
//!
//! [`Lease`] is one blimp's lease (`handle(input, now) -> outputs`): it says when to renew,
//! when the take is confirmed (an acknowledgement of a recent renewal, or a heartbeat in
//! Manual) and when it was not confirmed in time. The swarm state sends the frames, pins the
//! peer and answers the take.

use super::*;

/// Renewals remembered for their acknowledgement.
const RECENT: usize = 16;

/// The lease's periods, from [`Timing`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct LeaseTiming {
    /// Between two renewals.
    pub(super) renew_ms: Millis,
    /// How long the blimp holds each renewal.
    pub(super) lease_ms: u16,
    /// How long a take waits for the blimp's confirmation.
    pub(super) take_deadline_ms: Millis,
}

impl LeaseTiming {
    pub(super) fn of(t: &Timing) -> Self {
        LeaseTiming {
            renew_ms: t.lease_renew_ms,
            lease_ms: t.lease_ms,
            take_deadline_ms: t.command_deadline_ms,
        }
    }
}

/// One client's hold of one blimp in Manual.
#[derive(Debug, Clone)]
pub(super) struct Lease {
    /// The holder.
    pub(super) client: ClientId,
    /// The holder's name.
    pub(super) holder: String,
    timing: LeaseTiming,
    inputs: ManualInputs,
    last_input: Millis,
    last_sent: Option<Millis>,
    recent: VecDeque<u16>,
    confirmed: bool,
    take_req: Option<ReqId>,
    started: Millis,
}

/// An input of a lease.
#[derive(Debug, Clone, Copy)]
pub(super) enum LeaseInput {
    /// A renewal left as `seq`.
    Sent {
        /// Its sequence number.
        seq: u16,
    },
    /// The acknowledgement fields of a frame from the blimp.
    Acks {
        /// Newest sequence number acknowledged.
        ack: u16,
        /// The acknowledgement window below it.
        bits: u32,
    },
    /// A heartbeat showing this mode.
    Heartbeat(Mode),
    /// Time passed.
    Tick,
}

/// An output of a lease.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum LeaseOutput {
    /// Send this renewal (then tell [`LeaseInput::Sent`]).
    Renew(Control),
    /// Answer the take `req`.
    Answer {
        /// The take request.
        req: ReqId,
        /// The blimp confirmed Manual.
        confirmed: bool,
        /// Since the take.
        elapsed_ms: Millis,
    },
}

impl Lease {
    /// A lease taken by `client` (named `holder`) at `now`, starting from `inputs`; the take
    /// `req` is answered when the blimp confirms or the take deadline passes (`None`: already
    /// answered).
    pub(super) fn new(
        client: ClientId,
        holder: String,
        inputs: ManualInputs,
        take_req: Option<ReqId>,
        timing: LeaseTiming,
        now: Millis,
    ) -> Self {
        Lease {
            client,
            holder,
            timing,
            inputs,
            last_input: now,
            last_sent: None,
            recent: VecDeque::new(),
            confirmed: false,
            take_req,
            started: now,
        }
    }

    /// The blimp confirmed Manual.
    pub(super) fn confirmed(&self) -> bool {
        self.confirmed
    }

    /// The renewal frame: Manual with the holder's setpoints.
    pub(super) fn control(&self) -> Control {
        Control {
            mode: Some(Mode::Manual),
            manual: self.inputs,
            lease_ms: self.timing.lease_ms,
        }
    }

    /// New setpoints from the holder: thrusts clamped to ±1; refused unless finite.
    pub(super) fn steer(&mut self, inputs: ManualInputs, now: Millis) -> Result<(), RpcError> {
        if !(inputs.height_sp.is_finite()
            && inputs.yaw_sp.is_finite()
            && inputs.fx.is_finite()
            && inputs.aux.is_finite())
        {
            return Err(RpcError::invalid_params("setpoints must be finite numbers"));
        }
        self.inputs = ManualInputs {
            fx: inputs.fx.clamp(-1.0, 1.0),
            aux: inputs.aux.clamp(-1.0, 1.0),
            ..inputs
        };
        self.last_input = now;
        Ok(())
    }

    /// The take still waiting for its answer, which the lease will no longer give (it ends).
    pub(super) fn take_pending(&mut self) -> Option<ReqId> {
        self.take_req.take()
    }

    /// The lease as the API shows it.
    pub(super) fn view(&self, now: Millis) -> api::LeaseView {
        api::LeaseView {
            holder: self.holder.clone(),
            input_age_ms: now.saturating_sub(self.last_input),
            confirmed: self.confirmed,
        }
    }

    /// Takes one input at `now`.
    pub(super) fn handle(&mut self, input: LeaseInput, now: Millis) -> Vec<LeaseOutput> {
        let mut out = Vec::new();
        match input {
            LeaseInput::Sent { seq } => {
                self.last_sent = Some(now);
                if self.recent.len() >= RECENT {
                    self.recent.pop_front();
                }
                self.recent.push_back(seq);
            }
            LeaseInput::Acks { ack, bits } => {
                if self
                    .recent
                    .iter()
                    .any(|&s| PeerLink::is_acked_by(s, ack, bits))
                {
                    self.confirm(now, &mut out);
                }
            }
            LeaseInput::Heartbeat(mode) => {
                if mode == Mode::Manual {
                    self.confirm(now, &mut out);
                }
            }
            LeaseInput::Tick => {
                if self
                    .last_sent
                    .is_none_or(|s| now.saturating_sub(s) >= self.timing.renew_ms)
                {
                    out.push(LeaseOutput::Renew(self.control()));
                }
                if self.take_req.is_some()
                    && now.saturating_sub(self.started) >= self.timing.take_deadline_ms
                    && let Some(req) = self.take_req.take()
                {
                    out.push(LeaseOutput::Answer {
                        req,
                        confirmed: false,
                        elapsed_ms: now - self.started,
                    });
                }
            }
        }
        out
    }

    fn confirm(&mut self, now: Millis, out: &mut Vec<LeaseOutput>) {
        if self.confirmed {
            return;
        }
        self.confirmed = true;
        if let Some(req) = self.take_req.take() {
            out.push(LeaseOutput::Answer {
                req,
                confirmed: true,
                elapsed_ms: now - self.started,
            });
        }
    }
}

/// The refusal of a command to `label` while `holder` holds it in Manual.
fn lease_held(label: &str, holder: &str) -> RpcError {
    RpcError::with_data(
        codes::LEASE_HELD,
        format!("{label} is held in Manual by {holder}"),
        json!({ "holder": holder }),
    )
}

impl SwarmState {
    /// `client` takes the blimp `blimp` names into Manual: answered at once when it already
    /// holds it or the link cannot confirm, else when the blimp confirms or the take expires.
    pub(super) fn take_manual(
        &mut self,
        client: ClientId,
        req: ReqId,
        blimp: &str,
        now: Millis,
        out: &mut Vec<Output>,
    ) -> Result<Option<serde_json::Value>, RpcError> {
        let i = self.commandable(blimp, client)?;
        let caps = self.caps_of(i);
        let holder = self.client_name(client);
        if let Some(l) = &self.blimps[i].lease {
            // Already ours: answer at once.
            let r = api::CommandResult {
                blimp: self.blimps[i].label(),
                confirmed: l.confirmed(),
                attempts: 0,
                elapsed_ms: 0,
                detail: Some("already held by this client".into()),
            };
            return Ok(Some(to_json(&r)?));
        }
        // Start from where the blimp is: hold height and yaw, no thrust.
        let inputs = match self.blimps[i].telemetry {
            Some((t, _)) => ManualInputs {
                height_sp: t.height,
                yaw_sp: t.yaw,
                fx: 0.0,
                aux: 0.0,
            },
            None => ManualInputs::default(),
        };
        self.blimps[i].lease = Some(Lease::new(
            client,
            holder.clone(),
            inputs,
            // A link that cannot confirm (the legacy transceiver) answers at once.
            caps.confirmations.then_some(req),
            LeaseTiming::of(&self.timing),
            now,
        ));
        out.push(Output::Link(Outbound::Pin(self.blimps[i].mac)));
        self.renew_lease(i, now, out);
        self.blimp_event(
            i,
            now,
            "info",
            "manual_take",
            |l| format!("{holder} takes {l} into Manual"),
            out,
        );
        if !caps.leases {
            self.blimp_event(
                i,
                now,
                "warn",
                "manual_no_lease",
                |l| {
                    format!(
                        "{l}: this link has no Manual lease: the blimp keeps its last \
                         command if the station goes away"
                    )
                },
                out,
            );
        }
        if caps.confirmations {
            return Ok(None);
        }
        let r = api::CommandResult {
            blimp: self.blimps[i].label(),
            confirmed: false,
            attempts: 1,
            elapsed_ms: 0,
            detail: Some("sent; this link cannot confirm".into()),
        };
        Ok(Some(to_json(&r)?))
    }

    /// New setpoints from `client` for the blimp `blimp` names, which it must hold.
    pub(super) fn steer_manual(
        &mut self,
        client: ClientId,
        blimp: &str,
        inputs: ManualInputs,
        now: Millis,
    ) -> Result<Option<serde_json::Value>, RpcError> {
        let i = self.resolve(blimp)?;
        let label = self.blimps[i].label();
        match self.blimps[i].lease.as_mut() {
            Some(l) if l.client == client => {
                l.steer(inputs, now)?;
                Ok(Some(json!(true)))
            }
            Some(l) => Err(lease_held(&label, &l.holder)),
            None => Err(RpcError::new(
                codes::NOT_HOLDER,
                format!("{label} is not in Manual; manual.take first"),
            )),
        }
    }

    /// `client` hands the blimp `blimp` names back, in `mode` (Auto for Manual), answered
    /// once the blimp confirms the mode.
    pub(super) fn release_manual(
        &mut self,
        client: ClientId,
        req: ReqId,
        blimp: &str,
        mode: Mode,
        now: Millis,
        out: &mut Vec<Output>,
    ) -> Result<Option<serde_json::Value>, RpcError> {
        let i = self.resolve(blimp)?;
        let label = self.blimps[i].label();
        match &self.blimps[i].lease {
            Some(l) if l.client == client => {}
            Some(l) => return Err(lease_held(&label, &l.holder)),
            None => {
                return Err(RpcError::new(
                    codes::NOT_HOLDER,
                    format!("{label} is not held by this client"),
                ));
            }
        }
        self.end_lease(i, "released", now, out);
        self.can_transmit()?;
        let mode = if mode == Mode::Manual {
            Mode::Auto
        } else {
            mode
        };
        self.start_mode(i, req, mode, now, out);
        Ok(None)
    }

    /// Feed `input` to blimp `i`'s lease (if any) and carry out what it says.
    pub(super) fn lease_input(
        &mut self,
        i: usize,
        input: LeaseInput,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let Some(l) = self.blimps[i].lease.as_mut() else {
            return;
        };
        for o in l.handle(input, now) {
            match o {
                LeaseOutput::Renew(_) => self.renew_lease(i, now, out),
                LeaseOutput::Answer {
                    req,
                    confirmed,
                    elapsed_ms,
                } => self.reply_take(i, req, confirmed, elapsed_ms, out),
            }
        }
    }

    fn reply_take(
        &mut self,
        i: usize,
        req: ReqId,
        confirmed: bool,
        elapsed: Millis,
        out: &mut Vec<Output>,
    ) {
        let r = api::CommandResult {
            blimp: self.blimps[i].label(),
            confirmed,
            attempts: 1,
            elapsed_ms: elapsed,
            detail: if confirmed {
                None
            } else {
                Some("the blimp did not confirm Manual in time".into())
            },
        };
        out.push(Output::Reply {
            req,
            result: to_json(&r),
        });
    }

    /// Send blimp `i`'s lease renewal now.
    pub(super) fn renew_lease(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        let Some(l) = &self.blimps[i].lease else {
            return;
        };
        let body = Body::Control(l.control());
        let seq = self.send_new(i, body, now, out);
        if let Some(l) = self.blimps[i].lease.as_mut() {
            l.handle(LeaseInput::Sent { seq }, now);
        }
    }

    /// End blimp `i`'s lease (if any) for `why`: unpin the peer, refuse a take not yet
    /// confirmed, and say so in an event.
    pub(super) fn end_lease(&mut self, i: usize, why: &str, now: Millis, out: &mut Vec<Output>) {
        let Some(mut l) = self.blimps[i].lease.take() else {
            return;
        };
        out.push(Output::Link(Outbound::Unpin(self.blimps[i].mac)));
        if let Some(req) = l.take_pending() {
            out.push(Output::Reply {
                req,
                result: Err(RpcError::new(
                    codes::TIMEOUT,
                    format!("lease ended ({why}) before the blimp confirmed"),
                )),
            });
        }
        self.blimp_event(
            i,
            now,
            "info",
            "manual_end",
            |label| format!("{label}: Manual lease of {} ended ({why})", l.holder),
            out,
        );
    }

    /// The leases of client `c`, which disconnected, end (nobody is left to answer).
    pub(super) fn end_leases_of(&mut self, c: ClientId, now: Millis, out: &mut Vec<Output>) {
        for i in 0..self.blimps.len() {
            if let Some(l) = self.blimps[i].lease.as_mut()
                && l.client == c
            {
                l.take_pending();
                self.end_lease(
                    i,
                    "client disconnected; the blimp holds height when its lease lapses",
                    now,
                    out,
                );
            }
        }
    }

    pub(super) fn refuse_if_leased_by_other(
        &self,
        i: usize,
        client: ClientId,
    ) -> Result<(), RpcError> {
        match &self.blimps[i].lease {
            Some(l) if l.client != client => Err(lease_held(&self.blimps[i].label(), &l.holder)),
            _ => Ok(()),
        }
    }

    /// The MAC of every blimp with a lease held by `client`.
    pub fn leases_of(&self, client: ClientId) -> Vec<Mac> {
        self.blimps
            .iter()
            .filter(|b| b.lease.as_ref().is_some_and(|l| l.client == client))
            .map(|b| b.mac)
            .collect()
    }

    /// Renew blimp `i`'s lease when due; answer a take the blimp did not confirm in time.
    pub(super) fn lease_tick(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        self.lease_input(i, LeaseInput::Tick, now, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::swarm::tests::{Drive, Harness};

    const T: LeaseTiming = LeaseTiming {
        renew_ms: 40,
        lease_ms: 500,
        take_deadline_ms: 3000,
    };

    fn inputs() -> ManualInputs {
        ManualInputs {
            height_sp: 1.5,
            yaw_sp: 0.5,
            fx: 0.0,
            aux: 0.0,
        }
    }

    /// Tick `l` from `from` to `to` every 10 ms, sending each renewal as the next seq from
    /// `seq`; returns the times of the renewals and the answers.
    fn run(
        l: &mut Lease,
        from: Millis,
        to: Millis,
        seq: &mut u16,
    ) -> (Vec<Millis>, Vec<LeaseOutput>) {
        let (mut renewals, mut answers) = (Vec::new(), Vec::new());
        for now in (from..to).step_by(10) {
            for o in l.handle(LeaseInput::Tick, now) {
                match o {
                    LeaseOutput::Renew(_) => {
                        renewals.push(now);
                        *seq = seq.wrapping_add(1);
                        l.handle(LeaseInput::Sent { seq: *seq }, now);
                    }
                    a => answers.push(a),
                }
            }
        }
        (renewals, answers)
    }

    #[test]
    fn a_lease_is_renewed_every_period_with_the_holders_setpoints() {
        let mut l = Lease::new(1, "pilot".into(), inputs(), Some(7), T, 0);
        let mut seq = 0;
        let (renewals, _) = run(&mut l, 0, 200, &mut seq);
        assert_eq!(renewals, vec![0, 40, 80, 120, 160]);
        l.steer(
            ManualInputs {
                fx: 3.0,
                aux: -2.0,
                ..inputs()
            },
            200,
        )
        .expect("finite setpoints");
        let c = l.control();
        assert_eq!((c.mode, c.lease_ms), (Some(Mode::Manual), 500));
        assert_eq!((c.manual.fx, c.manual.aux), (1.0, -1.0), "thrusts clamped");
        assert_eq!(l.view(260).input_age_ms, 60);
        let nan = ManualInputs {
            height_sp: f32::NAN,
            ..inputs()
        };
        assert!(l.steer(nan, 270).is_err());
        assert_eq!(
            l.control().manual.height_sp,
            1.5,
            "a refused input changes nothing"
        );
    }

    #[test]
    fn a_take_nobody_confirms_expires_unconfirmed_once() {
        let mut l = Lease::new(1, "pilot".into(), inputs(), Some(7), T, 100);
        let mut seq = 0;
        let (_, answers) = run(&mut l, 100, 3100, &mut seq);
        assert!(answers.is_empty(), "still waiting before the deadline");
        let (renewals, answers) = run(&mut l, 3100, 3500, &mut seq);
        assert_eq!(
            answers,
            vec![LeaseOutput::Answer {
                req: 7,
                confirmed: false,
                elapsed_ms: 3000
            }]
        );
        assert!(
            !renewals.is_empty(),
            "the lease itself goes on being renewed"
        );
        assert!(!l.confirmed());
    }

    #[test]
    fn an_acknowledged_renewal_confirms_the_take_and_an_unrelated_ack_does_not() {
        let mut l = Lease::new(1, "pilot".into(), inputs(), Some(7), T, 0);
        let mut seq = 100;
        run(&mut l, 0, 50, &mut seq); // renewals 101 and 102
        assert!(
            l.handle(LeaseInput::Acks { ack: 99, bits: 1 }, 55)
                .is_empty()
        );
        assert!(!l.confirmed());
        let out = l.handle(
            LeaseInput::Acks {
                ack: 103,
                bits: 0b10,
            },
            60,
        );
        assert_eq!(
            out,
            vec![LeaseOutput::Answer {
                req: 7,
                confirmed: true,
                elapsed_ms: 60
            }]
        );
        assert!(l.confirmed());
        assert!(
            l.handle(LeaseInput::Heartbeat(Mode::Manual), 70).is_empty(),
            "answered once"
        );
    }

    #[test]
    fn a_heartbeat_in_manual_confirms_and_only_the_last_renewals_count() {
        let mut l = Lease::new(1, "pilot".into(), inputs(), None, T, 0);
        let mut seq = 0;
        run(&mut l, 0, 800, &mut seq); // 20 renewals: seq 1..=20
        assert!(l.handle(LeaseInput::Heartbeat(Mode::Auto), 800).is_empty());
        l.handle(LeaseInput::Acks { ack: 2, bits: 1 }, 800);
        assert!(
            !l.confirmed(),
            "seq 2 is older than the renewals remembered"
        );
        l.handle(LeaseInput::Heartbeat(Mode::Manual), 810);
        assert!(l.confirmed());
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
        let r: api::CommandResult =
            serde_json::from_value(h.run_until(take, 1000).unwrap()).unwrap();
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
        let res: api::CommandResult =
            serde_json::from_value(h.run_until(r, 1000).unwrap()).unwrap();
        assert!(res.confirmed);
        assert_eq!(h.fakes[0].mode, Mode::AutoGoal);
        let at = h.fakes[0].controls;
        h.run(300);
        assert_eq!(h.fakes[0].controls, at, "no renewals after release");
    }
}
