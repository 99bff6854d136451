//! The batched push to one blimp of protocol 1.2 (docs/protocol.md §6.5): the values travel
//! in `ParamSetBatch` frames, several in flight under the seq/ack window, each retried on
//! its timer and at once when the blimp acknowledges it without its result reaching the
//! station; the push is verified by comparing the active-bank hash the station expects
//! (computed with mochi-params) with the one the blimp reports, and read back (`ParamRead`)
//! only when they disagree. One deadline covers the whole set and verify. A refusal, the
//! deadline or a cancel undoes what the push applied (the values the blimp reported before
//! each batch, sent back in reverse order) and verifies the undo by hash; a blimp that cannot
//! be reached to undo it is reported "active bank unverified" and undone when it is heard.
//!
//! [`BatchTxn`] is one blimp's push (`handle(input, now) -> outputs`): it takes the blimp's
//! answers, acknowledgements, send statuses, heartbeats and time as [`TxnInput`] and decides
//! the frames to send, the progress and the end ([`TxnOutput`]); the swarm state feeds it
//! (`txn_input`) and carries its outputs out.

use super::*;
use mochi_params::{COUNT, Params};
use mochi_proto::radio::{
    MAX_PARAM_BATCH, MAX_PARAM_VALUES, ParamBatchResult, ParamPair, ParamRead, ParamSetBatch,
    ParamValues,
};
use mochi_proto::version::PARAM_BATCH_SINCE;

/// Frames of one push a blimp has in flight at once (inside the 32-seq ack window and the
/// 16 frames a blimp's link tracks).
pub(in crate::swarm) const TXN_WINDOW: usize = 8;

/// Rounds of read-back and re-send after a hash disagrees, before the push is undone.
const REPAIR_ROUNDS: u32 = 3;

/// Why the bank is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(in crate::swarm) enum ReadFor {
    /// The station does not know the blimp's whole active bank: read it first, so that the
    /// hash after the push can be predicted.
    Start,
    /// The reported hash disagrees with the expected one: find the values that differ.
    Repair,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(in crate::swarm) enum Stage {
    Read(ReadFor),
    Set,
    /// Every batch applied: wait for a heartbeat newer than the latest result.
    Verify,
    /// Undo what the push applied.
    Restore,
    /// Undo sent: wait for a heartbeat newer than the latest result.
    VerifyRestore,
}

impl Stage {
    fn name(self) -> &'static str {
        match self {
            Stage::Read(ReadFor::Start) => "read",
            Stage::Read(ReadFor::Repair) | Stage::Verify => "verify",
            Stage::Set => "set",
            Stage::Restore | Stage::VerifyRestore => "restore",
        }
    }
}

/// One frame of the push: a batch of values or a bank read.
#[derive(Debug, Clone)]
pub(in crate::swarm) struct TxnFrame {
    /// Batch: position of its first entry (`first`); read: the table position.
    key: u16,
    /// Batch: the entries.
    entries: Vec<(u16, Value)>,
    body: Body,
    seq: Option<u16>,
    sent: u32,
    next_at: Millis,
    /// When it was last handed to the link.
    queued_at: Millis,
    /// The dongle reported the send status of its latest transmission.
    aired: bool,
    /// A frame from the blimp acknowledged it, and its answer has not come: resend at once
    /// (the blimp answers a duplicate with its first answer).
    acked: bool,
    done: bool,
}

impl TxnFrame {
    fn batch(txn: u16, key: u16, entries: Vec<(u16, Value)>, commit: Option<u32>) -> Self {
        let body = Body::ParamSetBatch(ParamSetBatch {
            txn,
            first: key,
            entries: entries
                .iter()
                .map(|&(id, value)| ParamPair { id, value })
                .collect(),
            commit,
        });
        Self {
            key,
            entries,
            body,
            seq: None,
            sent: 0,
            next_at: 0,
            queued_at: 0,
            aired: false,
            acked: false,
            done: false,
        }
    }

    fn revert() -> Self {
        Self {
            key: 0,
            entries: Vec::new(),
            body: Body::ParamRevert,
            seq: None,
            sent: 0,
            next_at: 0,
            queued_at: 0,
            aired: false,
            acked: false,
            done: false,
        }
    }

    fn read(first: u16) -> Self {
        let count = u8::try_from(MAX_PARAM_VALUES).unwrap_or(u8::MAX);
        Self {
            key: first,
            entries: Vec::new(),
            body: Body::ParamRead(ParamRead {
                bank: Bank::Active,
                first,
                count,
            }),
            seq: None,
            sent: 0,
            next_at: 0,
            queued_at: 0,
            aired: false,
            acked: false,
            done: false,
        }
    }
}

/// A push's batched transaction on one blimp.
#[derive(Debug, Clone)]
pub(in crate::swarm) struct BatchTxn {
    txn: u16,
    stage: Stage,
    values: Vec<(u16, Value)>,
    frames: Vec<TxnFrame>,
    deadline: Millis,
    /// The blimp's boot epoch when the push started (a reboot resets its active bank).
    epoch: Option<u32>,
    /// Active hash before the push (heartbeat): what an undo must get back to.
    start_hash: Option<u32>,
    /// The active bank as read (`Read` stage) or known at the start.
    bank: Option<Params>,
    /// Values read so far (`Read` stage), by table position.
    read: Vec<Option<Value>>,
    /// Active hash expected after the push.
    expected: Option<u32>,
    /// Active hashes the blimp reported in this stage's answers.
    hashes: Vec<u32>,
    /// (epoch, counter) of the latest answer: a heartbeat newer than it reports the bank
    /// after every answered frame.
    last_rx: (u32, u32),
    /// Each id's active value before the push (the station's view, then what the blimp
    /// reported in `previous`).
    before: BTreeMap<u16, Value>,
    /// Ids the push may have changed (sent in a batch).
    touched: Vec<u16>,
    /// Ids the blimp reported applied.
    applied: Vec<u16>,
    /// Why the push is being undone: (stage, reason).
    failure: Option<(&'static str, String)>,
    /// An undo could not cover every value the push may have changed.
    partial_restore: bool,
    /// The active bank was the stored bank when the push started: `ParamRevert` undoes it
    /// even where the values before are not known.
    start_is_stored: bool,
    rounds: u32,
    /// The push commits: its last batch of values asks the blimp to commit the expected bank.
    commit: bool,
    /// A batch asking for the commit went out: the stored bank may be the pushed bank.
    commit_sent: bool,
    /// The outcome of the commit a batch asked for (the bank was the expected one).
    committed: Option<ParamResult>,
    timing: TxnTiming,
    /// The push ended (its `Ended` output is out).
    over: bool,
}

/// An undo the blimp was not reachable for: sent again when it is heard, until its active
/// hash is the one before the push.
#[derive(Debug, Clone, PartialEq)]
pub(in crate::swarm) struct RestoreDue {
    entries: Vec<(u16, Value)>,
    /// Undo by `ParamRevert` (the bank before the push was the stored bank).
    revert: bool,
    hash: Option<u32>,
    next_at: Millis,
}

/// The timers of a push, from the station's [`Timing`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(in crate::swarm) struct TxnTiming {
    /// The answer timeout of one frame (`param_timeout_ms`).
    pub(in crate::swarm) timeout_ms: Millis,
    /// Retries of a frame (`param_backoff`).
    pub(in crate::swarm) backoff: Backoff,
    /// What one push, and one undo, may take (`param_deadline_ms`).
    pub(in crate::swarm) deadline_ms: Millis,
}

