//! Parameter transactions: set, verify by read-back, commit and confirm by heartbeat; read both
//! banks; revert to the stored bank; the work of a client that leaves is cancelled and what it
//! changed restored.
//!
//! [`ParamJob`] is one blimp's job (`handle(input, now) -> outputs`): the value-at-a-time
//! exchange of a blimp below protocol 1.2, and the commit and confirmation of any push; a
//! batched push is the job's [`BatchTxn`] (`batch.rs`). The swarm state queues and starts
//! the jobs, feeds them (`job_input`, `txn_input`) and reports their results.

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
    /// The values of a set (what a read-back must find), empty for other plans.
    pub(super) sets: Vec<(u16, Value)>,
    /// The job ends `committed` (a set that commits, a revert).
    pub(super) commits: bool,
    pub(super) timing: JobTiming,
    /// The job ended (its `End` output is out).
    pub(super) over: bool,
}

#[derive(Debug, Clone)]
pub(super) struct ParamOp {
    pub(super) req: ReqId,
    pub(super) client: ClientId,
    pub(super) macs: Vec<Mac>,
    pub(super) plan: ParamPlan,
    pub(super) results: BTreeMap<Mac, api::BlimpResult>,
}

/// The timers and limits of a per-value job, from the station's [`Timing`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct JobTiming {
    /// The answer timeout of one frame (`param_timeout_ms`).
    pub(super) timeout_ms: Millis,
    /// Retries of a frame (`param_backoff`).
    pub(super) backoff: Backoff,
    /// Transmissions of one frame before the job gives up (`param_attempts`).
    pub(super) attempts: u32,
    /// How long a commit waits for the heartbeat that confirms it (`param_confirm_ms`).
    pub(super) confirm_ms: Millis,
}

impl JobTiming {
    pub(super) fn of(t: &Timing) -> Self {
        Self {
            timeout_ms: t.param_timeout_ms.max(1),
            backoff: t.param_backoff(),
            attempts: t.param_attempts,
            confirm_ms: t.param_confirm_ms,
        }
    }
}

/// An input of a per-value job (its steps; a batched push is [`BatchTxn`]'s).
#[derive(Debug, Clone, Copy)]
pub(super) enum JobInput {
    /// Send the current step, if none is in flight, or finish.
    Advance,
    /// A `ParamValue` answer.
    Value {
        id: u16,
        bank: Bank,
        value: Value,
        result: ParamResult,
    },
    /// A `ParamCommitResult`, in a frame of this epoch and counter.
    CommitResult {
        result: ParamResult,
        stored_hash: u32,
        epoch: u32,
        counter: u32,
    },
    /// A heartbeat's banks, in a frame of this epoch and counter.
    Heartbeat {
        active_hash: u32,
        stored_hash: u32,
        epoch: u32,
        counter: u32,
    },
    /// Time passed: the retry of the step in flight, the confirmation's time.
    Tick,
    /// The job's client left: undo what it changed.
    Cancel,
}

