//! Manual leases: one client holds a blimp in Manual, its setpoints renewed at the lease rate;
//! a lease ends on release, stop, landing, e-stop or when its client goes.

use super::*;

#[derive(Debug, Clone)]
pub(super) struct Lease {
    pub(super) client: ClientId,
    pub(super) holder: String,
    pub(super) inputs: ManualInputs,
    pub(super) last_input: Millis,
    pub(super) last_sent: Option<Millis>,
    pub(super) recent: VecDeque<u16>,
    pub(super) confirmed: bool,
    pub(super) take_req: Option<ReqId>,
    pub(super) started: Millis,
}

/// The refusal of a command to `label` while `holder` holds it in Manual.
pub(super) fn lease_held(label: &str, holder: &str) -> RpcError {
    RpcError::with_data(
        codes::LEASE_HELD,
        format!("{label} is held in Manual by {holder}"),
        json!({ "holder": holder }),
    )
}

impl SwarmState {
    pub(super) fn reply_take(
        &mut self,
        i: usize,
        req: Option<ReqId>,
        confirmed: bool,
        elapsed: Millis,
        out: &mut Vec<Output>,
    ) {
        if let Some(req) = req {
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
    }

    pub(super) fn renew_lease(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        let Some(l) = &self.blimps[i].lease else {
            return;
        };
        let body = Body::Control(Control {
            mode: Some(Mode::Manual),
            manual: l.inputs,
            lease_ms: self.timing.lease_ms,
        });
        let seq = self.send_new(i, body, now, out);
        if let Some(l) = self.blimps[i].lease.as_mut() {
            l.last_sent = Some(now);
            if l.recent.len() >= 16 {
                l.recent.pop_front();
            }
            l.recent.push_back(seq);
        }
    }

    pub(super) fn lease_ended(
        &mut self,
        i: usize,
        l: &Lease,
        why: &str,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        out.push(Output::Link(Outbound::Unpin(self.blimps[i].mac)));
        if let Some(req) = l.take_req {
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
        // Lease renewal.
        let renew = self.blimps[i].lease.as_ref().map(|l| {
            l.last_sent
                .is_none_or(|s| now.saturating_sub(s) >= self.timing.lease_renew_ms)
        });
        if renew == Some(true) {
            self.renew_lease(i, now, out);
        }
        let take_timeout = self.blimps[i].lease.as_ref().is_some_and(|l| {
            l.take_req.is_some() && now.saturating_sub(l.started) >= self.timing.command_deadline_ms
        });
        if take_timeout && let Some(l) = self.blimps[i].lease.as_mut() {
            let req = l.take_req.take();
            let started = l.started;
            self.reply_take(i, req, false, now - started, out);
        }
    }
}