impl TxnTiming {
    pub(in crate::swarm) fn of(t: &Timing) -> Self {
        Self {
            timeout_ms: t.param_timeout_ms.max(1),
            backoff: t.param_backoff(),
            deadline_ms: t.param_deadline_ms,
        }
    }
}

/// What a push knows of the blimp and the station when it starts.
#[derive(Debug, Clone, Copy)]
pub(in crate::swarm) struct TxnStart<'a> {
    /// Its transaction number (the rounds of the push count on from it).
    pub(in crate::swarm) txn: u16,
    /// The values, by id.
    pub(in crate::swarm) values: &'a [(u16, Value)],
    /// The last batch asks the blimp to commit the expected bank.
    pub(in crate::swarm) commit: bool,
    /// The station's view of the blimp's active bank.
    pub(in crate::swarm) active: &'a BTreeMap<u16, Value>,
    /// (active hash, stored hash) of the blimp's latest heartbeat.
    pub(in crate::swarm) hashes: Option<(u32, u32)>,
    /// The blimp's boot epoch, when it has been heard.
    pub(in crate::swarm) epoch: Option<u32>,
    pub(in crate::swarm) timing: TxnTiming,
}

/// An input of a push.
#[derive(Debug, Clone, Copy)]
pub(in crate::swarm) enum TxnInput<'a> {
    /// Send what the window allows (the push's start).
    Pump,
    /// Time passed: retries, the window, the deadline. `statuses`: the blimp's link reports
    /// the send status of each frame.
    Tick { statuses: bool },
    /// The dongle's send status of the frame `seq` (`statuses` as for `Tick`).
    SendStatus {
        seq: u16,
        status: SendStatusCode,
        statuses: bool,
    },
    /// The acknowledgement fields of a frame from the blimp.
    Acks { ack: u16, bits: u32 },
    /// The answer to a batch, in a frame of this epoch and counter.
    Result {
        result: &'a ParamBatchResult,
        epoch: u32,
        counter: u32,
    },
    /// The answer to a `ParamRevert` (a `ParamCommitResult`).
    Reverted {
        result: ParamResult,
        stored_hash: u32,
        epoch: u32,
        counter: u32,
    },
    /// Values of a bank read.
    Values(&'a ParamValues),
    /// A heartbeat's banks, in a frame of this epoch and counter.
    Heartbeat {
        active_hash: u32,
        stored_hash: u32,
        epoch: u32,
        counter: u32,
    },
    /// The push's client left: undo what it changed.
    Cancel,
}

/// How a push ended.
#[derive(Debug, Clone, PartialEq)]
pub(in crate::swarm) enum TxnEnd {
    /// Every value is active, verified by the blimp's hash `hash`; `committed` is the outcome
    /// of the commit that rode on the last batch.
    Verified {
        hash: Option<u32>,
        committed: Option<ParamResult>,
    },
    /// The push failed at `stage` (undone, or the undo unverified, as `reason` says);
    /// `restore` is an undo to send again when the blimp is heard.
    Failed {
        stage: &'static str,
        reason: String,
        restore: Option<RestoreDue>,
    },
}

/// An output of a push.
// A frame carries a radio body (up to a parameter batch); outputs live only until the swarm
// state carries them out.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub(in crate::swarm) enum TxnOutput {
    /// Send `body` as a new frame and tell the push its seq ([`BatchTxn::sent_as`]).
    Send { frame: usize, body: Body },
    /// Retransmit `body` with its `seq`.
    Resend { body: Body, seq: u16 },
    /// The blimp reports these values active.
    Active(Vec<(u16, Value)>),
    /// Values the blimp applied, of the push's total.
    Progress { done: usize, total: usize },
    /// A cancel came after the commit went out: the push finishes, not cancelled.
    Finishes,
    /// The push is over (the last output of the push).
    Ended(TxnEnd),
}

impl BatchTxn {
    /// The push `s` describes, started at `now`: it sets the values at once when the station
    /// can predict the hash after the push (its view of the bank is complete and the blimp's
    /// hash confirms it, or the push sets every parameter), else reads the bank first.
    pub(in crate::swarm) fn new(s: TxnStart<'_>, now: Millis) -> Self {
        let start_hash = s.hashes.map(|h| h.0);
        let mut pushed: BTreeMap<u16, Value> = s.active.clone();
        let view_ok =
            table_params(s.active).is_some_and(|p| start_hash.is_some_and(|h| h == p.hash()));
        for &(id, v) in s.values {
            pushed.insert(id, v);
        }
        let covers = mochi_params::TABLE
            .iter()
            .all(|d| s.values.iter().any(|(id, _)| *id == d.id));
        let mut t = BatchTxn {
            txn: s.txn,
            stage: Stage::Set,
            values: s.values.to_vec(),
            frames: Vec::new(),
            deadline: now + s.timing.deadline_ms,
            epoch: s.epoch,
            start_hash,
            bank: None,
            read: vec![None; COUNT],
            expected: None,
            hashes: Vec::new(),
            last_rx: (0, 0),
            before: if view_ok {
                s.active.clone()
            } else {
                BTreeMap::new()
            },
            touched: Vec::new(),
            applied: Vec::new(),
            failure: None,
            partial_restore: false,
            start_is_stored: s.hashes.is_some_and(|(active, stored)| active == stored),
            rounds: 0,
            commit: s.commit,
            commit_sent: false,
            committed: None,
            timing: s.timing,
            over: false,
        };
        if view_ok || covers {
            t.expected = table_params(&pushed).map(|p| p.hash());
            t.frames = set_frames(t.txn, s.values, t.commit_with());
        } else {
            t.stage = Stage::Read(ReadFor::Start);
            t.frames = read_frames();
        }
        t
    }

    /// Takes one input at `now`; an `Ended` output is the last one, and the push takes no
    /// input after it.
    pub(in crate::swarm) fn handle(&mut self, input: TxnInput<'_>, now: Millis) -> Vec<TxnOutput> {
        let mut out = Vec::new();
        if self.over {
            return out;
        }
        match input {
            TxnInput::Pump => self.pump(now, &mut out),
            TxnInput::Tick { statuses } => self.tick(statuses, now, &mut out),
            TxnInput::SendStatus {
                seq,
                status,
                statuses,
            } => self.send_status(seq, status, statuses, now, &mut out),
            TxnInput::Acks { ack, bits } => self.acks(ack, bits),
            TxnInput::Result {
                result,
                epoch,
                counter,
            } => self.batch_result(result, (epoch, counter), now, &mut out),
            TxnInput::Reverted {
                result,
                stored_hash,
                epoch,
                counter,
            } => self.reverted(result, stored_hash, (epoch, counter), now, &mut out),
            TxnInput::Values(v) => self.values(v, now, &mut out),
            TxnInput::Heartbeat {
                active_hash,
                stored_hash,
                epoch,
                counter,
            } => self.heartbeat(active_hash, stored_hash, (epoch, counter), now, &mut out),
            TxnInput::Cancel => self.cancel(now, &mut out),
        }
        out
    }