/// An output of a per-value job.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum JobOutput {
    /// Send `body` as a new frame and tell the job its seq ([`ParamJob::sent_as`]).
    Send(Body),
    /// Retransmit `body` with its `seq`.
    Resend { body: Body, seq: u16 },
    /// The job is at `stage`.
    Progress(&'static str),
    /// The blimp's stored bank is confirmed, with this hash.
    Stored(u32),
    /// The job ends (the last output of the job).
    End {
        outcome: api::Outcome,
        stage: &'static str,
        reason: Option<String>,
    },
    /// The job ends at `stage`: the blimp refused the commit, not being in a safe state
    /// (the swarm state words why).
    NotSafe { stage: &'static str },
}

impl ParamJob {
    /// Takes one input at `now`; an `End` or `NotSafe` output is the last one, and the job
    /// takes no input after it. Only the job's steps: a job with a batched push in progress
    /// takes none.
    pub(super) fn handle(&mut self, input: JobInput, now: Millis) -> Vec<JobOutput> {
        let mut out = Vec::new();
        if self.over || self.batch.is_some() {
            return out;
        }
        match input {
            JobInput::Advance => self.advance(now, &mut out),
            JobInput::Value {
                id,
                bank,
                value,
                result,
            } => self.value(id, bank, value, result, now, &mut out),
            JobInput::CommitResult {
                result,
                stored_hash,
                epoch,
                counter,
            } => self.commit_result(result, stored_hash, (epoch, counter), now, &mut out),
            JobInput::Heartbeat {
                active_hash,
                stored_hash,
                epoch,
                counter,
            } => self.heartbeat(active_hash, stored_hash, (epoch, counter), now, &mut out),
            JobInput::Tick => self.tick(now, &mut out),
            JobInput::Cancel => self.cancel(now, &mut out),
        }
        out
    }

    /// The frame of a `Send` went out as `seq`.
    pub(super) fn sent_as(&mut self, seq: u16) {
        if let Some(f) = self.inflight.as_mut() {
            f.seq = seq;
        }
    }

    fn end(
        &mut self,
        outcome: api::Outcome,
        stage: &'static str,
        reason: Option<String>,
        out: &mut Vec<JobOutput>,
    ) {
        self.over = true;
        out.push(JobOutput::End {
            outcome,
            stage,
            reason,
        });
    }

    /// Send the current step (if none in flight), or finish.
    fn advance(&mut self, now: Millis, out: &mut Vec<JobOutput>) {
        if self.inflight.is_some() {
            return;
        }
        let Some(step) = self.steps.front().cloned() else {
            if self.cancelled {
                self.end(api::Outcome::Failed, "done", None, out);
                return;
            }
            let outcome = if self.commits {
                api::Outcome::Committed
            } else {
                api::Outcome::Applied
            };
            self.end(outcome, "done", None, out);
            return;
        };
        let Some(body) = step.body() else {
            if let Step::Confirm { until, .. } = step
                && now >= until
            {
                let why = "no heartbeat confirmed the stored values".to_string();
                self.end(api::Outcome::Failed, "confirm", Some(why), out);
            }
            return;
        };
        out.push(JobOutput::Send(body));
        self.attempts += 1;
        self.inflight = Some(Inflight {
            seq: 0,
            attempts: 1,
            next_at: now + self.timing.timeout_ms,
        });
    }

    fn step_done(&mut self, now: Millis, out: &mut Vec<JobOutput>) {
        let old = self.steps.pop_front();
        self.inflight = None;
        if let (Some(o), Some(n)) = (old, self.steps.front())
            && o.stage() != n.stage()
        {
            out.push(JobOutput::Progress(n.stage()));
        }
        self.advance(now, out);
    }

    fn value(
        &mut self,
        id: u16,
        bank: Bank,
        value: Value,
        result: ParamResult,
        now: Millis,
        out: &mut Vec<JobOutput>,
    ) {
        if self.inflight.is_none() {
            return;
        }
        match self.steps.front() {
            Some(Step::Set(sid, want)) if *sid == id && bank == Bank::Active => {
                let want = *want;
                match result {
                    ParamResult::Ok if value == want => self.step_done(now, out),
                    ParamResult::Ok | ParamResult::Busy => {} // stale echo or busy: the retry timer resends
                    r => self.refused("set", id, r, out),
                }
            }
            Some(Step::Get(gid, gbank)) if *gid == id && *gbank == bank => {
                let want = self.sets.iter().find(|(x, _)| *x == id).map(|(_, v)| *v);
                match (result, want) {
                    (ParamResult::Ok, Some(w)) if w == value => self.step_done(now, out),
                    (ParamResult::Ok, Some(w)) => {
                        // Read-back disagrees: set it again (one retry path), never accept it.
                        self.steps.push_front(Step::Set(id, w));
                        self.inflight = None;
                        self.advance(now, out);
                    }
                    (ParamResult::Ok, None) => self.step_done(now, out),
                    (ParamResult::Busy, _) => {}
                    (r, _) => self.refused("verify", id, r, out),
                }
            }
            _ => {}
        }
    }

    /// The job ends: at `stage`, the blimp answered parameter `id` with `r`.
    fn refused(&mut self, stage: &'static str, id: u16, r: ParamResult, out: &mut Vec<JobOutput>) {
        let name = mochi_params::def(id).map(|d| d.name).unwrap_or("?");
        let reason = format!("{name}: {}", param_result_text(r));
        self.end(api::Outcome::Failed, stage, Some(reason), out);
    }

    fn commit_result(
        &mut self,
        result: ParamResult,
        stored_hash: u32,
        rx: (u32, u32),
        now: Millis,
        out: &mut Vec<JobOutput>,
    ) {
        if self.inflight.is_none()
            || !matches!(self.steps.front(), Some(Step::Commit) | Some(Step::Revert))
        {
            return;
        }
        let stage = self.steps.front().map(Step::stage).unwrap_or("commit");
        let confirmed = matches!(self.steps.front(), Some(Step::Commit))
            && self.verified_hash == Some(stored_hash);
        match result {
            ParamResult::Ok if confirmed => {
                // The stored bank is the active bank the push verified.
                out.push(JobOutput::Stored(stored_hash));
                self.step_done(now, out);
            }
            ParamResult::Ok => {
                // Wait for a heartbeat newer than this answer.
                self.steps.pop_front();
                self.inflight = None;
                self.steps.push_front(Step::Confirm {
                    epoch: rx.0,
                    counter: rx.1,
                    until: now + self.timing.confirm_ms,
                });
                out.push(JobOutput::Progress("confirm"));
            }
            ParamResult::Busy => {}
            ParamResult::NotSafe => {
                self.over = true;
                out.push(JobOutput::NotSafe { stage });
            }
            r => self.end(
                api::Outcome::Failed,
                stage,
                Some(param_result_text(r).into()),
                out,
            ),
        }
    }

    fn heartbeat(
        &mut self,
        active_hash: u32,
        stored_hash: u32,
        rx: (u32, u32),
        now: Millis,
        out: &mut Vec<JobOutput>,
    ) {
        // A batched push's commit whose answer was lost: the heartbeat's stored hash is the
        // active hash the push verified (a retransmitted commit is only acknowledged).
        if matches!(self.steps.front(), Some(Step::Commit))
            && self.inflight.is_some()
            && self.verified_hash == Some(stored_hash)
            && active_hash == stored_hash
        {
            out.push(JobOutput::Stored(stored_hash));
            self.step_done(now, out);
            return;
        }
        if let Some(Step::Confirm { epoch, counter, .. }) = self.steps.front()
            && rx > (*epoch, *counter)
        {
            if stored_hash == active_hash {
                out.push(JobOutput::Stored(stored_hash));
                self.step_done(now, out);
            } else {
                let why = format!(
                    "stored hash {stored_hash:08x} differs from active hash {active_hash:08x} \
                     after the commit"
                );
                self.end(api::Outcome::Failed, "confirm", Some(why), out);
            }
        }
    }

    /// Retry the step in flight when due; end the job when it runs out of attempts or its
    /// confirmation of time.
    fn tick(&mut self, now: Millis, out: &mut Vec<JobOutput>) {
        if let Some(Step::Confirm { until, .. }) = self.steps.front() {
            if now >= *until {
                let why = "no heartbeat confirmed the stored hash".to_string();
                self.end(api::Outcome::Failed, "confirm", Some(why), out);
            }
            return;
        }
        let Some((seq, attempts)) = self
            .inflight
            .as_ref()
            .filter(|f| now >= f.next_at)
            .map(|f| (f.seq, f.attempts))
        else {
            return;
        };
        if attempts >= self.timing.attempts {
            let stage = self.steps.front().map(Step::stage).unwrap_or("set");
            let why = format!("no answer after {attempts} attempts");
            self.end(api::Outcome::Failed, stage, Some(why), out);
            return;
        }
        let Some(step) = self.steps.front() else {
            return;
        };
        let body = step.body().unwrap_or(Body::Ack);
        out.push(JobOutput::Resend { body, seq });
        let back = self.timing.backoff.delay(sent(attempts + 1));
        self.attempts += 1;
        if let Some(f) = self.inflight.as_mut() {
            f.attempts += 1;
            f.next_at = now + back;
        }
    }

    /// The client left: a job that has sent a value restores the active bank from the
    /// stored bank (`ParamRevert`); one whose commit is out finishes; one that changed
    /// nothing ends.
    fn cancel(&mut self, now: Millis, out: &mut Vec<JobOutput>) {
        self.cancelled = true;
        let sets_left = self
            .steps
            .iter()
            .filter(|s| matches!(s, Step::Set(..)))
            .count();
        let sets = self.sets.len();
        let set_in_flight =
            self.inflight.is_some() && matches!(self.steps.front(), Some(Step::Set(..)));
        let committing = !self
            .steps
            .iter()
            .any(|s| matches!(s, Step::Set(..) | Step::Get(..)))
            && sets > 0;
        if committing {
            // The commit is out: the values are stored; let it confirm.
            self.cancelled = false;
            return;
        }
        let changed = sets > 0 && (sets_left < sets || set_in_flight);
        if !changed {
            let why = Some("nothing was changed".to_string());
            self.end(api::Outcome::Failed, "cancelled", why, out);
            return;
        }
        self.steps.clear();
        self.steps.push_back(Step::Revert);
        self.inflight = None;
        self.advance(now, out);
    }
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
            self.job_input(i, JobInput::Cancel, now, out);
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
            let sets = match &o.plan {
                ParamPlan::Set { values, .. } => values.clone(),
                _ => Vec::new(),
            };
            let commits = matches!(
                o.plan,
                ParamPlan::Set { commit: true, .. } | ParamPlan::RevertStored
            );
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
                sets,
                commits,
                timing: JobTiming::of(&self.timing),
                over: false,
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
        self.job_input(i, JobInput::Advance, now, out);
    }

    /// Feeds `input` to blimp `i`'s job, if it has one, and carries out what it decides:
    /// frames, progress, the confirmed stored hash and the job's end.
    pub(super) fn job_input(
        &mut self,
        i: usize,
        input: JobInput,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let Some(job) = self.blimps[i].job.as_mut() else {
            return;
        };
        let op = job.op;
        for o in job.handle(input, now) {
            match o {
                JobOutput::Send(body) => {
                    let seq = self.send_new(i, body, now, out);
                    if let Some(job) = self.blimps[i].job.as_mut() {
                        job.sent_as(seq);
                    }
                }
                JobOutput::Resend { body, seq } => self.send_seq(i, body, seq, now, out),
                JobOutput::Progress(stage) => self.progress(i, op, stage, out),
                JobOutput::Stored(hash) => self.blimps[i].expected_hash = Some(hash),
                JobOutput::End {
                    outcome,
                    stage,
                    reason,
                } => {
                    self.end_job(i, outcome, stage, reason, now, out);
                    return;
                }
                JobOutput::NotSafe { stage } => {
                    let why = self.not_safe_reason(i);
                    self.end_job(i, api::Outcome::NotCommitted, stage, Some(why), now, out);
                    return;
                }
            }
        }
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
        let input = JobInput::Value {
            id,
            bank,
            value,
            result,
        };
        self.job_input(i, input, now, out);
    }

    /// A commit's (or a restore's revert's) answer: to the batched push, when one runs, else
    /// to the per-value job.
    pub(super) fn on_commit_result(
        &mut self,
        i: usize,
        result: ParamResult,
        stored_hash: u32,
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
                stored_hash,
                epoch: h.epoch,
                counter: h.counter,
            };
            self.txn_input(i, input, now, out);
            return;
        }
        let input = JobInput::CommitResult {
            result,
            stored_hash,
            epoch: h.epoch,
            counter: h.counter,
        };
        self.job_input(i, input, now, out);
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
        let input = JobInput::Heartbeat {
            active_hash: hb.active_hash,
            stored_hash: hb.stored_hash,
            epoch: h.epoch,
            counter: h.counter,
        };
        self.job_input(i, input, now, out);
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
        self.job_input(i, JobInput::Tick, now, out);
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

