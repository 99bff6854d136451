//! The e-stop: a latch that refuses commands until released, a burst of broadcasts, and a
//! confirmation from each blimp, retried per blimp until the deadline.

use super::*;

#[derive(Debug, Clone, PartialEq)]
pub(super) enum EstopMark {
    None,
    Pending {
        seq: u16,
        attempts: u32,
        next_at: Millis,
    },
    Confirmed,
    Unreachable,
    /// Sent, on a link whose blimps cannot confirm (the legacy link): neither confirmed nor
    /// unreachable, and not waited for.
    Unconfirmable,
}

#[derive(Debug, Clone)]
pub(super) struct EstopOp {
    pub(super) req: Option<ReqId>,
    pub(super) deadline: Millis,
    pub(super) burst: u32,
}

impl SwarmState {
    pub(super) fn start_estop(&mut self, req: Option<ReqId>, now: Millis, out: &mut Vec<Output>) {
        if let Some(op) = self.estop.take()
            && let Some(r) = op.req
        {
            out.push(Output::Reply {
                req: r,
                result: Err(RpcError::new(codes::BUSY, "superseded by a new e-stop")),
            });
        }
        self.estop_latched = true;
        let burst = self.timing.estop_burst.max(1);
        for _ in 0..burst {
            self.send_broadcast(Body::EStop(EStopAction::Latch), now, out);
        }
        for i in 0..self.blimps.len() {
            if let Some(l) = self.blimps[i].lease.take() {
                self.lease_ended(i, &l, "e-stop", now, out);
            }
            // Pending commands are moot now.
            while !self.blimps[i].cmds.is_empty() {
                self.finish_cmd(i, 0, false, Some("e-stop".into()), now, out);
            }
            let seq = self.send_new(i, Body::EStop(EStopAction::Latch), now, out);
            self.blimps[i].estop = if self.caps_of(i).confirmations {
                EstopMark::Pending {
                    seq,
                    attempts: 1,
                    next_at: now + self.timing.command_backoff().delay(1),
                }
            } else {
                EstopMark::Unconfirmable
            };
        }
        self.estop = Some(EstopOp {
            req,
            deadline: now + self.timing.estop_deadline_ms,
            burst,
        });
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

    pub(super) fn estop_progress(&mut self, now: Millis, out: &mut Vec<Output>) {
        let Some(op) = &self.estop else { return };
        let timed_out = now >= op.deadline;
        if timed_out {
            for b in &mut self.blimps {
                if matches!(b.estop, EstopMark::Pending { .. }) {
                    b.estop = EstopMark::Unreachable;
                }
            }
        }
        if self
            .blimps
            .iter()
            .any(|b| matches!(b.estop, EstopMark::Pending { .. }))
        {
            return;
        }
        let Some(op) = self.estop.take() else { return };
        let mut rep = api::EstopReport {
            burst: op.burst,
            ..Default::default()
        };
        for b in &self.blimps {
            match b.estop {
                EstopMark::Confirmed => rep.confirmed.push(b.label()),
                EstopMark::Unreachable => rep.unreachable.push(b.label()),
                EstopMark::Unconfirmable => rep.unconfirmed.push(b.label()),
                _ => {}
            }
        }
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
        if let Some(req) = op.req {
            out.push(Output::Reply {
                req,
                result: to_json(&rep),
            });
        }
    }

    pub(super) fn refuse_if_latched(&self) -> Result<(), RpcError> {
        if self.estop_latched {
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
        // E-stop confirmations with per-blimp backoff.
        if let EstopMark::Pending {
            seq,
            attempts,
            next_at,
        } = self.blimps[i].estop.clone()
            && now >= next_at
            && self.estop.is_some()
        {
            self.send_seq(i, Body::EStop(EStopAction::Latch), seq, now, out);
            self.blimps[i].estop = EstopMark::Pending {
                seq,
                attempts: attempts + 1,
                next_at: now + self.timing.command_backoff().delay(sent(attempts + 1)),
            };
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
        if let Some(op) = self.estop.take()
            && let Some(r) = op.req
        {
            out.push(Output::Reply {
                req: r,
                result: Err(RpcError::new(
                    codes::BUSY,
                    "e-stop released before every blimp confirmed",
                )),
            });
        }
        self.estop_latched = false;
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
