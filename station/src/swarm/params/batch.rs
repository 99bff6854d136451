//! The batched push to one blimp of protocol 1.2 (docs/protocol.md §6.5): the values travel
//! in `ParamSetBatch` frames, several in flight under the seq/ack window, each retried on
//! its timer and at once when the blimp acknowledges it without its result reaching the
//! station; the push is verified by comparing the active-bank hash the station expects
//! (computed with mochi-params) with the one the blimp reports, and read back (`ParamRead`)
//! only when they disagree. One deadline covers the whole set and verify. A refusal, the
//! deadline or a cancel undoes what the push applied (the values the blimp reported before
//! each batch, sent back in reverse order) and verifies the undo by hash; a blimp that cannot
//! be reached to undo it is reported "active bank unverified" and undone when it is heard.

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
}

/// An undo the blimp was not reachable for: sent again when it is heard, until its active
/// hash is the one before the push.
#[derive(Debug, Clone)]
pub(in crate::swarm) struct RestoreDue {
    entries: Vec<(u16, Value)>,
    /// Undo by `ParamRevert` (the bank before the push was the stored bank).
    revert: bool,
    hash: Option<u32>,
    next_at: Millis,
}

impl BatchTxn {
    /// The hash a batch of values asks the blimp to commit: the expected one, when the push
    /// commits.
    fn commit_with(&self) -> Option<u32> {
        self.expected.filter(|_| self.commit)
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

    pub(in crate::swarm) fn new_txn(
        &mut self,
        i: usize,
        values: &[(u16, Value)],
        commit: bool,
        now: Millis,
    ) -> BatchTxn {
        let txn = self.next_txn();
        let b = &self.blimps[i];
        let start_hash = b.hb.map(|h| h.active_hash);
        // The bank the push starts from: the station's view, if it is complete and the
        // blimp's hash confirms it; the push itself, if it sets every parameter.
        let mut pushed: BTreeMap<u16, Value> = b.active.clone();
        let view_ok =
            table_params(&b.active).is_some_and(|p| start_hash.is_some_and(|h| h == p.hash()));
        for &(id, v) in values {
            pushed.insert(id, v);
        }
        let covers = mochi_params::TABLE
            .iter()
            .all(|d| values.iter().any(|(id, _)| *id == d.id));
        let mut t = BatchTxn {
            txn,
            stage: Stage::Set,
            values: values.to_vec(),
            frames: Vec::new(),
            deadline: now + self.timing.param_deadline_ms,
            epoch: Some(b.hb_mark.0).filter(|_| b.hb.is_some()),
            start_hash,
            bank: None,
            read: vec![None; COUNT],
            expected: None,
            hashes: Vec::new(),
            last_rx: (0, 0),
            before: if view_ok {
                b.active.clone()
            } else {
                BTreeMap::new()
            },
            touched: Vec::new(),
            applied: Vec::new(),
            failure: None,
            partial_restore: false,
            start_is_stored: b.hb.is_some_and(|h| h.active_hash == h.stored_hash),
            rounds: 0,
            commit,
            commit_sent: false,
            committed: None,
        };
        if view_ok || covers {
            t.expected = table_params(&pushed).map(|p| p.hash());
            t.frames = set_frames(txn, values, t.commit_with());
        } else {
            t.stage = Stage::Read(ReadFor::Start);
            t.frames = read_frames();
        }
        t
    }

    /// A transaction number; the rounds of one push (read, set, repair, undo) count on
    /// from it by one, so pushes step by 16.
    fn next_txn(&mut self) -> u16 {
        self.txn_seq = self.txn_seq.wrapping_add(16);
        self.txn_seq
    }

    fn txn_mut(&mut self, i: usize) -> Option<&mut BatchTxn> {
        self.blimps[i].job.as_mut().and_then(|j| j.batch.as_mut())
    }

    /// Send what the window allows; move to the next stage when every frame is answered.
    pub(in crate::swarm) fn pump_txn(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        let Some(t) = self.txn_mut(i) else {
            return;
        };
        if now >= t.deadline {
            self.txn_deadline(i, now, out);
            return;
        }
        if matches!(t.stage, Stage::Verify | Stage::VerifyRestore) {
            return;
        }
        if t.frames.iter().all(|f| f.done) {
            self.txn_stage_done(i, now, out);
            return;
        }
        // Frames of a push wait behind each other (and other blimps' pushes) in the dongle's
        // queue: the first timer is twice the single-frame timeout; a lost frame is usually
        // found sooner, by a later frame's answer (`answered_after`).
        let timeout = self.timing.param_timeout_ms.max(1) * 2;
        loop {
            let Some(t) = self.txn_mut(i) else {
                return;
            };
            let in_flight = t
                .frames
                .iter()
                .filter(|f| !f.done && f.seq.is_some())
                .count();
            if in_flight >= TXN_WINDOW {
                return;
            }
            let Some(k) = t.frames.iter().position(|f| f.seq.is_none()) else {
                return;
            };
            let body = t.frames[k].body.clone();
            let commits = matches!(&body, Body::ParamSetBatch(b) if b.commit.is_some());
            if commits && t.frames.iter().enumerate().any(|(j, f)| j != k && !f.done) {
                // The batch that commits goes last, once every other one is answered: the
                // bank is then the expected one when it arrives, and until it is sent a
                // cancel still undoes the push.
                return;
            }
            if commits {
                t.commit_sent = true;
            }
            if t.stage == Stage::Set {
                let ids: Vec<u16> = t.frames[k].entries.iter().map(|e| e.0).collect();
                for id in ids {
                    if !t.touched.contains(&id) {
                        t.touched.push(id);
                    }
                }
            }
            let seq = self.send_new(i, body, now, out);
            if let Some(job) = self.blimps[i].job.as_mut() {
                job.attempts += 1;
                if let Some(t) = job.batch.as_mut() {
                    let f = &mut t.frames[k];
                    f.seq = Some(seq);
                    f.sent = 1;
                    f.next_at = now + timeout;
                    f.queued_at = now;
                    f.aired = false;
                }
            }
        }
    }

    /// Retries: a frame acknowledged without its answer at once, the others on their timer.
    /// On a link whose dongle reports send statuses, a frame without one is still waiting
    /// for the air (behind the other frames of the link): its timer waits too, for at most
    /// as long as the driver keeps a frame without a status.
    pub(in crate::swarm) fn txn_tick(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        let back = self.timing.param_backoff();
        let wait = self.timing.param_timeout_ms.max(1);
        let statuses = self
            .link_of(i)
            .and_then(|k| self.links.get(k))
            .is_some_and(|l| l.send_statuses);
        let due: Vec<(usize, u16, Body)> = match self.txn_mut(i) {
            Some(t) => {
                for f in t.frames.iter_mut().filter(|f| !f.done && !f.acked) {
                    let queued =
                        statuses && !f.aired && now < f.queued_at + crate::native::PACER_EXPIRE_MS;
                    if queued && now >= f.next_at {
                        f.next_at = now + wait;
                    }
                }
                t.frames
                    .iter()
                    .enumerate()
                    .filter(|(_, f)| !f.done && (f.acked || now >= f.next_at))
                    .filter_map(|(k, f)| f.seq.map(|s| (k, s, f.body.clone())))
                    .collect()
            }
            None => return,
        };
        for (k, seq, body) in due {
            self.send_seq(i, body, seq, now, out);
            if let Some(job) = self.blimps[i].job.as_mut() {
                job.attempts += 1;
                if let Some(f) = job.batch.as_mut().and_then(|t| t.frames.get_mut(k)) {
                    f.sent += 1;
                    f.acked = false;
                    f.next_at = now + back.delay(sent(f.sent));
                    f.queued_at = now;
                    f.aired = false;
                }
            }
        }
        self.pump_txn(i, now, out);
    }

    /// The dongle's send status of a frame to blimp `i` (`seq`): once a frame of the push is
    /// on the air, its answer is due within one timeout; one the blimp did not acknowledge
    /// at the MAC layer is sent again at once (its first two times; then on its timer).
    pub(in crate::swarm) fn batch_status(
        &mut self,
        i: usize,
        seq: u16,
        status: mochi_proto::serial::SendStatusCode,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        use mochi_proto::serial::SendStatusCode as S;
        let wait = self.timing.param_timeout_ms.max(1);
        let Some(t) = self.txn_mut(i) else {
            return;
        };
        let Some(f) = t.frames.iter_mut().find(|f| !f.done && f.seq == Some(seq)) else {
            return;
        };
        f.aired = true;
        match status {
            S::Acked => f.next_at = now + wait,
            S::NoAck | S::RadioError if f.sent <= 2 => {
                f.acked = true;
                self.txn_tick(i, now, out);
            }
            _ => {}
        }
    }

    /// Acknowledgements in any frame of blimp `i`: a frame of the push it acknowledges but
    /// has not answered lost its answer on the way (answers travel in order).
    pub(in crate::swarm) fn batch_acks(
        &mut self,
        i: usize,
        h: &Header,
        _now: Millis,
        _out: &mut Vec<Output>,
    ) {
        if let Some(t) = self.txn_mut(i) {
            for f in t.frames.iter_mut().filter(|f| !f.done) {
                if f.seq
                    .is_some_and(|s| PeerLink::is_acked_by(s, h.ack, h.ack_bits))
                {
                    f.acked = true;
                }
            }
        }
    }

    pub(in crate::swarm) fn on_batch_result(
        &mut self,
        i: usize,
        r: ParamBatchResult,
        h: &Header,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let Some(t) = self.txn_mut(i) else {
            return;
        };
        if t.epoch.is_some_and(|e| e != h.epoch) {
            self.txn_rebooted(i, h.epoch, None, now, out);
            return;
        }
        if r.txn != t.txn || !matches!(t.stage, Stage::Set | Stage::Restore) {
            return;
        }
        let Some(k) = t.frames.iter().position(|f| f.key == r.first && !f.done) else {
            return;
        };
        let restoring = t.stage == Stage::Restore;
        let entries = t.frames[k].entries.clone();
        if r.result != ParamResult::Ok {
            let id = r.failed.unwrap_or(0);
            let name = mochi_params::def(id).map(|d| d.name).unwrap_or("?");
            let reason = format!("{name}: {}", param_result_text(r.result));
            if restoring {
                t.partial_restore = true;
                t.frames[k].done = true;
            } else {
                t.frames[k].done = true;
                // A refused batch changed nothing.
                let ids: Vec<u16> = entries.iter().map(|e| e.0).collect();
                t.touched
                    .retain(|id| !ids.contains(id) || t.applied.contains(id));
                self.txn_fail(i, "set", reason, now, out);
                return;
            }
        } else {
            t.frames[k].done = true;
            t.frames[k].acked = false;
            answered_after(&mut t.frames, k);
            t.hashes.push(r.active_hash);
            t.last_rx = t.last_rx.max((h.epoch, h.counter));
            // The blimp compared its whole bank with the expected hash and committed it.
            let committed = (!restoring && t.expected == Some(r.active_hash))
                .then_some(r.commit)
                .flatten();
            if committed.is_some() {
                t.committed = committed;
            }
            if !restoring {
                for ((id, _), prev) in entries.iter().zip(r.previous.iter()) {
                    t.before.entry(*id).or_insert(*prev);
                    if !t.applied.contains(id) {
                        t.applied.push(*id);
                    }
                }
            }
            let b = &mut self.blimps[i];
            for &(id, v) in &entries {
                b.active.insert(id, v);
            }
            if !restoring {
                self.txn_progress(i, out);
            }
            if committed.is_some() {
                // Every value of the push is active (the hash says so), whatever answers of
                // earlier batches are still on their way.
                self.txn_verified(i, now, out);
                return;
            }
        }
        self.pump_txn(i, now, out);
    }

    /// The answer to a restore's `ParamRevert`: the active bank is the stored bank.
    /// Returns false when blimp `i` has no such frame outstanding.
    pub(in crate::swarm) fn txn_revert_result(
        &mut self,
        i: usize,
        result: ParamResult,
        stored_hash: u32,
        h: &Header,
        now: Millis,
        out: &mut Vec<Output>,
    ) -> bool {
        let Some(t) = self.txn_mut(i) else {
            return false;
        };
        let Some(f) = t
            .frames
            .iter_mut()
            .find(|f| !f.done && matches!(f.body, Body::ParamRevert))
        else {
            return false;
        };
        f.done = true;
        if result == ParamResult::Ok {
            t.hashes.push(stored_hash);
            t.last_rx = t.last_rx.max((h.epoch, h.counter));
        } else {
            t.partial_restore = true;
        }
        self.pump_txn(i, now, out);
        true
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
        let Some(t) = self.txn_mut(i) else {
            return;
        };
        if !matches!(t.stage, Stage::Read(_)) || v.bank != Bank::Active {
            return;
        }
        let Some(k) = t.frames.iter().position(|f| f.key == v.first && !f.done) else {
            return;
        };
        t.frames[k].done = true;
        answered_after(&mut t.frames, k);
        for (n, val) in v.values.iter().enumerate() {
            if let Some(slot) = t.read.get_mut(usize::from(v.first) + n) {
                *slot = Some(*val);
            }
        }
        t.hashes.push(v.hash);
        self.pump_txn(i, now, out);
    }

    /// Every frame of the current stage is answered.
    fn txn_stage_done(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        let Some(t) = self.txn_mut(i) else {
            return;
        };
        match t.stage {
            Stage::Read(why) => {
                let mut bank = Params::defaults();
                let mut map = BTreeMap::new();
                for (d, v) in mochi_params::TABLE.iter().zip(t.read.iter()) {
                    if let Some(v) = v {
                        let _ = bank.set(d.id, *v);
                        map.insert(d.id, *v);
                    }
                }
                if why == ReadFor::Start {
                    t.before = map;
                    t.start_hash = Some(bank.hash());
                }
                let mut want = bank.clone();
                for &(id, v) in &t.values {
                    let _ = want.set(id, v);
                }
                let wrong: Vec<(u16, Value)> = t
                    .values
                    .iter()
                    .filter(|(id, _)| bank.get(*id) != want.get(*id))
                    .copied()
                    .collect();
                t.expected = Some(want.hash());
                t.bank = Some(bank);
                t.hashes.clear();
                if why == ReadFor::Repair && wrong.is_empty() {
                    // Every value of the push is active; the rest of the bank is the
                    // blimp's own business.
                    self.txn_verified(i, now, out);
                    return;
                }
                let send = if why == ReadFor::Start {
                    t.values.clone()
                } else {
                    wrong
                };
                t.txn = t.txn.wrapping_add(1);
                t.frames = set_frames(t.txn, &send, t.commit_with());
                t.stage = Stage::Set;
                self.pump_txn(i, now, out);
            }
            Stage::Set => {
                if t.expected.is_some_and(|e| t.hashes.contains(&e)) {
                    self.txn_verified(i, now, out);
                } else {
                    t.stage = Stage::Verify;
                }
            }
            Stage::Restore => {
                if !t.partial_restore && t.start_hash.is_some_and(|s| t.hashes.contains(&s)) {
                    self.txn_restored(i, true, now, out);
                } else {
                    t.stage = Stage::VerifyRestore;
                }
            }
            Stage::Verify | Stage::VerifyRestore => {}
        }
    }

    /// A heartbeat during the push: a reboot starts it again; in a verify stage, a heartbeat
    /// newer than the latest answer decides.
    pub(in crate::swarm) fn txn_heartbeat(
        &mut self,
        i: usize,
        hb: &Heartbeat,
        h: &Header,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let Some(t) = self.txn_mut(i) else {
            return;
        };
        if t.epoch.is_some_and(|e| e != h.epoch) {
            self.txn_rebooted(i, h.epoch, Some(hb), now, out);
            return;
        }
        if t.epoch.is_none() {
            t.epoch = Some(h.epoch);
        }
        // A commit that rode on a batch whose answer was lost: the heartbeat's banks are both
        // the expected one.
        if t.commit_sent
            && matches!(
                t.stage,
                Stage::Set | Stage::Verify | Stage::Read(ReadFor::Repair)
            )
            && t.expected == Some(hb.active_hash)
            && hb.stored_hash == hb.active_hash
        {
            t.committed = Some(ParamResult::Ok);
            self.txn_verified(i, now, out);
            return;
        }
        if (h.epoch, h.counter) <= t.last_rx {
            return;
        }
        match t.stage {
            Stage::Verify => {
                if t.expected == Some(hb.active_hash) {
                    self.txn_verified(i, now, out);
                } else if t.rounds < REPAIR_ROUNDS {
                    t.rounds += 1;
                    t.stage = Stage::Read(ReadFor::Repair);
                    t.read = vec![None; COUNT];
                    t.frames = read_frames();
                    t.hashes.clear();
                    self.pump_txn(i, now, out);
                } else {
                    let reason = format!(
                        "active hash {:08x} differs from the expected {:08x}",
                        hb.active_hash,
                        t.expected.unwrap_or(0)
                    );
                    self.txn_fail(i, "verify", reason, now, out);
                }
            }
            Stage::VerifyRestore => {
                let ok = !t.partial_restore && t.start_hash == Some(hb.active_hash);
                self.txn_restored(i, ok, now, out);
            }
            _ => {}
        }
    }

    /// Blimp `i` rebooted (a frame of another epoch): its active bank is its stored bank and
    /// it forgot the push. An undo is over; a push starts again from reading the bank.
    fn txn_rebooted(
        &mut self,
        i: usize,
        epoch: u32,
        hb: Option<&Heartbeat>,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let Some(t) = self.txn_mut(i) else {
            return;
        };
        t.epoch = Some(epoch);
        if matches!(t.stage, Stage::Restore | Stage::VerifyRestore) {
            // Its active bank is the stored bank: verified when that was the bank before.
            let ok = t.start_is_stored
                && hb.is_none_or(|hb| hb.active_hash == hb.stored_hash)
                && t.start_hash.is_some();
            self.txn_restored(i, ok, now, out);
            return;
        }
        t.before.clear();
        t.applied.clear();
        t.touched.clear();
        t.hashes.clear();
        t.commit_sent = false;
        t.committed = None;
        t.txn = t.txn.wrapping_add(1);
        t.stage = Stage::Read(ReadFor::Start);
        t.read = vec![None; COUNT];
        t.frames = read_frames();
        t.last_rx = (epoch, 0);
        self.pump_txn(i, now, out);
    }

    /// Every value of the push is active and verified by hash: commit (the job's steps) or
    /// finish.
    fn txn_verified(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        let Some(job) = self.blimps[i].job.as_mut() else {
            return;
        };
        let expected = job.batch.as_ref().and_then(|t| t.expected);
        let committed = job.batch.as_ref().and_then(|t| t.committed);
        job.batch = None;
        job.verified_hash = expected;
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

    /// The push fails at `stage`: undo what it may have applied.
    fn txn_fail(
        &mut self,
        i: usize,
        stage: &'static str,
        reason: String,
        now: Millis,
        out: &mut Vec<Output>,
    ) {
        let Some(t) = self.txn_mut(i) else {
            return;
        };
        if t.failure.is_none() {
            t.failure = Some((stage, reason));
        }
        self.start_restore(i, now, out);
    }

    pub(in crate::swarm) fn cancel_txn(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        let Some(t) = self.txn_mut(i) else {
            return;
        };
        if matches!(t.stage, Stage::Restore | Stage::VerifyRestore) {
            return;
        }
        if t.commit_sent {
            // The commit is out with the last batch: the values may be stored; the push
            // finishes, as one whose commit is sent does.
            if let Some(job) = self.blimps[i].job.as_mut() {
                job.cancelled = false;
            }
            return;
        }
        if t.touched.is_empty() {
            self.end_job(
                i,
                api::Outcome::Failed,
                "cancelled",
                Some("nothing was changed".into()),
                now,
                out,
            );
            return;
        }
        t.failure = Some(("cancelled", "client disconnected".into()));
        self.start_restore(i, now, out);
    }

    fn start_restore(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        let deadline = now + self.timing.param_deadline_ms;
        let Some(t) = self.txn_mut(i) else {
            return;
        };
        // Every value the push may have changed, back to what it was, newest first; where a
        // value before is not known and the push started from the stored bank, a revert.
        let mut entries = Vec::new();
        let mut unknown = false;
        for id in t.touched.iter().rev() {
            match t.before.get(id) {
                Some(v) => entries.push((*id, *v)),
                None => unknown = true,
            }
        }
        t.txn = t.txn.wrapping_add(1);
        if unknown && t.start_is_stored {
            t.frames = vec![TxnFrame::revert()];
        } else {
            t.partial_restore = unknown;
            t.frames = set_frames(t.txn, &entries, None);
        }
        t.hashes.clear();
        t.stage = Stage::Restore;
        t.deadline = deadline;
        if t.touched.is_empty() {
            self.txn_restored(i, true, now, out);
            return;
        }
        self.pump_txn(i, now, out);
    }

    /// The undo is over: `verified` when the blimp's active hash is the one before the push.
    fn txn_restored(&mut self, i: usize, verified: bool, now: Millis, out: &mut Vec<Output>) {
        let Some(job) = self.blimps[i].job.as_mut() else {
            return;
        };
        let Some(t) = job.batch.take() else {
            return;
        };
        job.steps.clear();
        let (stage, why) = t.failure.clone().unwrap_or(("set", "failed".to_string()));
        let cancelled = stage == "cancelled";
        let tail = if verified {
            "the values it changed were restored (active hash verified)".to_string()
        } else {
            let entries: Vec<(u16, Value)> = t
                .touched
                .iter()
                .rev()
                .filter_map(|id| t.before.get(id).map(|v| (*id, *v)))
                .collect();
            let revert = t.start_is_stored;
            let complete = revert || entries.len() == t.touched.len();
            if complete && t.start_hash.is_some() {
                self.blimps[i].restore_due = Some(RestoreDue {
                    entries,
                    revert,
                    hash: t.start_hash,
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
        self.end_job(i, api::Outcome::Failed, stage, Some(reason), now, out);
    }

    fn txn_deadline(&mut self, i: usize, now: Millis, out: &mut Vec<Output>) {
        let ms = self.timing.param_deadline_ms;
        let Some(t) = self.txn_mut(i) else {
            return;
        };
        match t.stage {
            Stage::Restore | Stage::VerifyRestore => self.txn_restored(i, false, now, out),
            st => {
                let reason = format!("not verified within {ms} ms (no answer)");
                self.txn_fail(i, st.name(), reason, now, out);
            }
        }
    }

    /// Progress of blimp `i`'s push in parameters.
    fn txn_progress(&mut self, i: usize, out: &mut Vec<Output>) {
        let Some(job) = &self.blimps[i].job else {
            return;
        };
        let Some(t) = &job.batch else {
            return;
        };
        let (done, total) = (t.applied.len(), t.values.len());
        let op = job.op;
        self.progress_values(i, op, "set", Some((done, total)), out);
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