#[cfg(test)]
mod tests {
    use super::*;
    use mochi_params::ids::{KDZ, KPZ};

    const TIMING: JobTiming = JobTiming {
        timeout_ms: 100,
        backoff: Backoff {
            base_ms: 100,
            max_ms: 400,
            max_attempts: u8::MAX,
        },
        attempts: 3,
        confirm_ms: 1000,
    };

    fn values() -> Vec<(u16, Value)> {
        vec![(KPZ.id(), Value::F32(1.25)), (KDZ.id(), Value::F32(0.75))]
    }

    /// The job of a set of `values` (as `start_next_job` builds it for a blimp below 1.2).
    fn set_job(values: &[(u16, Value)], commit: bool) -> ParamJob {
        let mut steps: VecDeque<Step> = values.iter().map(|&(id, v)| Step::Set(id, v)).collect();
        steps.extend(values.iter().map(|&(id, _)| Step::Get(id, Bank::Active)));
        if commit {
            steps.push_back(Step::Commit);
        }
        ParamJob {
            op: 1,
            steps,
            inflight: None,
            attempts: 0,
            started: 0,
            reading: false,
            cancelled: false,
            batch: None,
            verified_hash: None,
            sets: values.to_vec(),
            commits: commit,
            timing: TIMING,
            over: false,
        }
    }