    /// The frame `frame` of a `Send` went out as `seq`.
    pub(in crate::swarm) fn sent_as(&mut self, frame: usize, seq: u16) {
        if let Some(f) = self.frames.get_mut(frame) {
            f.seq = Some(seq);
        }
    }

    /// The hash a batch of values asks the blimp to commit: the expected one, when the push
    /// commits.
    fn commit_with(&self) -> Option<u32> {
        self.expected.filter(|_| self.commit)
    }

    fn end(&mut self, e: TxnEnd, out: &mut Vec<TxnOutput>) {
        self.over = true;
        out.push(TxnOutput::Ended(e));
    }

    /// Send what the window allows; move to the next stage when every frame is answered.
    fn pump(&mut self, now: Millis, out: &mut Vec<TxnOutput>) {
        if now >= self.deadline {
            self.deadline_passed(now, out);
            return;
        }
        if matches!(self.stage, Stage::Verify | Stage::VerifyRestore) {
            return;
        }
        if self.frames.iter().all(|f| f.done) {
            self.stage_done(now, out);
            return;
        }
        // Frames of a push wait behind each other (and other blimps' pushes) in the dongle's
        // queue: the first timer is twice the single-frame timeout; a lost frame is usually
        // found sooner, by a later frame's answer (`answered_after`).
        let timeout = self.timing.timeout_ms * 2;
        loop {
            let in_flight = self.frames.iter().filter(|f| !f.done && f.sent > 0).count();
            if in_flight >= TXN_WINDOW {
                return;
            }
            let Some(k) = self.frames.iter().position(|f| f.sent == 0) else {
                return;
            };
            let commits =
                matches!(&self.frames[k].body, Body::ParamSetBatch(b) if b.commit.is_some());
            if commits
                && self
                    .frames
                    .iter()
                    .enumerate()
                    .any(|(j, f)| j != k && !f.done)
            {
                // The batch that commits goes last, once every other one is answered: the
                // bank is then the expected one when it arrives, and until it is sent a
                // cancel still undoes the push.
                return;
            }
            if commits {
                self.commit_sent = true;
            }
            if self.stage == Stage::Set {
                for &(id, _) in &self.frames[k].entries {
                    if !self.touched.contains(&id) {
                        self.touched.push(id);
                    }
                }
            }
            let f = &mut self.frames[k];
            f.sent = 1;
            f.next_at = now + timeout;
            f.queued_at = now;
            f.aired = false;
            out.push(TxnOutput::Send {
                frame: k,
                body: f.body.clone(),
            });
        }
    }

    /// Retries: a frame acknowledged without its answer at once, the others on their timer.
    /// On a link whose dongle reports send statuses, a frame without one is still waiting
    /// for the air (behind the other frames of the link): its timer waits too, for at most
    /// as long as the driver keeps a frame without a status.
    fn tick(&mut self, statuses: bool, now: Millis, out: &mut Vec<TxnOutput>) {
        let (back, wait) = (self.timing.backoff, self.timing.timeout_ms);
        for f in self.frames.iter_mut().filter(|f| !f.done && !f.acked) {
            let queued = statuses && !f.aired && now < f.queued_at + crate::native::PACER_EXPIRE_MS;
            if queued && now >= f.next_at {
                f.next_at = now + wait;
            }
        }
        for f in self
            .frames
            .iter_mut()
            .filter(|f| !f.done && (f.acked || now >= f.next_at))
        {
            let Some(seq) = f.seq else {
                continue;
            };
            out.push(TxnOutput::Resend {
                body: f.body.clone(),
                seq,
            });
            f.sent += 1;
            f.acked = false;
            f.next_at = now + back.delay(sent(f.sent));
            f.queued_at = now;
            f.aired = false;
        }
        self.pump(now, out);
    }

    /// The dongle's send status of frame `seq`: once a frame of the push is on the air, its
    /// answer is due within one timeout; one the blimp did not acknowledge at the MAC layer
    /// is sent again at once (its first two times; then on its timer).
    fn send_status(
        &mut self,
        seq: u16,
        status: SendStatusCode,
        statuses: bool,
        now: Millis,
        out: &mut Vec<TxnOutput>,
    ) {
        use SendStatusCode as S;
        let wait = self.timing.timeout_ms;
        let Some(f) = self
            .frames
            .iter_mut()
            .find(|f| !f.done && f.seq == Some(seq))
        else {
            return;
        };
        f.aired = true;
        match status {
            S::Acked => f.next_at = now + wait,
            S::NoAck | S::RadioError if f.sent <= 2 => {
                f.acked = true;
                self.tick(statuses, now, out);
            }
            _ => {}
        }
    }

    /// Acknowledgements in any frame of the blimp: a frame of the push it acknowledges but
    /// has not answered lost its answer on the way (answers travel in order).
    fn acks(&mut self, ack: u16, bits: u32) {
        for f in self.frames.iter_mut().filter(|f| !f.done) {
            if f.seq.is_some_and(|s| PeerLink::is_acked_by(s, ack, bits)) {
                f.acked = true;
            }
        }
    }

    fn batch_result(
        &mut self,
        r: &ParamBatchResult,
        rx: (u32, u32),
        now: Millis,
        out: &mut Vec<TxnOutput>,
    ) {
        if self.epoch.is_some_and(|e| e != rx.0) {
            self.rebooted(rx.0, None, now, out);
            return;
        }
        if r.txn != self.txn || !matches!(self.stage, Stage::Set | Stage::Restore) {
            return;
        }
        let Some(k) = self.frames.iter().position(|f| f.key == r.first && !f.done) else {
            return;
        };
        let restoring = self.stage == Stage::Restore;
        let entries = self.frames[k].entries.clone();
        if r.result != ParamResult::Ok {
            let id = r.failed.unwrap_or(0);
            let name = mochi_params::def(id).map(|d| d.name).unwrap_or("?");
            let reason = format!("{name}: {}", param_result_text(r.result));
            self.frames[k].done = true;
            if restoring {
                self.partial_restore = true;
            } else {
                // A refused batch changed nothing.
                let applied = &self.applied;
                self.touched
                    .retain(|id| !entries.iter().any(|e| e.0 == *id) || applied.contains(id));
                self.fail("set", reason, now, out);
                return;
            }
        } else {
            self.frames[k].done = true;
            self.frames[k].acked = false;
            answered_after(&mut self.frames, k);
            self.hashes.push(r.active_hash);
            self.last_rx = self.last_rx.max(rx);
            // The blimp compared its whole bank with the expected hash and committed it.
            let committed = (!restoring && self.expected == Some(r.active_hash))
                .then_some(r.commit)
                .flatten();
            if committed.is_some() {
                self.committed = committed;
            }
            if !restoring {
                for ((id, _), prev) in entries.iter().zip(r.previous.iter()) {
                    self.before.entry(*id).or_insert(*prev);
                    if !self.applied.contains(id) {
                        self.applied.push(*id);
                    }
                }
            }
            out.push(TxnOutput::Active(entries));
            if !restoring {
                out.push(TxnOutput::Progress {
                    done: self.applied.len(),
                    total: self.values.len(),
                });
            }
            if committed.is_some() {
                // Every value of the push is active (the hash says so), whatever answers of
                // earlier batches are still on their way.
                self.verified(out);
                return;
            }
        }
        self.pump(now, out);
    }

