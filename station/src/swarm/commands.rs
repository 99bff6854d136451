//! Confirmed commands: each frame sent to a blimp waits for its acknowledgement or for the
//! heartbeat that shows its effect, retried with backoff until a deadline; the commands of one
//! request form a group, answered once every member is confirmed or given up.

use super::*;

#[derive(Debug, Clone)]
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

#[derive(Debug, Clone)]
pub(super) struct PendingCmd {
    pub(super) group: u64,
    pub(super) body: Body,
    pub(super) seq: u16,
    pub(super) attempts: u32,
    pub(super) backoff: Backoff,
    pub(super) next_at: Millis,
    pub(super) started: Millis,
    pub(super) deadline: Millis,
    pub(super) expect: Expect,
}

#[derive(Debug, Clone)]
pub(super) struct Group {
    pub(super) req: Option<ReqId>,
    pub(super) single: bool,
    pub(super) waiting: usize,
    pub(super) results: Vec<api::CommandResult>,
}

impl SwarmState {
    pub(super) fn new_group(&mut self, req: Option<ReqId>, single: bool, waiting: usize) -> u64 {
        let g = self.next_group;
        self.next_group += 1;
        self.groups.insert(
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
        let kind = body.kind();
        if let Some(p) = self.blimps[i]
            .cmds
            .iter()
            .position(|c| c.body.kind() == kind)
        {
            self.finish_cmd(
                i,
                p,
                false,
                Some("superseded by a newer command".into()),
                now,
                out,
            );
        }
        let seq = self.send_new(i, body.clone(), now, out);
        // Rate changes are not urgent: retried slowly, so that on a crowded channel their
        // retries do not add to the load they are meant to relieve.
        let backoff = match expect {
            Expect::Acked => retry_backoff(self.timing.retry_ms * 4, self.timing.retry_max_ms),
            _ => self.timing.command_backoff(),
        };
        self.blimps[i].cmds.push(PendingCmd {
            group,
            body,
            seq,
            attempts: 1,
            backoff,
            next_at: now + backoff.delay(1),
            started: now,
            deadline: now + self.timing.command_deadline_ms,
            expect,
        });
        // A link that cannot confirm (the legacy transceiver): sent once, answered at once,
        // never retried (a retry would repeat the original's canned sequences).
        if !self.caps_of(i).confirmations {
            let k = self.blimps[i].cmds.len() - 1;
            self.finish_cmd(
                i,
                k,
                false,
                Some("sent; this link cannot confirm".into()),
                now,
                out,
            );
        }
    }

    pub(super) fn finish_cmd(
        &mut self,
        i: usize,
        k: usize,
        confirmed: bool,
        detail: Option<String>,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let c = self.blimps[i].cmds.remove(k);
        let r = api::CommandResult {
            blimp: self.blimps[i].label(),
            confirmed,
            attempts: c.attempts,
            elapsed_ms: now.saturating_sub(c.started),
            detail,
        };
        if !confirmed && self.caps_of(i).confirmations {
            self.blimp_event(
                i,
                now,
                "warn",
                "unconfirmed",
                |l| format!("{l}: {:?} not confirmed", c.body.kind()),
                out,
            );
        }
        if let Some(g) = self.groups.get_mut(&c.group) {
            g.results.push(r);
            g.waiting = g.waiting.saturating_sub(1);
            if g.waiting == 0
                && let Some(g) = self.groups.remove(&c.group)
                && let Some(req) = g.req
            {
                let v = if g.single {
                    g.results.first().map(to_json).unwrap_or(Ok(json!(null)))
                } else {
                    to_json(&g.results)
                };
                out.push(Output::Reply { req, result: v });
            }
        }
    }

    /// Retry blimp `i`'s pending commands when due; give up on those past their deadline.
    pub(super) fn commands_tick(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        // Command retries.
        let mut k = 0;
        while k < self.blimps[i].cmds.len() {
            let c = &self.blimps[i].cmds[k];
            if now >= c.deadline {
                let detail = format!("no confirmation after {} attempts", c.attempts);
                self.finish_cmd(i, k, false, Some(detail), now, out);
                continue;
            }
            if now >= c.next_at {
                let (body, seq) = (c.body.clone(), c.seq);
                self.send_seq(i, body, seq, now, out);
                let c = &mut self.blimps[i].cmds[k];
                c.attempts += 1;
                c.next_at = now + c.backoff.delay(sent(c.attempts));
            }
            k += 1;
        }
    }
}
