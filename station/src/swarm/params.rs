//! Parameter transactions: set, verify by read-back, commit and confirm by heartbeat; read both
//! banks; revert to the stored bank; the work of a client that leaves is cancelled and what it
//! changed restored.

use super::*;

mod batch;
pub(super) use batch::{BatchTxn, RestoreDue, TxnInput};

/// What a parameter transaction does on each blimp.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamPlan {
    /// Set active values, verify them by read-back, optionally commit and confirm.
    Set {
        /// Values by id (already validated against the table).
        values: Vec<(u16, Value)>,
        /// Commit to flash afterwards.
        commit: bool,
    },
    /// Read the active and stored banks of these ids.
    Get {
        /// Parameter ids.
        ids: Vec<u16>,
    },
    /// Copy stored → active (drop uncommitted changes).
    RevertStored,
}

/// The reason of a cancelled parameter job that ended at `stage` with `reason`.
pub(super) fn cancelled_reason(stage: &str, reason: Option<String>) -> String {
    match (stage, reason) {
        ("done", _) => "client disconnected; the values it changed were restored from the \
                        stored bank (active hash = stored hash)"
            .into(),
        ("cancelled", Some(r)) => format!("client disconnected; {r}"),
        (st, r) => format!(
            "client disconnected; restoring failed at {st} ({}): active bank unverified",
            r.unwrap_or_else(|| "no answer".into())
        ),
    }
}

#[derive(Debug, Clone, PartialEq)]
pub(super) enum Step {
    Set(u16, Value),
    Get(u16, Bank),
    Commit,
    Revert,
    /// Wait for a heartbeat newer than the frame `counter` with stored == active hash.
    Confirm {
        epoch: u32,
        counter: u32,
        until: Millis,
    },
}

impl Step {
    fn stage(&self) -> &'static str {
        match self {
            Step::Set(..) => "set",
            Step::Get(..) => "verify",
            Step::Commit => "commit",
            Step::Revert => "revert",
            Step::Confirm { .. } => "confirm",
        }
    }

    /// The frame this step sends; `None` for a confirmation, which only waits.
    fn body(&self) -> Option<Body> {
        match *self {
            Step::Set(id, value) => Some(Body::ParamSet { id, value }),
            Step::Get(id, bank) => Some(Body::ParamGet { id, bank }),
            Step::Commit => Some(Body::ParamCommit),
            Step::Revert => Some(Body::ParamRevert),
            Step::Confirm { .. } => None,
        }
    }
}

#[derive(Debug, Clone)]
pub(super) struct Inflight {
    pub(super) seq: u16,
    pub(super) attempts: u32,
    pub(super) next_at: Millis,
}

#[derive(Debug, Clone)]
pub(super) struct ParamJob {
    pub(super) op: u64,
    pub(super) steps: VecDeque<Step>,
    pub(super) inflight: Option<Inflight>,
    pub(super) attempts: u32,
    pub(super) started: Millis,
    /// Read-only job: the plan is a Get.
    pub(super) reading: bool,
    /// Its client disconnected: the job only restores what it changed, then ends `failed`.
    pub(super) cancelled: bool,
    /// The batched set and verify of a push to a blimp of protocol 1.2 (before `steps`).
    pub(super) batch: Option<BatchTxn>,
    /// The active hash the batched push verified: a commit whose stored hash is this one is
    /// confirmed by its own answer.
    pub(super) verified_hash: Option<u32>,
}

#[derive(Debug, Clone)]
pub(super) struct ParamOp {
    pub(super) req: ReqId,
    pub(super) client: ClientId,
    pub(super) macs: Vec<Mac>,
    pub(super) plan: ParamPlan,
    pub(super) results: BTreeMap<Mac, api::BlimpResult>,
}

pub(super) fn param_result_text(r: ParamResult) -> &'static str {
    match r {
        ParamResult::Ok => "ok",
        ParamResult::UnknownId => "the blimp does not know this parameter",
        ParamResult::WrongType => "wrong type for this parameter",
        ParamResult::OutOfRange => "value out of range",
        ParamResult::NotSafe => "not in a safe state (land or disarm it first)",
        ParamResult::ReadOnly => "parameter is read-only",
        ParamResult::FlashError => "flash write failed",
        ParamResult::Busy => "busy",
    }
}