    /// The answer to a restore's `ParamRevert`: the active bank is the stored bank.
    fn reverted(
        &mut self,
        result: ParamResult,
        stored_hash: u32,
        rx: (u32, u32),
        now: Millis,
        out: &mut Vec<TxnOutput>,
    ) {
        let Some(f) = self
            .frames
            .iter_mut()
            .find(|f| !f.done && matches!(f.body, Body::ParamRevert))
        else {
            return;
        };
        f.done = true;
        if result == ParamResult::Ok {
            self.hashes.push(stored_hash);
            self.last_rx = self.last_rx.max(rx);
        } else {
            self.partial_restore = true;
        }
        self.pump(now, out);
    }

    fn values(&mut self, v: &ParamValues, now: Millis, out: &mut Vec<TxnOutput>) {
        if !matches!(self.stage, Stage::Read(_)) || v.bank != Bank::Active {
            return;
        }
        let Some(k) = self.frames.iter().position(|f| f.key == v.first && !f.done) else {
            return;
        };
        self.frames[k].done = true;
        answered_after(&mut self.frames, k);
        for (n, val) in v.values.iter().enumerate() {
            if let Some(slot) = self.read.get_mut(usize::from(v.first) + n) {
                *slot = Some(*val);
            }
        }
        self.hashes.push(v.hash);
        self.pump(now, out);
    }

    /// Every frame of the current stage is answered.
    fn stage_done(&mut self, now: Millis, out: &mut Vec<TxnOutput>) {
        match self.stage {
            Stage::Read(why) => {
                let mut bank = Params::defaults();
                let mut map = BTreeMap::new();
                for (d, v) in mochi_params::TABLE.iter().zip(self.read.iter()) {
                    if let Some(v) = v {
                        let _ = bank.set(d.id, *v);
                        map.insert(d.id, *v);
                    }
                }
                if why == ReadFor::Start {
                    self.before = map;
                    self.start_hash = Some(bank.hash());
                }
                let mut want = bank.clone();
                for &(id, v) in &self.values {
                    let _ = want.set(id, v);
                }
                let wrong: Vec<(u16, Value)> = self
                    .values
                    .iter()
                    .filter(|(id, _)| bank.get(*id) != want.get(*id))
                    .copied()
                    .collect();
                self.expected = Some(want.hash());
                self.bank = Some(bank);
                self.hashes.clear();
                if why == ReadFor::Repair && wrong.is_empty() {
                    // Every value of the push is active; the rest of the bank is the
                    // blimp's own business.
                    self.verified(out);
                    return;
                }
                let send = if why == ReadFor::Start {
                    self.values.clone()
                } else {
                    wrong
                };
                self.txn = self.txn.wrapping_add(1);
                self.frames = set_frames(self.txn, &send, self.commit_with());
                self.stage = Stage::Set;
                self.pump(now, out);
            }
            Stage::Set => {
                if self.expected.is_some_and(|e| self.hashes.contains(&e)) {
                    self.verified(out);
                } else {
                    self.stage = Stage::Verify;
                }
            }
            Stage::Restore => {
                if !self.partial_restore
                    && self.start_hash.is_some_and(|s| self.hashes.contains(&s))
                {
                    self.restored(true, now, out);
                } else {
                    self.stage = Stage::VerifyRestore;
                }
            }
            Stage::Verify | Stage::VerifyRestore => {}
        }
    }

    /// A heartbeat during the push: a reboot starts it again; in a verify stage, a heartbeat
    /// newer than the latest answer decides.
    fn heartbeat(
        &mut self,
        active_hash: u32,
        stored_hash: u32,
        rx: (u32, u32),
        now: Millis,
        out: &mut Vec<TxnOutput>,
    ) {
        if self.epoch.is_some_and(|e| e != rx.0) {
            self.rebooted(rx.0, Some((active_hash, stored_hash)), now, out);
            return;
        }
        if self.epoch.is_none() {
            self.epoch = Some(rx.0);
        }
        // A commit that rode on a batch whose answer was lost: the heartbeat's banks are both
        // the expected one.
        if self.commit_sent
            && matches!(
                self.stage,
                Stage::Set | Stage::Verify | Stage::Read(ReadFor::Repair)
            )
            && self.expected == Some(active_hash)
            && stored_hash == active_hash
        {
            self.committed = Some(ParamResult::Ok);
            self.verified(out);
            return;
        }
        if rx <= self.last_rx {
            return;
        }
        match self.stage {
            Stage::Verify => {
                if self.expected == Some(active_hash) {
                    self.verified(out);
                } else if self.rounds < REPAIR_ROUNDS {
                    self.rounds += 1;
                    self.stage = Stage::Read(ReadFor::Repair);
                    self.read = vec![None; COUNT];
                    self.frames = read_frames();
                    self.hashes.clear();
                    self.pump(now, out);
                } else {
                    let reason = format!(
                        "active hash {:08x} differs from the expected {:08x}",
                        active_hash,
                        self.expected.unwrap_or(0)
                    );
                    self.fail("verify", reason, now, out);
                }
            }
            Stage::VerifyRestore => {
                let ok = !self.partial_restore && self.start_hash == Some(active_hash);
                self.restored(ok, now, out);
            }
            _ => {}
        }
    }

    /// The blimp rebooted (a frame of another epoch; `hashes`: its heartbeat's active and
    /// stored hash): its active bank is its stored bank and it forgot the push. An undo is
    /// over; a push starts again from reading the bank.
    fn rebooted(
        &mut self,
        epoch: u32,
        hashes: Option<(u32, u32)>,
        now: Millis,
        out: &mut Vec<TxnOutput>,
    ) {
        self.epoch = Some(epoch);
        if matches!(self.stage, Stage::Restore | Stage::VerifyRestore) {
            // Its active bank is the stored bank: verified when that was the bank before.
            let ok = self.start_is_stored
                && hashes.is_none_or(|(active, stored)| active == stored)
                && self.start_hash.is_some();
            self.restored(ok, now, out);
            return;
        }
        self.before.clear();
        self.applied.clear();
        self.touched.clear();
        self.hashes.clear();
        self.commit_sent = false;
        self.committed = None;
        self.txn = self.txn.wrapping_add(1);
        self.stage = Stage::Read(ReadFor::Start);
        self.read = vec![None; COUNT];
        self.frames = read_frames();
        self.last_rx = (epoch, 0);
        self.pump(now, out);
    }

    /// Every value of the push is active and verified by hash.
    fn verified(&mut self, out: &mut Vec<TxnOutput>) {
        let e = TxnEnd::Verified {
            hash: self.expected,
            committed: self.committed,
        };
        self.end(e, out);
    }