    /// Feeds `input` to `job`, giving a new frame the next seq as the swarm state does.
    fn feed(job: &mut ParamJob, input: JobInput, now: Millis) -> Vec<JobOutput> {
        let outs = job.handle(input, now);
        if outs.iter().any(|o| matches!(o, JobOutput::Send(_))) {
            let seq = job.attempts as u16;
            job.sent_as(seq);
        }
        outs
    }

    fn answer(id: u16, bank: Bank, value: Value) -> JobInput {
        JobInput::Value {
            id,
            bank,
            value,
            result: ParamResult::Ok,
        }
    }

    fn heartbeat(hash: u32, counter: u32) -> JobInput {
        JobInput::Heartbeat {
            active_hash: hash,
            stored_hash: hash,
            epoch: 7,
            counter,
        }
    }

    #[test]
    fn a_set_goes_value_by_value_is_read_back_then_committed_and_confirmed_by_a_newer_heartbeat() {
        let v = values();
        let (a, b) = (v[0], v[1]);
        let mut job = set_job(&v, true);
        let send = |body| vec![JobOutput::Send(body)];
        assert_eq!(
            feed(&mut job, JobInput::Advance, 0),
            send(Body::ParamSet {
                id: a.0,
                value: a.1
            })
        );
        assert_eq!(
            feed(&mut job, answer(a.0, Bank::Active, a.1), 10),
            send(Body::ParamSet {
                id: b.0,
                value: b.1
            })
        );
        let get_a = Body::ParamGet {
            id: a.0,
            bank: Bank::Active,
        };
        assert_eq!(
            feed(&mut job, answer(b.0, Bank::Active, b.1), 20),
            [JobOutput::Progress("verify"), JobOutput::Send(get_a)]
        );
        feed(&mut job, answer(a.0, Bank::Active, a.1), 30);
        assert_eq!(
            feed(&mut job, answer(b.0, Bank::Active, b.1), 40),
            [
                JobOutput::Progress("commit"),
                JobOutput::Send(Body::ParamCommit)
            ]
        );
        let commit = JobInput::CommitResult {
            result: ParamResult::Ok,
            stored_hash: 0xabcd,
            epoch: 7,
            counter: 10,
        };
        assert_eq!(feed(&mut job, commit, 50), [JobOutput::Progress("confirm")]);
        // A heartbeat no newer than the commit's answer does not confirm it.
        assert!(feed(&mut job, heartbeat(0xabcd, 10), 60).is_empty());
        assert_eq!(
            feed(&mut job, heartbeat(0xabcd, 11), 70),
            [
                JobOutput::Stored(0xabcd),
                JobOutput::End {
                    outcome: api::Outcome::Committed,
                    stage: "done",
                    reason: None
                }
            ]
        );
    }