impl SwarmState {
    /// Cancel the parameter work of client `c`, which disconnected. Queued jobs are
    /// dropped (`failed` at `cancelled`, nothing was sent). A running read ends at once. A
    /// running set that has sent a value restores the active bank from the stored bank
    /// (`ParamRevert`) and waits for a heartbeat whose active hash equals the stored hash; if
    /// that cannot be done, the blimp is reported "active bank unverified". A set whose commit
    /// is already sent finishes (its values are stored). Each cancelled job is an event
    /// (`param_cancelled`), so the recording says so.
    pub(super) fn cancel_params_of(&mut self, c: ClientId, now: Millis, out: &mut Vec<Output>) {
        let ops: Vec<u64> = self
            .ops
            .iter()
            .filter(|(_, o)| o.client == c)
            .map(|(k, _)| *k)
            .collect();
        if ops.is_empty() {
            return;
        }
        for i in 0..self.blimps.len() {
            let queued: Vec<u64> = self.blimps[i]
                .job_queue
                .iter()
                .copied()
                .filter(|op| ops.contains(op))
                .collect();
            self.blimps[i].job_queue.retain(|op| !ops.contains(op));
            for op in queued {
                let b = &self.blimps[i];
                let r = api::BlimpResult {
                    blimp: b.label(),
                    mac: b.mac.to_string(),
                    outcome: api::Outcome::Failed,
                    stage: "cancelled".into(),
                    reason: Some("client disconnected before it started; nothing sent".into()),
                    attempts: 0,
                    stored_hash: None,
                    elapsed_ms: 0,
                };
                let mac = b.mac;
                if let Some(o) = self.ops.get_mut(&op) {
                    o.results.insert(mac, r);
                }
                self.finish_op_if_done(op, out);
            }
            let Some(job) = self.blimps[i].job.as_mut() else {
                continue;
            };
            if !ops.contains(&job.op) || job.cancelled {
                continue;
            }
            job.cancelled = true;
            let batched = job.batch.is_some();
            if batched {
                self.txn_input(i, TxnInput::Cancel, now, out);
                continue;
            }
            let sets_left = job
                .steps
                .iter()
                .filter(|s| matches!(s, Step::Set(..)))
                .count();
            let sets = match self.ops.get(&job.op).map(|o| &o.plan) {
                Some(ParamPlan::Set { values, .. }) => values.len(),
                _ => 0,
            };
            let set_in_flight =
                job.inflight.is_some() && matches!(job.steps.front(), Some(Step::Set(..)));
            let committing = !job
                .steps
                .iter()
                .any(|s| matches!(s, Step::Set(..) | Step::Get(..)))
                && sets > 0;
            if committing {
                // The commit is out: the values are stored; let it confirm.
                job.cancelled = false;
                continue;
            }
            let changed = sets > 0 && (sets_left < sets || set_in_flight);
            if !changed {
                self.end_job(
                    i,
                    api::Outcome::Failed,
                    "cancelled",
                    Some("nothing was changed".into()),
                    now,
                    out,
                );
                continue;
            }
            job.steps.clear();
            job.steps.push_back(Step::Revert);
            job.inflight = None;
            self.advance_job(i, now, out);
        }
    }

    pub(super) fn start_params(
        &mut self,
        client: ClientId,
        req: ReqId,
        targets: Vec<usize>,
        plan: ParamPlan,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let op = self.next_op;
        self.next_op += 1;
        let macs: Vec<Mac> = targets.iter().map(|&i| self.blimps[i].mac).collect();
        self.ops.insert(
            op,
            ParamOp {
                req,
                client,
                macs,
                plan,
                results: BTreeMap::new(),
            },
        );
        if targets.is_empty() {
            self.finish_op_if_done(op, out);
            return;
        }
        for i in targets {
            self.blimps[i].job_queue.push_back(op);
            if self.blimps[i].job.is_none() {
                self.start_next_job(i, now, out);
            }
        }
    }