    /// The push fails at `stage`: undo what it may have applied.
    fn fail(&mut self, stage: &'static str, reason: String, now: Millis, out: &mut Vec<TxnOutput>) {
        if self.failure.is_none() {
            self.failure = Some((stage, reason));
        }
        self.start_restore(now, out);
    }

    fn cancel(&mut self, now: Millis, out: &mut Vec<TxnOutput>) {
        if matches!(self.stage, Stage::Restore | Stage::VerifyRestore) {
            return;
        }
        if self.commit_sent {
            // The commit is out with the last batch: the values may be stored; the push
            // finishes, as one whose commit is sent does.
            out.push(TxnOutput::Finishes);
            return;
        }
        if self.touched.is_empty() {
            let e = TxnEnd::Failed {
                stage: "cancelled",
                reason: "nothing was changed".into(),
                restore: None,
            };
            self.end(e, out);
            return;
        }
        self.failure = Some(("cancelled", "client disconnected".into()));
        self.start_restore(now, out);
    }

    fn start_restore(&mut self, now: Millis, out: &mut Vec<TxnOutput>) {
        // Every value the push may have changed, back to what it was, newest first; where a
        // value before is not known and the push started from the stored bank, a revert.
        let mut entries = Vec::new();
        let mut unknown = false;
        for id in self.touched.iter().rev() {
            match self.before.get(id) {
                Some(v) => entries.push((*id, *v)),
                None => unknown = true,
            }
        }
        self.txn = self.txn.wrapping_add(1);
        if unknown && self.start_is_stored {
            self.frames = vec![TxnFrame::revert()];
        } else {
            self.partial_restore = unknown;
            self.frames = set_frames(self.txn, &entries, None);
        }
        self.hashes.clear();
        self.stage = Stage::Restore;
        self.deadline = now + self.timing.deadline_ms;
        if self.touched.is_empty() {
            self.restored(true, now, out);
            return;
        }
        self.pump(now, out);
    }

    /// The undo is over: `verified` when the blimp's active hash is the one before the push.
    fn restored(&mut self, verified: bool, now: Millis, out: &mut Vec<TxnOutput>) {
        let (stage, why) = self
            .failure
            .clone()
            .unwrap_or(("set", "failed".to_string()));
        let cancelled = stage == "cancelled";
        let mut restore = None;
        let tail = if verified {
            "the values it changed were restored (active hash verified)".to_string()
        } else {
            let entries: Vec<(u16, Value)> = self
                .touched
                .iter()
                .rev()
                .filter_map(|id| self.before.get(id).map(|v| (*id, *v)))
                .collect();
            let revert = self.start_is_stored;
            let complete = revert || entries.len() == self.touched.len();
            if complete && self.start_hash.is_some() {
                restore = Some(RestoreDue {
                    entries,
                    revert,
                    hash: self.start_hash,
                    next_at: now,
                });
                "active bank unverified (restored when the blimp is heard again)".to_string()
            } else {
                "active bank unverified (the values before the push are not known)".to_string()
            }
        };
        // `end_job` words a cancelled job's reason ("client disconnected; …").
        let reason = if cancelled {
            tail
        } else {
            format!("{why}; {tail}")
        };
        let e = TxnEnd::Failed {
            stage,
            reason,
            restore,
        };
        self.end(e, out);
    }

    fn deadline_passed(&mut self, now: Millis, out: &mut Vec<TxnOutput>) {
        match self.stage {
            Stage::Restore | Stage::VerifyRestore => self.restored(false, now, out),
            st => {
                let ms = self.timing.deadline_ms;
                let reason = format!("not verified within {ms} ms (no answer)");
                self.fail(st.name(), reason, now, out);
            }
        }
    }
}

fn table_params(values: &BTreeMap<u16, Value>) -> Option<Params> {
    let mut p = Params::defaults();
    for d in mochi_params::TABLE.iter() {
        let v = values.get(&d.id)?;
        p.set(d.id, *v).ok()?;
    }
    Some(p)
}

impl SwarmState {
    /// Blimp `i` speaks the batched exchange, on a link that reads values back.
    pub(in crate::swarm) fn speaks_batches(&self, i: usize) -> bool {
        self.caps_of(i).read_back
            && self.blimps[i]
                .proto_minor
                .is_some_and(|m| m >= PARAM_BATCH_SINCE)
    }

    /// A push of `values` to blimp `i`, from what the station knows of it.
    pub(in crate::swarm) fn new_txn(
        &mut self,
        i: usize,
        values: &[(u16, Value)],
        commit: bool,
        now: Millis,
    ) -> BatchTxn {
        let txn = self.next_txn();
        let b = &self.blimps[i];
        let start = TxnStart {
            txn,
            values,
            commit,
            active: &b.active,
            hashes: b.hb.map(|h| (h.active_hash, h.stored_hash)),
            epoch: Some(b.hb_mark.0).filter(|_| b.hb.is_some()),
            timing: TxnTiming::of(&self.timing),
        };
        BatchTxn::new(start, now)
    }

    /// A transaction number; the rounds of one push (read, set, repair, undo) count on
    /// from it by one, so pushes step by 16.
    fn next_txn(&mut self) -> u16 {
        self.txn_seq = self.txn_seq.wrapping_add(16);
        self.txn_seq
    }

    /// Whether blimp `i`'s link reports the send status of each frame.
    fn send_statuses(&self, i: usize) -> bool {
        self.link_of(i)
            .and_then(|k| self.links.get(k))
            .is_some_and(|l| l.send_statuses)
    }