    #[test]
    fn a_read_back_that_disagrees_sets_the_value_again() {
        let v = values();
        let mut job = set_job(&v[..1], false);
        feed(&mut job, JobInput::Advance, 0);
        feed(&mut job, answer(v[0].0, Bank::Active, v[0].1), 10);
        assert_eq!(
            feed(&mut job, answer(v[0].0, Bank::Active, Value::F32(9.0)), 20),
            [JobOutput::Send(Body::ParamSet {
                id: v[0].0,
                value: v[0].1
            })]
        );
    }

    #[test]
    fn a_step_without_answer_is_retried_with_backoff_then_given_up() {
        let mut job = set_job(&values(), false);
        feed(&mut job, JobInput::Advance, 0);
        let resent = |outs: Vec<JobOutput>| {
            outs.iter()
                .filter(|o| matches!(o, JobOutput::Resend { seq: 1, .. }))
                .count()
        };
        assert_eq!(resent(feed(&mut job, JobInput::Tick, 99)), 0);
        assert_eq!(resent(feed(&mut job, JobInput::Tick, 100)), 1);
        assert_eq!(resent(feed(&mut job, JobInput::Tick, 299)), 0);
        assert_eq!(resent(feed(&mut job, JobInput::Tick, 300)), 1);
        assert_eq!(
            feed(&mut job, JobInput::Tick, 700),
            [JobOutput::End {
                outcome: api::Outcome::Failed,
                stage: "set",
                reason: Some("no answer after 3 attempts".into())
            }]
        );
    }