    pub(super) fn start_next_job(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        while let Some(op) = self.blimps[i].job_queue.pop_front() {
            let batched = self.speaks_batches(i);
            let Some(o) = self.ops.get(&op) else { continue };
            let mut steps = VecDeque::new();
            let mut reading = false;
            let mut batch = None;
            match &o.plan {
                ParamPlan::Set { values, commit } if batched => {
                    let (values, commit) = (values.clone(), *commit);
                    batch = Some(self.new_txn(i, &values, commit, now));
                    if commit {
                        steps.push_back(Step::Commit);
                    }
                }
                ParamPlan::Set { values, commit } => {
                    for &(id, v) in values {
                        steps.push_back(Step::Set(id, v));
                    }
                    for &(id, _) in values {
                        steps.push_back(Step::Get(id, Bank::Active));
                    }
                    if *commit {
                        steps.push_back(Step::Commit);
                    }
                }
                ParamPlan::Get { ids } => {
                    reading = true;
                    for &id in ids {
                        steps.push_back(Step::Get(id, Bank::Active));
                        steps.push_back(Step::Get(id, Bank::Stored));
                    }
                }
                ParamPlan::RevertStored => steps.push_back(Step::Revert),
            }
            self.blimps[i].job = Some(ParamJob {
                op,
                steps,
                inflight: None,
                attempts: 0,
                started: now,
                reading,
                cancelled: false,
                batch,
                verified_hash: None,
            });
            self.progress(i, op, "set", out);
            if !self.caps_of(i).read_back {
                self.unverified_job(i, now, out);
                return;
            }
            self.advance_job(i, now, out);
            return;
        }
    }

    /// A parameter job on a link that cannot read values back (the legacy transceiver):
    /// reading and reverting are refused with the reason; values are sent once, and the
    /// result says they were not verified.
    pub(super) fn unverified_job(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        let link = self.link_of(i).and_then(|k| self.links.get(k)).map_or_else(
            || "this link".to_string(),
            |l| format!("the link {}", l.name),
        );
        let Some(job) = self.blimps[i].job.as_mut() else {
            return;
        };
        let steps: Vec<Step> = job.steps.drain(..).collect();
        job.attempts = 1;
        if steps.iter().any(|s| matches!(s, Step::Revert)) {
            let why = format!("{link} cannot revert parameters (no read-back, no stored bank)");
            self.end_job(i, api::Outcome::Failed, "revert", Some(why), now, out);
            return;
        }
        let reading = self.blimps[i].job.as_ref().is_some_and(|j| j.reading);
        if reading {
            let why = format!("{link} cannot read parameters back (no read-back)");
            self.end_job(i, api::Outcome::Failed, "verify", Some(why), now, out);
            return;
        }
        for st in steps {
            let body = match st {
                Step::Set(id, value) => Body::ParamSet { id, value },
                Step::Commit => Body::ParamCommit,
                _ => continue,
            };
            self.send_new(i, body, now, out);
        }
        let why = format!("sent; {link} cannot read values back, so they are not verified");
        self.end_job(i, api::Outcome::Applied, "sent", Some(why), now, out);
    }

    pub(super) fn progress(&mut self, i: usize, op: u64, stage: &str, out: &mut Vec<Output>) {
        self.progress_values(i, op, stage, None, out);
    }

    /// Progress of blimp `i` in op `op`, with its parameters applied of its total.
    pub(super) fn progress_values(
        &mut self,
        i: usize,
        op: u64,
        stage: &str,
        values: Option<(usize, usize)>,
        out: &mut Vec<Output>,
    ) {
        if let Some(o) = self.ops.get(&op) {
            out.push(Output::Progress {
                client: o.client,
                progress: api::PushProgress {
                    op: o.req,
                    blimp: self.blimps[i].label(),
                    stage: stage.into(),
                    done: o.results.len(),
                    total: o.macs.len(),
                    values_done: values.map(|v| v.0),
                    values_total: values.map(|v| v.1),
                },
            });
        }
    }