    /// Feeds `input` to blimp `i`'s push, if it has one, and carries out what it decides:
    /// frames, the station's view of the active bank, progress and the job's end.
    pub(in crate::swarm) fn txn_input(
        &mut self,
        i: usize,
        input: TxnInput<'_>,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let Some(t) = self.blimps[i].job.as_mut().and_then(|j| j.batch.as_mut()) else {
            return;
        };
        for o in t.handle(input, now) {
            match o {
                TxnOutput::Send { frame, body } => {
                    let seq = self.send_new(i, body, now, out);
                    if let Some(job) = self.blimps[i].job.as_mut() {
                        job.attempts += 1;
                        if let Some(t) = job.batch.as_mut() {
                            t.sent_as(frame, seq);
                        }
                    }
                }
                TxnOutput::Resend { body, seq } => {
                    self.send_seq(i, body, seq, now, out);
                    if let Some(job) = self.blimps[i].job.as_mut() {
                        job.attempts += 1;
                    }
                }
                TxnOutput::Active(entries) => {
                    let b = &mut self.blimps[i];
                    for (id, v) in entries {
                        b.active.insert(id, v);
                    }
                }
                TxnOutput::Progress { done, total } => {
                    if let Some(op) = self.blimps[i].job.as_ref().map(|j| j.op) {
                        self.progress_values(i, op, "set", Some((done, total)), out);
                    }
                }
                TxnOutput::Finishes => {
                    if let Some(job) = self.blimps[i].job.as_mut() {
                        job.cancelled = false;
                    }
                }
                TxnOutput::Ended(TxnEnd::Verified { hash, committed }) => {
                    self.txn_verified(i, hash, committed, now, out);
                    return;
                }
                TxnOutput::Ended(TxnEnd::Failed {
                    stage,
                    reason,
                    restore,
                }) => {
                    if let Some(job) = self.blimps[i].job.as_mut() {
                        job.batch = None;
                    }
                    if restore.is_some() {
                        self.blimps[i].restore_due = restore;
                    }
                    self.end_job(i, api::Outcome::Failed, stage, Some(reason), now, out);
                    return;
                }
            }
        }
    }

    pub(in crate::swarm) fn txn_tick(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        let statuses = self.send_statuses(i);
        self.txn_input(i, TxnInput::Tick { statuses }, now, out);
    }

    pub(in crate::swarm) fn batch_status(
        &mut self,
        i: usize,
        seq: u16,
        status: SendStatusCode,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let statuses = self.send_statuses(i);
        let input = TxnInput::SendStatus {
            seq,
            status,
            statuses,
        };
        self.txn_input(i, input, now, out);
    }

    pub(in crate::swarm) fn on_param_values(
        &mut self,
        i: usize,
        v: ParamValues,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        if v.bank == Bank::Active {
            let b = &mut self.blimps[i];
            for (k, val) in v.values.iter().enumerate() {
                if let Some(d) = mochi_params::TABLE.get(usize::from(v.first) + k) {
                    b.active.insert(d.id, *val);
                }
            }
        }
        self.txn_input(i, TxnInput::Values(&v), now, out);
    }

    /// Blimp `i`'s push verified every value (`hash`, the blimp's active hash): the commit
    /// that rode on its last batch (`committed`) ends the job, else the job's steps go on.
    fn txn_verified(
        &mut self,
        i: usize,
        hash: Option<u32>,
        committed: Option<ParamResult>,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let Some(job) = self.blimps[i].job.as_mut() else {
            return;
        };
        job.batch = None;
        job.verified_hash = hash;
        job.inflight = None;
        let op = job.op;
        if let Some(result) = committed {
            // The commit rode on the last batch: its outcome ends the job.
            job.steps.retain(|s| !matches!(s, Step::Commit));
            match result {
                ParamResult::Ok => self.advance_job(i, now, out),
                ParamResult::NotSafe => {
                    let why = self.not_safe_reason(i);
                    self.end_job(i, api::Outcome::NotCommitted, "commit", Some(why), now, out);
                }
                r => {
                    let why = param_result_text(r).to_string();
                    self.end_job(i, api::Outcome::Failed, "commit", Some(why), now, out);
                }
            }
            return;
        }
        if job.cancelled {
            // A cancel that came when every value was already verified: undo is no longer
            // possible without a new push; report it as it is.
            self.end_job(i, api::Outcome::Applied, "done", None, now, out);
            return;
        }
        // The station's expected hash is the committed one (set by the commit's
        // confirmation), as for a push of one value at a time.
        if let Some(st) = self.blimps[i]
            .job
            .as_ref()
            .and_then(|j| j.steps.front())
            .map(Step::stage)
        {
            self.progress(i, op, st, out);
        }
        self.advance_job(i, now, out);
    }

    /// An undo that could not be verified: sent again (one batch at a time, at most once a
    /// second) when the blimp is heard, until its hash is the one before the push.
    pub(in crate::swarm) fn restore_due_heartbeat(
        &mut self,
        i: usize,
        hb: &Heartbeat,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        if self.blimps[i].job.is_some() {
            return;
        }
        let Some(r) = self.blimps[i].restore_due.as_ref() else {
            return;
        };
        if r.hash == Some(hb.active_hash) {
            self.blimps[i].restore_due = None;
            self.blimp_event(
                i,
                now,
                "info",
                "param_restored",
                |l| {
                    format!("{l}: the values of a failed push were restored (active hash verified)")
                },
                out,
            );
            return;
        }
        if now < r.next_at || !self.speaks_batches(i) {
            return;
        }
        let (entries, revert) = (r.entries.clone(), r.revert);
        if revert {
            self.send_new(i, Body::ParamRevert, now, out);
        } else {
            let txn = self.next_txn();
            for f in set_frames(txn, &entries, None) {
                self.send_new(i, f.body, now, out);
            }
        }
        if let Some(r) = self.blimps[i].restore_due.as_mut() {
            r.next_at = now + 1000;
        }
    }
}

/// Frame `k` was answered: the frames sent before it that are still unanswered were lost, or
/// their answers were (the dongle and the blimp keep the order): resend them now.
fn answered_after(frames: &mut [TxnFrame], k: usize) {
    let Some(sent_k) = frames.get(k).and_then(|f| f.seq) else {
        return;
    };
    for f in frames.iter_mut().take(k) {
        if !f.done
            && f.seq
                .is_some_and(|s| mochi_proto::peer::seq_newer(sent_k, s))
        {
            f.acked = true;
        }
    }
}

/// The batches of `values`; the last one asks for the commit of the bank whose hash is
/// `commit`.
fn set_frames(txn: u16, values: &[(u16, Value)], commit: Option<u32>) -> Vec<TxnFrame> {
    let last = values.len().div_ceil(MAX_PARAM_BATCH).saturating_sub(1);
    values
        .chunks(MAX_PARAM_BATCH)
        .enumerate()
        .map(|(k, c)| {
            let first = u16::try_from(k * MAX_PARAM_BATCH).unwrap_or(u16::MAX);
            TxnFrame::batch(txn, first, c.to_vec(), commit.filter(|_| k == last))
        })
        .collect()
}