    #[test]
    fn a_refused_value_names_the_parameter_and_a_commit_refused_as_unsafe_says_so() {
        let v = values();
        let mut job = set_job(&v, false);
        feed(&mut job, JobInput::Advance, 0);
        let refused = JobInput::Value {
            id: v[0].0,
            bank: Bank::Active,
            value: v[0].1,
            result: ParamResult::OutOfRange,
        };
        assert_eq!(
            feed(&mut job, refused, 10),
            [JobOutput::End {
                outcome: api::Outcome::Failed,
                stage: "set",
                reason: Some("kpz: value out of range".into())
            }]
        );
        let mut job = set_job(&[], true);
        feed(&mut job, JobInput::Advance, 0);
        let not_safe = JobInput::CommitResult {
            result: ParamResult::NotSafe,
            stored_hash: 0,
            epoch: 7,
            counter: 3,
        };
        assert_eq!(
            feed(&mut job, not_safe, 10),
            [JobOutput::NotSafe { stage: "commit" }]
        );
    }

    #[test]
    fn a_cancel_reverts_once_a_value_is_sent_but_lets_a_sent_commit_confirm() {
        let v = values();
        let mut job = set_job(&v, true);
        assert_eq!(
            feed(&mut job, JobInput::Cancel, 0),
            [JobOutput::End {
                outcome: api::Outcome::Failed,
                stage: "cancelled",
                reason: Some("nothing was changed".into())
            }]
        );
        let mut job = set_job(&v, true);
        feed(&mut job, JobInput::Advance, 0);
        assert_eq!(
            feed(&mut job, JobInput::Cancel, 10),
            [JobOutput::Send(Body::ParamRevert)]
        );
        let mut job = set_job(&v[..1], true);
        feed(&mut job, JobInput::Advance, 0);
        feed(&mut job, answer(v[0].0, Bank::Active, v[0].1), 10);
        feed(&mut job, answer(v[0].0, Bank::Active, v[0].1), 20);
        assert!(feed(&mut job, JobInput::Cancel, 30).is_empty());
        assert!(!job.cancelled);
    }
}