    /// Send the job's current step (if none in flight), or finish the job.
    pub(super) fn advance_job(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        let Some(job) = &self.blimps[i].job else {
            return;
        };
        if job.batch.is_some() {
            self.txn_input(i, TxnInput::Pump, now, out);
            return;
        }
        if job.inflight.is_some() {
            return;
        }
        let Some(step) = job.steps.front().cloned() else {
            if job.cancelled {
                self.end_job(i, api::Outcome::Failed, "done", None, now, out);
                return;
            }
            let op = job.op;
            let outcome = match self.ops.get(&op).map(|o| &o.plan) {
                Some(ParamPlan::Set { commit: true, .. }) | Some(ParamPlan::RevertStored) => {
                    api::Outcome::Committed
                }
                _ => api::Outcome::Applied,
            };
            self.end_job(i, outcome, "done", None, now, out);
            return;
        };
        let Some(body) = step.body() else {
            if let Step::Confirm { until, .. } = step
                && now >= until
            {
                self.end_job(
                    i,
                    api::Outcome::Failed,
                    "confirm",
                    Some("no heartbeat confirmed the stored values".into()),
                    now,
                    out,
                );
            }
            return;
        };
        let seq = self.send_new(i, body, now, out);
        let t = self.timing.param_timeout_ms.max(1);
        if let Some(job) = self.blimps[i].job.as_mut() {
            job.attempts += 1;
            job.inflight = Some(Inflight {
                seq,
                attempts: 1,
                next_at: now + t,
            });
        }
    }

    pub(super) fn step_done(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        let mut stage_change = None;
        if let Some(job) = self.blimps[i].job.as_mut() {
            let old = job.steps.pop_front();
            job.inflight = None;
            if let (Some(o), Some(n)) = (old, job.steps.front())
                && o.stage() != n.stage()
            {
                stage_change = Some((job.op, n.stage()));
            }
        }
        if let Some((op, st)) = stage_change {
            self.progress(i, op, st, out);
        }
        self.advance_job(i, now, out);
    }

    pub(super) fn end_job(
        &mut self,
        i: usize,
        outcome: api::Outcome,
        stage: &str,
        reason: Option<String>,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let Some(job) = self.blimps[i].job.take() else {
            return;
        };
        let (outcome, stage, reason) = if job.cancelled {
            (
                api::Outcome::Failed,
                "cancelled",
                Some(cancelled_reason(stage, reason)),
            )
        } else {
            (outcome, stage, reason)
        };
        let b = &self.blimps[i];
        let committed_hash = match outcome {
            api::Outcome::Committed => job.verified_hash,
            _ => None,
        };
        let stored_hash = committed_hash
            .or(b.hb.map(|h| h.stored_hash))
            .map(|h| format!("{h:08x}"));
        if outcome == api::Outcome::Committed {
            // A batched push knows the hash it verified and committed; otherwise the
            // confirming heartbeat's.
            let h = job.verified_hash.or(b.hb.map(|h| h.stored_hash));
            self.blimps[i].expected_hash = h;
        }
        let b = &self.blimps[i];
        let r = api::BlimpResult {
            blimp: b.label(),
            mac: b.mac.to_string(),
            outcome,
            stage: stage.into(),
            reason: reason.clone(),
            attempts: job.attempts,
            stored_hash: if job.reading { None } else { stored_hash },
            elapsed_ms: now.saturating_sub(job.started),
        };
        let mac = b.mac;
        if let Some(o) = self.ops.get_mut(&job.op) {
            o.results.insert(mac, r);
        }
        if job.cancelled {
            let why = reason.clone().unwrap_or_default();
            self.blimp_event(
                i,
                now,
                "warn",
                "param_cancelled",
                |label| format!("{label}: parameters cancelled: {why}"),
                out,
            );
        } else if outcome == api::Outcome::Failed || outcome == api::Outcome::NotCommitted {
            self.blimp_event(
                i,
                now,
                "warn",
                "param_failed",
                |label| {
                    format!(
                        "{label}: parameters {stage}: {}",
                        reason.unwrap_or_default()
                    )
                },
                out,
            );
        }
        self.progress(i, job.op, stage, out);
        self.finish_op_if_done(job.op, out);
        self.start_next_job(i, now, out);
    }