fn read_frames() -> Vec<TxnFrame> {
    (0..COUNT)
        .step_by(MAX_PARAM_VALUES)
        .map(|p| TxnFrame::read(u16::try_from(p).unwrap_or(u16::MAX)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::swarm::tests::{bank_with, push_values, whole_table};
    use mochi_params::TABLE;

    const TIMING: TxnTiming = TxnTiming {
        timeout_ms: 100,
        backoff: Backoff {
            base_ms: 100,
            max_ms: 800,
            max_attempts: u8::MAX,
        },
        deadline_ms: 5000,
    };
    const EPOCH: u32 = 7;

    /// A blimp's banks, answering the frames of a push as its firmware does.
    struct Blimp {
        active: Params,
        stored: Params,
        counter: u32,
        /// A batch carrying this id is refused (out of range).
        refuse: Option<u16>,
    }

    enum Answer {
        Batch(ParamBatchResult),
        Values(ParamValues),
    }

    impl Blimp {
        fn answer(&mut self, body: &Body) -> Answer {
            self.counter += 1;
            match body {
                Body::ParamSetBatch(b) => {
                    let count = u8::try_from(b.entries.len()).unwrap();
                    if let Some(id) = self
                        .refuse
                        .filter(|id| b.entries.iter().any(|e| e.id == *id))
                    {
                        return Answer::Batch(ParamBatchResult {
                            txn: b.txn,
                            first: b.first,
                            count,
                            result: ParamResult::OutOfRange,
                            failed: Some(id),
                            active_hash: self.active.hash(),
                            previous: Default::default(),
                            commit: None,
                        });
                    }
                    let previous = b
                        .entries
                        .iter()
                        .map(|e| self.active.get(e.id).unwrap())
                        .collect();
                    for e in &b.entries {
                        self.active.set(e.id, e.value).unwrap();
                    }
                    let hash = self.active.hash();
                    let commit = b.commit.filter(|h| *h == hash).map(|_| {
                        self.stored = self.active.clone();
                        ParamResult::Ok
                    });
                    Answer::Batch(ParamBatchResult {
                        txn: b.txn,
                        first: b.first,
                        count,
                        result: ParamResult::Ok,
                        failed: None,
                        active_hash: hash,
                        previous,
                        commit,
                    })
                }
                Body::ParamRead(r) => {
                    let first = usize::from(r.first);
                    let values = TABLE
                        .iter()
                        .skip(first)
                        .take(usize::from(r.count))
                        .map(|d| self.active.get(d.id).unwrap())
                        .collect();
                    Answer::Values(ParamValues {
                        bank: Bank::Active,
                        first: r.first,
                        table_len: u16::try_from(COUNT).unwrap(),
                        hash: self.active.hash(),
                        values,
                    })
                }
                other => panic!("not a frame of a push: {other:?}"),
            }
        }
    }

    /// One push on virtual time, against one blimp: the frames it sends, in order.
    struct Rig {
        t: BatchTxn,
        blimp: Blimp,
        next_seq: u16,
        /// (seq, body) of every transmission, new and repeated.
        sent: Vec<(u16, Body)>,
        ended: Option<TxnEnd>,
    }

    impl Rig {
        /// A push of `values` to a blimp whose banks are the defaults, as the station knows.
        fn new(values: &[(u16, Value)], commit: bool) -> Self {
            let defaults = Params::defaults();
            let active: BTreeMap<u16, Value> = TABLE.iter().map(|d| (d.id, d.default)).collect();
            let start = TxnStart {
                txn: 16,
                values,
                commit,
                active: &active,
                hashes: Some((defaults.hash(), defaults.hash())),
                epoch: Some(EPOCH),
                timing: TIMING,
            };
            Self {
                t: BatchTxn::new(start, 0),
                blimp: Blimp {
                    active: defaults.clone(),
                    stored: defaults,
                    counter: 0,
                    refuse: None,
                },
                next_seq: 0,
                sent: Vec::new(),
                ended: None,
            }
        }

        /// Feeds `input`; gives each new frame its seq, as the swarm state does.
        fn feed(&mut self, input: TxnInput<'_>, now: Millis) -> Vec<TxnOutput> {
            let outs = self.t.handle(input, now);
            for o in &outs {
                match o {
                    TxnOutput::Send { frame, body } => {
                        self.next_seq += 1;
                        self.t.sent_as(*frame, self.next_seq);
                        self.sent.push((self.next_seq, body.clone()));
                    }
                    TxnOutput::Resend { body, seq } => self.sent.push((*seq, body.clone())),
                    TxnOutput::Ended(e) => self.ended = Some(e.clone()),
                    _ => {}
                }
            }
            outs
        }

        /// The blimp answers the latest transmission of `seq`.
        fn answer(&mut self, seq: u16, now: Millis) -> Vec<TxnOutput> {
            let body = self
                .sent
                .iter()
                .rev()
                .find(|(s, _)| *s == seq)
                .map(|(_, b)| b.clone())
                .unwrap();
            let (epoch, counter) = (EPOCH, self.blimp.counter + 1);
            match self.blimp.answer(&body) {
                Answer::Batch(r) => self.feed(
                    TxnInput::Result {
                        result: &r,
                        epoch,
                        counter,
                    },
                    now,
                ),
                Answer::Values(v) => self.feed(TxnInput::Values(&v), now),
            }
        }

        /// The blimp answers every frame sent and not yet answered, oldest first, until the
        /// push sends no more.
        fn answer_all(&mut self, now: Millis) {
            let mut k = 0;
            while k < self.sent.len() && self.ended.is_none() {
                let seq = self.sent[k].0;
                if self.sent[..k].iter().all(|(s, _)| *s != seq) {
                    self.answer(seq, now);
                }
                k += 1;
            }
        }

        fn heartbeat(&mut self, now: Millis) -> Vec<TxnOutput> {
            self.blimp.counter += 1;
            let input = TxnInput::Heartbeat {
                active_hash: self.blimp.active.hash(),
                stored_hash: self.blimp.stored.hash(),
                epoch: EPOCH,
                counter: self.blimp.counter,
            };
            self.feed(input, now)
        }

        fn batches(&self) -> Vec<&ParamSetBatch> {
            self.sent
                .iter()
                .filter_map(|(_, b)| match b {
                    Body::ParamSetBatch(b) => Some(b),
                    _ => None,
                })
                .collect()
        }

        fn reads(&self) -> usize {
            self.sent
                .iter()
                .filter(|(_, b)| matches!(b, Body::ParamRead(_)))
                .count()
        }
    }

    fn resent(outs: &[TxnOutput]) -> Vec<u16> {
        outs.iter()
            .filter_map(|o| match o {
                TxnOutput::Resend { seq, .. } => Some(*seq),
                _ => None,
            })
            .collect()
    }

    fn failed_reason(e: &Option<TxnEnd>) -> (&'static str, String) {
        match e {
            Some(TxnEnd::Failed { stage, reason, .. }) => (stage, reason.clone()),
            other => panic!("not failed: {other:?}"),
        }
    }

    #[test]
    fn a_whole_table_push_sends_every_batch_at_once_and_the_commit_rides_on_the_last() {
        let values = whole_table();
        let batches = COUNT.div_ceil(MAX_PARAM_BATCH);
        let mut r = Rig::new(&values, true);
        r.feed(TxnInput::Pump, 0);
        // Every batch but the one that commits is out at once.
        assert_eq!(r.batches().len(), batches - 1);
        assert!(r.batches().iter().all(|b| b.commit.is_none()));
        r.answer_all(10);
        let expected = bank_with(&values).hash();
        let all = r.batches();
        assert_eq!(all.len(), batches);
        assert_eq!(all[batches - 1].commit, Some(expected));
        assert_eq!(
            r.ended,
            Some(TxnEnd::Verified {
                hash: Some(expected),
                committed: Some(ParamResult::Ok)
            })
        );
        // Verified by the hash: no read-back; the blimp stored the pushed bank.
        assert_eq!(r.reads(), 0);
        assert_eq!(r.blimp.stored.hash(), expected);
    }

    #[test]
    fn a_frame_acknowledged_without_its_answer_goes_again_at_once_and_one_still_queued_waits() {
        let values = whole_table();
        let mut r = Rig::new(&values, false);
        r.feed(TxnInput::Pump, 0);
        // The blimp acknowledged seq 1 in a frame; its answer did not arrive.
        r.feed(TxnInput::Acks { ack: 1, bits: 1 }, 10);
        assert_eq!(resent(&r.feed(TxnInput::Tick { statuses: true }, 20)), [1]);
        // Past their timers, the frames without a send status are still in the dongle's
        // queue: not sent twice.
        assert!(resent(&r.feed(TxnInput::Tick { statuses: true }, 500)).is_empty());
        // One the blimp missed at the MAC layer goes again at once.
        let missed = TxnInput::SendStatus {
            seq: 3,
            status: SendStatusCode::NoAck,
            statuses: true,
        };
        assert_eq!(resent(&r.feed(missed, 510)), [3]);
        // On a link without send statuses, the timers alone decide.
        let mut r = Rig::new(&values, false);
        r.feed(TxnInput::Pump, 0);
        let sent: Vec<u16> = r.sent.iter().map(|(s, _)| *s).collect();
        assert_eq!(
            resent(&r.feed(TxnInput::Tick { statuses: false }, 500)),
            sent
        );
    }

    #[test]
    fn a_refused_value_undoes_the_batches_before_with_the_values_they_replaced() {
        let values = whole_table();
        let mut r = Rig::new(&values, false);
        let refused = TABLE[MAX_PARAM_BATCH + 1];
        r.blimp.refuse = Some(refused.id);
        r.feed(TxnInput::Pump, 0);
        let pushed = r.batches().len();
        r.answer(1, 10);
        r.answer(2, 20);
        // The undo: the first batch's values back to the defaults, newest first (the
        // batches sent after the refused one too, which the blimp may have applied).
        let undo: Vec<(u16, Value)> = r.batches()[pushed..]
            .iter()
            .flat_map(|b| b.entries.iter().map(|e| (e.id, e.value)))
            .collect();
        assert!(r.batches()[pushed..].iter().all(|b| b.commit.is_none()));
        let first: Vec<(u16, Value)> = TABLE[..MAX_PARAM_BATCH]
            .iter()
            .rev()
            .map(|d| (d.id, d.default))
            .collect();
        assert!(undo.ends_with(&first), "{undo:?}");
        assert!(!undo.iter().any(|(id, _)| *id == refused.id));
        r.answer_all(30);
        let (stage, reason) = failed_reason(&r.ended);
        assert_eq!(stage, "set");
        assert_eq!(
            reason,
            format!(
                "{}: value out of range; the values it changed were restored (active hash verified)",
                refused.name
            )
        );
        assert_eq!(r.blimp.active.hash(), Params::defaults().hash());
    }

    #[test]
    fn the_deadline_undoes_the_push_and_an_undo_without_answer_is_kept_for_when_the_blimp_is_heard()
    {
        let values = push_values();
        let mut r = Rig::new(&values, false);
        r.feed(TxnInput::Pump, 0);
        r.feed(TxnInput::Tick { statuses: false }, 4999);
        assert!(r.ended.is_none());
        r.feed(TxnInput::Tick { statuses: false }, 5000);
        let undo = r.batches().last().map(|b| b.entries.clone()).unwrap();
        let before: Vec<ParamPair> = values
            .iter()
            .rev()
            .map(|(id, _)| ParamPair {
                id: *id,
                value: mochi_params::def(*id).unwrap().default,
            })
            .collect();
        assert_eq!(undo.as_slice(), before.as_slice());
        assert!(r.ended.is_none());
        // The undo has its own deadline.
        r.feed(TxnInput::Tick { statuses: false }, 10_000);
        let Some(TxnEnd::Failed {
            stage,
            reason,
            restore,
        }) = &r.ended
        else {
            panic!("{:?}", r.ended);
        };
        assert_eq!(*stage, "set");
        assert_eq!(
            reason,
            "not verified within 5000 ms (no answer); active bank unverified (restored when \
             the blimp is heard again)"
        );
        let due = restore.as_ref().unwrap();
        assert_eq!(due.hash, Some(Params::defaults().hash()));
        assert!(due.revert);
    }

    #[test]
    fn after_the_last_batch_the_hash_verifies_the_push_or_has_the_bank_read_back() {
        // The bank the station predicted: verified by the batch's hash alone.
        let values = push_values();
        let mut r = Rig::new(&values, false);
        r.feed(TxnInput::Pump, 0);
        r.answer_all(10);
        let expected = bank_with(&values).hash();
        assert_eq!(
            r.ended,
            Some(TxnEnd::Verified {
                hash: Some(expected),
                committed: None
            })
        );
        assert_eq!(r.reads(), 0);
        // A bank the station did not predict (another value changed on the blimp): the next
        // heartbeat disagrees, the bank is read back, and the values pushed are found active.
        let mut r = Rig::new(&values, false);
        let other = TABLE
            .iter()
            .find(|d| values.iter().all(|(id, _)| *id != d.id) && d.min != d.max)
            .unwrap();
        r.blimp.active.set(other.id, other.min).unwrap();
        r.feed(TxnInput::Pump, 0);
        r.answer_all(10);
        assert!(r.ended.is_none());
        r.heartbeat(100);
        assert_eq!(r.reads(), COUNT.div_ceil(MAX_PARAM_VALUES));
        r.answer_all(110);
        assert_eq!(
            r.ended,
            Some(TxnEnd::Verified {
                hash: Some(r.blimp.active.hash()),
                committed: None
            })
        );
        assert_eq!(r.batches().len(), 1);
    }

    #[test]
    fn a_cancel_undoes_what_was_sent_but_not_a_push_whose_commit_is_out() {
        let values = push_values();
        // Nothing sent: nothing to undo.
        let mut r = Rig::new(&values, false);
        r.feed(TxnInput::Cancel, 0);
        assert_eq!(
            failed_reason(&r.ended),
            ("cancelled", "nothing was changed".to_string())
        );
        assert!(r.sent.is_empty());
        // Sent, not answered: undone and verified.
        let mut r = Rig::new(&values, false);
        r.feed(TxnInput::Pump, 0);
        r.feed(TxnInput::Cancel, 10);
        assert_eq!(r.batches().len(), 2);
        r.answer_all(20);
        assert_eq!(
            failed_reason(&r.ended),
            (
                "cancelled",
                "the values it changed were restored (active hash verified)".to_string()
            )
        );
        // The commit rides on the only batch: once it is out the push finishes.
        let mut r = Rig::new(&values, true);
        r.feed(TxnInput::Pump, 0);
        assert_eq!(r.feed(TxnInput::Cancel, 10), [TxnOutput::Finishes]);
        r.answer_all(20);
        assert!(matches!(
            r.ended,
            Some(TxnEnd::Verified {
                committed: Some(ParamResult::Ok),
                ..
            })
        ));
    }

    #[test]
    fn a_reboot_during_the_push_reads_the_bank_and_pushes_again() {
        let values = push_values();
        let mut r = Rig::new(&values, false);
        r.feed(TxnInput::Pump, 0);
        let input = TxnInput::Heartbeat {
            active_hash: r.blimp.active.hash(),
            stored_hash: r.blimp.stored.hash(),
            epoch: EPOCH + 1,
            counter: 1,
        };
        r.feed(input, 10);
        assert_eq!(r.reads(), COUNT.div_ceil(MAX_PARAM_VALUES));
    }
}