    pub(super) fn finish_op_if_done(&mut self, op: u64, out: &mut Vec<Output>) {
        let done = self
            .ops
            .get(&op)
            .is_some_and(|o| o.results.len() >= o.macs.len());
        if !done {
            return;
        }
        let Some(o) = self.ops.remove(&op) else {
            return;
        };
        let result = match &o.plan {
            ParamPlan::Get { ids } => {
                let mut v = Vec::new();
                for mac in &o.macs {
                    let Some(&i) = self.index.get(mac) else {
                        continue;
                    };
                    let b = &self.blimps[i];
                    let r = o.results.get(mac);
                    let failed = r.is_some_and(|r| r.outcome == api::Outcome::Failed);
                    let entries = ids
                        .iter()
                        .filter_map(|id| mochi_params::def(*id))
                        .map(|d| api::ParamEntry {
                            name: d.name.into(),
                            active: b.active.get(&d.id).map(|v| value_json(*v)),
                            stored: b.stored.get(&d.id).map(|v| value_json(*v)),
                            default: value_json(d.default),
                        })
                        .collect();
                    v.push(api::BlimpParams {
                        blimp: b.label(),
                        entries,
                        error: if failed {
                            r.and_then(|r| r.reason.clone())
                        } else {
                            None
                        },
                    });
                }
                to_json(&v)
            }
            _ => {
                let mut rep = api::PushReport::default();
                for mac in &o.macs {
                    if let Some(r) = o.results.get(mac) {
                        rep.results.push(r.clone());
                    }
                }
                to_json(&rep)
            }
        };
        out.push(Output::Reply { req: o.req, result });
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn on_param_value(
        &mut self,
        i: usize,
        id: u16,
        bank: Bank,
        value: Value,
        result: ParamResult,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let Some(job) = &self.blimps[i].job else {
            return;
        };
        if job.inflight.is_none() {
            return;
        }
        match job.steps.front() {
            Some(Step::Set(sid, want)) if *sid == id && bank == Bank::Active => {
                let want = *want;
                match result {
                    ParamResult::Ok if value == want => self.step_done(i, now, out),
                    ParamResult::Ok | ParamResult::Busy => {} // stale echo or busy: the retry timer resends
                    r => {
                        self.param_refused(i, "set", id, r, now, out);
                    }
                }
            }
            Some(Step::Get(gid, gbank)) if *gid == id && *gbank == bank => {
                let want = match self.ops.get(&job.op).map(|o| &o.plan) {
                    Some(ParamPlan::Set { values, .. }) => {
                        values.iter().find(|(x, _)| *x == id).map(|(_, v)| *v)
                    }
                    _ => None,
                };
                match (result, want) {
                    (ParamResult::Ok, Some(w)) if w == value => self.step_done(i, now, out),
                    (ParamResult::Ok, Some(w)) => {
                        // Read-back disagrees: set it again (one retry path), never accept it.
                        if let Some(job) = self.blimps[i].job.as_mut() {
                            job.steps.push_front(Step::Set(id, w));
                            job.inflight = None;
                        }
                        self.advance_job(i, now, out);
                    }
                    (ParamResult::Ok, None) => self.step_done(i, now, out),
                    (ParamResult::Busy, _) => {}
                    (r, _) => {
                        self.param_refused(i, "verify", id, r, now, out);
                    }
                }
            }
            _ => {}
        }
    }

    /// End blimp `i`'s job: at `stage`, the blimp answered parameter `id` with `r`.
    pub(super) fn param_refused(
        &mut self,
        i: usize,
        stage: &str,
        id: u16,
        r: ParamResult,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let name = mochi_params::def(id).map(|d| d.name).unwrap_or("?");
        let reason = format!("{name}: {}", param_result_text(r));
        self.end_job(i, api::Outcome::Failed, stage, Some(reason), now, out);
    }

    pub(super) fn on_commit_result(
        &mut self,
        i: usize,
        result: ParamResult,
        _stored_hash: u32,
        h: &Header,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        if self.blimps[i]
            .job
            .as_ref()
            .is_some_and(|j| j.batch.is_some())
        {
            let input = TxnInput::Reverted {
                result,
                stored_hash: _stored_hash,
                epoch: h.epoch,
                counter: h.counter,
            };
            self.txn_input(i, input, now, out);
            return;
        }
        let Some(job) = &self.blimps[i].job else {
            return;
        };
        if job.inflight.is_none()
            || !matches!(job.steps.front(), Some(Step::Commit) | Some(Step::Revert))
        {
            return;
        }
        let stage = job.steps.front().map(Step::stage).unwrap_or("commit");
        let confirmed = matches!(job.steps.front(), Some(Step::Commit))
            && job.verified_hash == Some(_stored_hash);
        match result {
            ParamResult::Ok if confirmed => {
                // The stored bank is the active bank the push verified.
                self.blimps[i].expected_hash = Some(_stored_hash);
                self.step_done(i, now, out);
            }
            ParamResult::Ok => {
                let until = now + self.timing.param_confirm_ms;
                if let Some(job) = self.blimps[i].job.as_mut() {
                    job.steps.pop_front();
                    job.inflight = None;
                    job.steps.push_front(Step::Confirm {
                        epoch: h.epoch,
                        counter: h.counter,
                        until,
                    });
                    let op = job.op;
                    self.progress(i, op, "confirm", out);
                }
                // A heartbeat may already be newer than... no: wait for the next one.
            }
            ParamResult::Busy => {}
            ParamResult::NotSafe => {
                let why = self.not_safe_reason(i);
                self.end_job(i, api::Outcome::NotCommitted, stage, Some(why), now, out);
            }
            r => self.end_job(
                i,
                api::Outcome::Failed,
                stage,
                Some(param_result_text(r).into()),
                now,
                out,
            ),
        }
    }

    /// Why blimp `i` did not commit: it is not in a safe state.
    pub(super) fn not_safe_reason(&self, i: usize) -> String {
        let st = self.blimps[i]
            .hb
            .map(|h| api_state(h.state))
            .unwrap_or_default();
        format!(
            "not in a safe state ({st}): values are active but not stored; land it and push again"
        )
    }

    pub(super) fn on_param_heartbeat(
        &mut self,
        i: usize,
        hb: &Heartbeat,
        h: &Header,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        self.restore_due_heartbeat(i, hb, now, out);
        if self.blimps[i]
            .job
            .as_ref()
            .is_some_and(|j| j.batch.is_some())
        {
            let input = TxnInput::Heartbeat {
                active_hash: hb.active_hash,
                stored_hash: hb.stored_hash,
                epoch: h.epoch,
                counter: h.counter,
            };
            self.txn_input(i, input, now, out);
            return;
        }
        let Some(job) = &self.blimps[i].job else {
            return;
        };
        // A batched push's commit whose answer was lost: the heartbeat's stored hash is the
        // active hash the push verified (a retransmitted commit is only acknowledged).
        if matches!(job.steps.front(), Some(Step::Commit))
            && job.inflight.is_some()
            && job.verified_hash == Some(hb.stored_hash)
            && hb.active_hash == hb.stored_hash
        {
            self.blimps[i].expected_hash = Some(hb.stored_hash);
            self.step_done(i, now, out);
            return;
        }
        if let Some(Step::Confirm { epoch, counter, .. }) = job.steps.front() {
            let newer = (h.epoch, h.counter) > (*epoch, *counter);
            if newer {
                if hb.stored_hash == hb.active_hash {
                    self.blimps[i].expected_hash = Some(hb.stored_hash);
                    self.step_done(i, now, out);
                } else {
                    self.end_job(
                        i,
                        api::Outcome::Failed,
                        "confirm",
                        Some(format!(
                            "stored hash {:08x} differs from active hash {:08x} after the commit",
                            hb.stored_hash, hb.active_hash
                        )),
                        now,
                        out,
                    );
                }
            }
        }
    }

    /// Retry blimp `i`'s parameter step when due; end the job when it runs out of attempts
    /// or its confirmation of time.
    pub(super) fn params_tick(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        if self.blimps[i]
            .job
            .as_ref()
            .is_some_and(|j| j.batch.is_some())
        {
            self.txn_tick(i, now, out);
            return;
        }
        // Parameter retries.
        let retry = self.blimps[i].job.as_ref().and_then(|j| {
            if let Some(Step::Confirm { until, .. }) = j.steps.front() {
                return if now >= *until { Some(None) } else { None };
            }
            j.inflight
                .as_ref()
                .filter(|f| now >= f.next_at)
                .map(|f| Some((f.seq, f.attempts)))
        });
        match retry {
            Some(None) => {
                self.end_job(
                    i,
                    api::Outcome::Failed,
                    "confirm",
                    Some("no heartbeat confirmed the stored hash".into()),
                    now,
                    out,
                );
            }
            Some(Some((seq, attempts))) => {
                if attempts >= self.timing.param_attempts {
                    let stage = self.blimps[i]
                        .job
                        .as_ref()
                        .and_then(|j| j.steps.front())
                        .map(Step::stage)
                        .unwrap_or("set");
                    self.end_job(
                        i,
                        api::Outcome::Failed,
                        stage,
                        Some(format!("no answer after {attempts} attempts")),
                        now,
                        out,
                    );
                } else if let Some(step) = self.blimps[i]
                    .job
                    .as_ref()
                    .and_then(|j| j.steps.front().cloned())
                {
                    let body = step.body().unwrap_or(Body::Ack);
                    self.send_seq(i, body, seq, now, out);
                    let back = self.timing.param_backoff().delay(sent(attempts + 1));
                    if let Some(job) = self.blimps[i].job.as_mut() {
                        job.attempts += 1;
                        if let Some(f) = job.inflight.as_mut() {
                            f.attempts += 1;
                            f.next_at = now + back;
                        }
                    }
                }
            }
            None => {}
        }
    }

    /// A parameter request of `client` for the blimps `blimps` names: refused with the reason
    /// when no link of theirs can carry it, else started (answered when every blimp is done).
    pub(super) fn request_params(
        &mut self,
        client: ClientId,
        req: ReqId,
        blimps: &[String],
        plan: ParamPlan,
        now: Millis,
        out: &mut Vec<Output>,
    ) -> Result<Option<serde_json::Value>, RpcError> {
        let targets = self.resolve_many(blimps)?;
        let needs_read_back = matches!(plan, ParamPlan::Get { .. } | ParamPlan::RevertStored);
        if needs_read_back
            && !targets.is_empty()
            && targets.iter().all(|&i| !self.caps_of(i).read_back)
        {
            let what = if matches!(plan, ParamPlan::Get { .. }) {
                "read parameters back"
            } else {
                "revert parameters"
            };
            let names: Vec<String> = targets
                .iter()
                .filter_map(|&i| self.link_of(i))
                .map(|k| self.links[k].name.clone())
                .collect::<std::collections::BTreeSet<_>>()
                .into_iter()
                .collect();
            return Err(RpcError::with_data(
                codes::UNSUPPORTED,
                format!(
                    "the link {} cannot {what} (no read-back): values pushed through it are sent unverified",
                    names.join(", ")
                ),
                json!({ "capability": "read_back" }),
            ));
        }
        if !matches!(plan, ParamPlan::Get { .. }) {
            self.can_transmit()?;
        } else if !self.caps.transmit && !self.links.iter().any(|l| l.caps.transmit) {
            return Err(RpcError::new(
                codes::UNSUPPORTED,
                "this link cannot transmit (replay)",
            ));
        }
        self.start_params(client, req, targets, plan, now, out);
        Ok(None)
    }
}
