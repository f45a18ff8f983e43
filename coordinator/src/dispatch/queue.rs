//! The job queue: where every job of the current batch is (queued, running on a named worker
//! under a lease, done, or failed), as a pure state machine. Time is passed in (`now`), so
//! leases, renewals, expiry and requeueing are tested without sleeping.
//!
//! The rules (docs/distributed.md, "What holds under faults"):
//!
//! * A lease lives until `expires`; a heartbeat that lists the job renews it. A job leased to a
//!   worker but missing from that worker's heartbeats, or whose lease expired, or whose worker
//!   left or was lost, is queued again. None of these counts as a failure: the network never
//!   changes results.
//! * A failure counts only when the lease holder reports it (or its result fails validation).
//!   A job whose failures come from [`PoisonRule::workers`] distinct workers, or number
//!   [`PoisonRule::failures`] in all, is a poison job: it ends failed, with every attempt's
//!   error.
//! * A valid result for a job that is not finished is accepted from whichever worker and
//!   attempt delivers it first. A later one is compared with the first by digest: a
//!   difference is nondeterminism, reported with both workers' names.

use coevo_common::evaluate::Job;
use coevo_common::outcome::{Evaluated, FailureKind, JobFailure};
use std::collections::{BTreeSet, HashMap, VecDeque};
use std::time::{Duration, Instant};

/// A job's id on the wire: a digest of the job's run, individual and bytes, so it is the same
/// in every coordinator process of a study and unknown to any other study.
pub type JobId = u64;

/// A registered worker's id.
pub type WorkerId = String;

/// The name of the coordinator's own evaluation threads (never reaped, never heartbeats).
pub const LOCAL_WORKER: &str = "local";

/// The wire form of a job: what a worker is sent (its JSON and the brain rows its body reads;
/// shared: a lease, and the answer that carries it, hold the same bytes), and the whole
/// inherited brain, which the Lamarckian write-back needs (a worker's result holds only the
/// learned weights: [`JobResult::restore_learned_brain`] puts them into this brain).
#[derive(Debug, Clone)]
pub struct WireJob {
    /// What a worker gets.
    pub sent: coevo_proto::convert::EncodedJob,
    /// The job's whole brain genotype (its weights shared with the driver's copy, not a
    /// second 49 KB).
    pub brain: coevo_common::genotype::brain::BrainGenotype,
}

impl WireJob {
    /// The wire form of `job`.
    pub fn of(job: &Job) -> WireJob {
        WireJob {
            sent: coevo_proto::convert::encode_job(job),
            brain: job.brain.clone(),
        }
    }
}

/// One job to queue: its id, its index in the batch and its wire form (the only copy the
/// queue keeps: the job is decoded from it where needed).
#[derive(Debug, Clone)]
pub struct QueuedJob {
    /// The id.
    pub id: JobId,
    /// Its index in the driver's batch.
    pub index: usize,
    /// Its wire form.
    pub wire: WireJob,
}

impl QueuedJob {
    /// Queues `job` as `id`, number `index` of its batch.
    pub fn new(id: JobId, index: usize, wire: WireJob) -> QueuedJob {
        QueuedJob { id, index, wire }
    }

    /// The job as a worker gets it, decoded from its wire form (which was encoded from a valid
    /// job): its brain holds only the rows its body reads, every other row is zero (the whole
    /// brain is `wire.brain`).
    pub fn job(&self) -> Result<Job, coevo_proto::convert::WireError> {
        decode_wire(&self.wire)
    }
}

/// A job from its wire form, as a worker gets it (only its body's brain rows; the others
/// zero).
pub fn decode_wire(wire: &WireJob) -> Result<Job, coevo_proto::convert::WireError> {
    let sent = &wire.sent;
    coevo_proto::convert::decode_job(
        coevo_proto::JOB_FORMAT,
        &sent.json,
        &sent.brain_rows,
        &sent.brain,
    )
}

/// When a job is given up as poison.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PoisonRule {
    /// Failures reported by this many distinct workers make a job poison.
    pub workers: usize,
    /// So do this many failures in all (a cluster of one worker).
    pub failures: usize,
    /// So does losing this many distinct workers while they held it ([`FailureKind::Crash`]:
    /// counted apart from the failures above; a worker that comes back, a partition healed,
    /// takes its crashes back).
    pub crashes: usize,
    /// Evidence: a job that failed on one remote worker alone, with nobody else to try it, is
    /// not given up before this long has passed for another worker to join (a broken worker
    /// alone must not decide the job's fate at once).
    pub wait: Duration,
}

/// Where a job is.
#[derive(Debug, Clone, PartialEq)]
pub enum JobState {
    /// Waiting for a worker.
    Queued,
    /// Leased to `worker`.
    Running {
        /// The lease holder.
        worker: WorkerId,
        /// Which lease of the job this is (1 first).
        attempt: u32,
        /// When the lease was handed out.
        leased_at: Instant,
        /// When it expires unless renewed.
        expires: Instant,
    },
    /// Finished: a result was accepted from `worker`.
    Done {
        /// Who delivered it.
        worker: WorkerId,
        /// The digest of the accepted result.
        digest: u64,
    },
    /// Given up (poison).
    Failed,
}

/// One failed attempt, kept with the job.
#[derive(Debug, Clone, PartialEq)]
pub struct AttemptFailure {
    /// Who reported it.
    pub worker: WorkerId,
    /// The lease it ended.
    pub attempt: u32,
    /// What went wrong.
    pub failure: JobFailure,
}

/// Why a lease went back to the queue.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LostBecause {
    /// The lease expired (no heartbeat renewed it).
    Expired,
    /// The worker's heartbeats stopped listing the job.
    MissingFromHeartbeat,
    /// The worker deregistered or was lost.
    WorkerGone,
}

struct Entry {
    queued: QueuedJob,
    state: JobState,
    leases: u32,
    failures: Vec<AttemptFailure>,
    /// Set when the job, failed by one worker alone, waits for another (see
    /// [`PoisonRule::wait`]); until then its failer does not get it back.
    parked_until: Option<Instant>,
    /// The lease holder said its evaluation is finished and its report on the way: the
    /// deadline no longer applies to this lease (a report held up by the network is no hang).
    delivering: bool,
}

/// A lease handed to a worker.
#[derive(Debug, Clone)]
pub struct Lease {
    /// The job id.
    pub id: JobId,
    /// Which lease of the job this is (1 first).
    pub attempt: u32,
    /// The job as it travels (the coordinator's own threads decode it from here).
    pub wire: WireJob,
}

/// What a delivered result did.
#[derive(Debug, Clone)]
pub enum ResultOutcome {
    /// The first result for the job: it is done. The batch index and the result go to the
    /// driver.
    Accepted {
        /// The job's index in the batch.
        index: usize,
        /// The result, its learned brain restored.
        evaluated: Box<Evaluated>,
        /// Failures reported for the job before this result (nondeterminism, or a broken
        /// worker, when there are any).
        earlier_failures: Vec<AttemptFailure>,
    },
    /// The job was done already; `identical` says whether this result equals the first.
    Duplicate {
        /// Who delivered the first result.
        first_worker: WorkerId,
        /// Whether the digests agree.
        identical: bool,
    },
}

/// What a reported failure did.
#[derive(Debug, Clone, PartialEq)]
pub enum FailureOutcome {
    /// Counted; the job is queued again.
    Requeued,
    /// Counted, and the job is now poison: the failure (with every attempt) goes to the
    /// driver.
    Poisoned {
        /// The job's index in the batch.
        index: usize,
        /// The job's failure.
        failure: JobFailure,
    },
    /// Ignored: the reporter does not hold the job's current lease, or it is finished.
    Stale,
}

/// How many jobs are where.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct QueueCounts {
    /// Waiting for a worker.
    pub queued: usize,
    /// Leased.
    pub running: usize,
    /// Finished with a result.
    pub done: usize,
    /// Given up as poison.
    pub failed: usize,
}

/// The queue of the current batch, and the digests of earlier batches' results (so a late
/// duplicate is still compared).
#[derive(Default)]
pub struct JobQueue {
    entries: HashMap<JobId, Entry>,
    order: VecDeque<JobId>,
    earlier: HashMap<JobId, (WorkerId, u64)>,
    /// The jobs each worker holds a lease of (every `Running` entry, by its worker): a
    /// heartbeat or a departure touches its worker's jobs only, not the whole batch (at 1,000
    /// workers heartbeating twice a second over a 48,000-job batch, a scan per heartbeat was
    /// the coordinator's bottleneck).
    held: HashMap<WorkerId, BTreeSet<JobId>>,
    lease_expiries: u64,
    requeues: u64,
    /// Jobs whose lease was taken back at the deadline, by the worker that still runs them.
    dropped: HashMap<WorkerId, BTreeSet<JobId>>,
    /// The longest time from lease to accepted result so far.
    slowest: Duration,
}

/// Results of this many earlier jobs are remembered for duplicate comparison.
const REMEMBERED: usize = 200_000;

impl JobQueue {
    /// An empty queue.
    pub fn new() -> JobQueue {
        JobQueue::default()
    }

    /// Replaces the batch: the previous one's finished jobs are remembered for duplicate
    /// comparison, its unfinished ones dropped.
    pub fn submit(&mut self, jobs: Vec<QueuedJob>) {
        if self.earlier.len() > REMEMBERED {
            self.earlier.clear();
        }
        for (id, e) in self.entries.drain() {
            if let JobState::Done { worker, digest } = e.state {
                self.earlier.insert(id, (worker, digest));
            }
        }
        self.order.clear();
        self.held.clear();
        // The drops are kept: a job taken back at the deadline may be done by another worker
        // and its batch over before its holder's next heartbeat, which must still hear it.
        // (Each worker's set empties as it stops listing the jobs, and goes when it says
        // goodbye; a lost worker's stays, for it may come back still holding the job.)
        for q in jobs {
            self.order.push_back(q.id);
            self.entries.insert(
                q.id,
                Entry {
                    queued: q,
                    state: JobState::Queued,
                    leases: 0,
                    failures: Vec::new(),
                    parked_until: None,
                    delivering: false,
                },
            );
        }
    }

    /// Drops the batch (the driver stopped).
    pub fn cancel(&mut self) {
        self.submit(Vec::new());
    }

    /// Whether `id` is a job of this coordinator (of this batch or an earlier one).
    pub fn knows(&self, id: JobId) -> bool {
        self.entries.contains_key(&id) || self.earlier.contains_key(&id)
    }

    /// Where job `id` is (None: not in this batch).
    pub fn state(&self, id: JobId) -> Option<&JobState> {
        self.entries.get(&id).map(|e| &e.state)
    }

    /// The wire form of job `id` while it is pending (queued or running), for checking a
    /// result against it.
    pub fn pending_wire(&self, id: JobId) -> Option<WireJob> {
        self.entries
            .get(&id)
            .filter(|e| matches!(e.state, JobState::Queued | JobState::Running { .. }))
            .map(|e| e.queued.wire.clone())
    }

    /// The failed attempts kept with job `id`.
    pub fn failures(&self, id: JobId) -> &[AttemptFailure] {
        self.entries.get(&id).map_or(&[], |e| &e.failures)
    }

    /// Leases up to `n` queued jobs to `worker`, valid until `expires`. A job that already
    /// failed on this worker is left for the `active` workers that have not failed it; only
    /// when there is none, and the job no longer waits for one ([`PoisonRule::wait`]), may
    /// this worker try it again. `active` is called at most once, and
    /// only when such a job comes up, so the common fetch builds no worker list.
    pub fn lease<A, S>(
        &mut self,
        worker: &str,
        n: usize,
        now: Instant,
        expires: Instant,
        active: A,
    ) -> Vec<Lease>
    where
        A: FnOnce() -> Vec<S>,
        S: AsRef<str>,
    {
        let mut active = Some(active);
        let mut listed: Vec<S> = Vec::new();
        let mut out = Vec::new();
        let mut skipped = Vec::new();
        while out.len() < n {
            let Some(id) = self.order.pop_front() else {
                break;
            };
            let Some(e) = self.entries.get_mut(&id) else {
                continue;
            };
            if e.state != JobState::Queued {
                continue;
            }
            if e.failures.iter().any(|f| f.worker == worker)
                && let Some(list) = active.take()
            {
                listed = list();
            }
            let failed_here = e.failures.iter().any(|f| f.worker == worker);
            if failed_here
                && (listed
                    .iter()
                    .map(AsRef::as_ref)
                    .any(|a: &str| a != worker && !e.failures.iter().any(|f| f.worker == a))
                    || e.parked_until.is_some_and(|until| now < until))
            {
                skipped.push(id);
                continue;
            }
            out.push(Self::grant(e, id, worker, now, expires));
            self.held.entry(worker.to_string()).or_default().insert(id);
            // A drop said of an earlier lease of this job on this worker is void now.
            if let Some(set) = self.dropped.get_mut(worker) {
                set.remove(&id);
            }
        }
        for id in skipped.into_iter().rev() {
            self.order.push_front(id);
        }
        out
    }

    fn grant(e: &mut Entry, id: JobId, worker: &str, now: Instant, expires: Instant) -> Lease {
        e.leases += 1;
        e.delivering = false;
        e.state = JobState::Running {
            worker: worker.to_string(),
            attempt: e.leases,
            leased_at: now,
            expires,
        };
        Lease {
            id,
            attempt: e.leases,
            wire: e.queued.wire.clone(),
        }
    }

    /// Takes `id` out of its lease holder's index (its state is leaving `Running`).
    fn unhold(held: &mut HashMap<WorkerId, BTreeSet<JobId>>, id: JobId, state: &JobState) {
        if let JobState::Running { worker, .. } = state
            && let Some(set) = held.get_mut(worker)
        {
            set.remove(&id);
            if set.is_empty() {
                held.remove(worker);
            }
        }
    }

    fn requeue(&mut self, id: JobId) {
        if let Some(e) = self.entries.get_mut(&id) {
            Self::unhold(&mut self.held, id, &e.state);
            e.state = JobState::Queued;
            // Lost work goes first: it is the oldest.
            self.order.push_front(id);
            self.requeues += 1;
        }
    }

    /// A heartbeat of `worker` listing `running`: those of its leases are renewed until
    /// `expires`; those it leased more than `missing_after` ago and no longer lists are queued
    /// again (returned).
    pub fn renew(
        &mut self,
        worker: &str,
        running: &[JobId],
        now: Instant,
        expires: Instant,
        missing_after: Duration,
    ) -> Vec<JobId> {
        let mut missing = Vec::new();
        let listed: BTreeSet<JobId> = running.iter().copied().collect();
        for id in self.held.get(worker).into_iter().flatten() {
            if let Some(Entry {
                state:
                    JobState::Running {
                        leased_at,
                        expires: until,
                        ..
                    },
                ..
            }) = self.entries.get_mut(id)
            {
                if listed.contains(id) {
                    *until = (*until).max(expires);
                } else if now.saturating_duration_since(*leased_at) > missing_after {
                    missing.push(*id);
                }
            }
        }
        // (Sorted already: the index is ordered.)
        for &id in &missing {
            self.requeue(id);
        }
        missing
    }

    /// `worker` says the jobs `ids` it holds are finished and their reports on the way: the
    /// job deadline no longer applies to those leases.
    pub fn delivering(&mut self, worker: &str, ids: &[JobId]) {
        for id in ids {
            if let Some(e) = self.entries.get_mut(id)
                && matches!(&e.state, JobState::Running { worker: w, .. } if w == worker)
            {
                e.delivering = true;
            }
        }
    }

    /// Queues again every lease past its expiry (returned).
    pub fn expire(&mut self, now: Instant) -> Vec<JobId> {
        let mut expired: Vec<JobId> = self
            .entries
            .iter()
            .filter(|(_, e)| matches!(e.state, JobState::Running { expires, .. } if now > expires))
            .map(|(id, _)| *id)
            .collect();
        expired.sort_unstable();
        for &id in &expired {
            self.requeue(id);
        }
        self.lease_expiries += expired.len() as u64;
        expired
    }

    /// Queues again every lease `worker` holds (it left or was lost); returns them.
    pub fn release(&mut self, worker: &str) -> Vec<JobId> {
        self.dropped.remove(worker);
        let held = self.held_by(worker);
        for &id in &held {
            self.requeue(id);
        }
        held
    }

    /// The jobs leased to `worker`, in id order.
    pub fn held_by(&self, worker: &str) -> Vec<JobId> {
        self.held
            .get(worker)
            .map_or_else(Vec::new, |set| set.iter().copied().collect())
    }

    /// Moves every lease's expiry to at least `until`, and its start `stalled` later (after
    /// the coordinator itself stalled for `stalled`, nobody could renew, and the pause does
    /// not count toward a job's deadline).
    pub fn extend_all(&mut self, until: Instant, stalled: Duration) {
        for e in self.entries.values_mut() {
            if let JobState::Running {
                expires, leased_at, ..
            } = &mut e.state
            {
                *expires = (*expires).max(until);
                *leased_at += stalled;
            }
        }
    }

    /// A valid result for `id` from `worker`, with the digest of its wire form, at `now`. `None`: the
    /// job is unknown (neither in this batch nor remembered from an earlier one).
    pub fn complete(
        &mut self,
        worker: &str,
        id: JobId,
        digest: u64,
        mut evaluated: Evaluated,
        now: Instant,
    ) -> Option<ResultOutcome> {
        if let Some((first, d)) = self.earlier.get(&id) {
            return Some(ResultOutcome::Duplicate {
                first_worker: first.clone(),
                identical: *d == digest,
            });
        }
        let e = self.entries.get_mut(&id)?;
        match &e.state {
            JobState::Done {
                worker: first,
                digest: d,
            } => Some(ResultOutcome::Duplicate {
                first_worker: first.clone(),
                identical: *d == digest,
            }),
            // A poison job's late result: the job was given up; keep it given up (the
            // driver has stored it), but the result is the better news, so say so.
            JobState::Failed => Some(ResultOutcome::Duplicate {
                first_worker: String::new(),
                identical: false,
            }),
            JobState::Queued | JobState::Running { .. } => {
                // The Lamarckian write-back into the whole inherited brain (the worker had
                // only its body's rows).
                evaluated.result.restore_learned_brain(&e.queued.wire.brain);
                if let JobState::Running { leased_at, .. } = &e.state {
                    self.slowest = self.slowest.max(now.saturating_duration_since(*leased_at));
                }
                Self::unhold(&mut self.held, id, &e.state);
                e.state = JobState::Done {
                    worker: worker.to_string(),
                    digest,
                };
                Some(ResultOutcome::Accepted {
                    index: e.queued.index,
                    evaluated: Box::new(evaluated),
                    earlier_failures: e.failures.clone(),
                })
            }
        }
    }

    /// A failure of lease `attempt` of `id` reported by (or found in the result of) `worker`.
    /// `active` are the workers that could take the job now: once it failed on all of them
    /// there is nobody left to try and it is poison too (the science is deterministic, so the
    /// same worker would fail it again). `None`: the job is unknown.
    // The lease (worker, job, attempt), the failure, and what it is judged by (the rule, who
    // could take the job, the time): grouping them would only name a tuple.
    #[allow(clippy::too_many_arguments)]
    pub fn fail(
        &mut self,
        worker: &str,
        id: JobId,
        attempt: u32,
        failure: JobFailure,
        rule: PoisonRule,
        active: &[&str],
        now: Instant,
    ) -> Option<FailureOutcome> {
        if self.earlier.contains_key(&id) {
            return Some(FailureOutcome::Stale);
        }
        let e = self.entries.get_mut(&id)?;
        let holds = matches!(
            &e.state,
            JobState::Running { worker: w, attempt: a, .. } if w == worker && *a == attempt
        );
        if !holds {
            return Some(FailureOutcome::Stale);
        }
        e.failures.push(AttemptFailure {
            worker: worker.to_string(),
            attempt,
            failure,
        });
        Some(self.settle(id, rule, active, now, false))
    }

    /// After a failure was recorded for `id` (running) at `now`: given up as poison, or
    /// queued again. With `crash_only` (a worker was lost) only the crash rule may give it up:
    /// a lost worker says nothing about the failures others reported (a job that waits for a
    /// second worker keeps waiting when that worker is partitioned away).
    fn settle(
        &mut self,
        id: JobId,
        rule: PoisonRule,
        active: &[&str],
        now: Instant,
        crash_only: bool,
    ) -> FailureOutcome {
        let Some(e) = self.entries.get_mut(&id) else {
            return FailureOutcome::Stale;
        };
        let distinct = |crash: bool| {
            let mut w: Vec<&str> = e
                .failures
                .iter()
                .filter(|f| (f.failure.kind == FailureKind::Crash) == crash)
                .map(|f| f.worker.as_str())
                .collect();
            w.sort_unstable();
            w.dedup();
            w
        };
        // Workers lost while they held the job: poison once `rule.crashes` distinct ones were.
        let crashed = distinct(true);
        let reported: Vec<&AttemptFailure> = e
            .failures
            .iter()
            .filter(|f| f.failure.kind != FailureKind::Crash)
            .collect();
        let workers = distinct(false);
        // While an active worker that has not failed the job exists, it gets the job next.
        // Once none does: a deterministic refusal would only repeat, so the job is given up;
        // a panic or an invalid result may not repeat, so the same workers retry it up to the
        // failure limit. But one remote worker alone is no evidence (it may be the broken
        // one): the job first waits `rule.wait` for another worker to join.
        let nobody_left = active.iter().all(|w| workers.contains(w));
        let deterministic = matches!(
            reported.last().map(|f| f.failure.kind),
            Some(FailureKind::Evaluation | FailureKind::InvalidJob)
        );
        let by_failures = !crash_only
            && !reported.is_empty()
            && (workers.len() >= rule.workers
                || (nobody_left && (deterministic || reported.len() >= rule.failures)));
        let alone =
            workers.len() < rule.workers && workers.len() == 1 && workers[0] != LOCAL_WORKER;
        if by_failures
            && alone
            && !rule.wait.is_zero()
            && e.parked_until.is_none()
            && crashed.len() < rule.crashes
        {
            e.parked_until = Some(now + rule.wait);
            self.requeue(id);
            return FailureOutcome::Requeued;
        }
        if !(by_failures || crashed.len() >= rule.crashes) {
            self.requeue(id);
            return FailureOutcome::Requeued;
        }
        Self::unhold(&mut self.held, id, &e.state);
        e.state = JobState::Failed;
        let first = &e.failures[0].failure;
        if e.failures.len() == 1 {
            // Failed once, with nobody left to try: the failure itself (what a run on one
            // machine stores).
            return FailureOutcome::Poisoned {
                index: e.queued.index,
                failure: first.clone(),
            };
        }
        let attempts: Vec<String> = e
            .failures
            .iter()
            .map(|f| format!("attempt {} on {}: {}", f.attempt, f.worker, f.failure))
            .collect();
        // Said as the failures that decided it (an earlier lost worker or deadline is only
        // in the list of attempts).
        let decided = reported.first().map_or(first, |f| &f.failure);
        let (kind, what) = if crashed.len() >= rule.crashes && !by_failures {
            (
                FailureKind::Crash,
                format!(
                    "every worker that held it was lost ({} of them: the job may crash its worker, by running out of memory, overflowing its stack or a fault in native code)",
                    crashed.len()
                ),
            )
        } else {
            (decided.kind, decided.message.clone())
        };
        FailureOutcome::Poisoned {
            index: e.queued.index,
            failure: JobFailure::new(
                kind,
                format!(
                    "{what} (poison: failed {} time(s) on {} worker(s): {})",
                    e.failures.len(),
                    workers.len().max(crashed.len()),
                    attempts.join("; ")
                ),
            ),
        }
    }

    /// Worker `worker` was lost (silent past the lease timeout) at `now`: each lease it held
    /// counts as a [`FailureKind::Crash`] of that worker (a job that kills its worker is
    /// given up after [`PoisonRule::crashes`] of them) and is queued again. Returns the jobs
    /// with what became of each.
    pub fn lost(
        &mut self,
        worker: &str,
        rule: PoisonRule,
        active: &[&str],
        now: Instant,
    ) -> Vec<(JobId, FailureOutcome)> {
        let held = self.held_by(worker);
        let mut out = Vec::new();
        for id in held {
            let Some(e) = self.entries.get_mut(&id) else {
                continue;
            };
            let JobState::Running { attempt, .. } = e.state else {
                continue;
            };
            e.failures.push(AttemptFailure {
                worker: worker.to_string(),
                attempt,
                failure: JobFailure::new(
                    FailureKind::Crash,
                    "the worker was lost (silent past the lease timeout) while it held the job",
                ),
            });
            self.lease_expiries += 1;
            out.push((id, self.settle(id, rule, active, now, true)));
        }
        out
    }

    /// Worker `worker` is back (the same process registered again: a partition healed, not
    /// a crash): the crashes counted against it on unfinished jobs are taken back. Returns
    /// how many.
    pub fn forgive(&mut self, worker: &str) -> usize {
        let mut n = 0;
        for e in self.entries.values_mut() {
            if matches!(e.state, JobState::Done { .. } | JobState::Failed) {
                continue;
            }
            let before = e.failures.len();
            e.failures
                .retain(|f| !(f.worker == worker && f.failure.kind == FailureKind::Crash));
            n += before - e.failures.len();
        }
        n
    }

    /// Takes back every lease held longer than `deadline` at `now` (a hang is a failure):
    /// each counts as a failed attempt of its holder, with the poison rule applied as to a
    /// reported failure (`active`: who could take the jobs), and its holder is told to drop it
    /// ([`JobQueue::to_drop`]). Returns
    /// each such job with its holder and what became of it.
    pub fn overdue(
        &mut self,
        now: Instant,
        deadline: Duration,
        rule: PoisonRule,
        active: impl FnOnce() -> Vec<String>,
    ) -> Vec<(JobId, WorkerId, FailureOutcome)> {
        let mut late: Vec<(JobId, WorkerId, u32)> = self
            .entries
            .iter()
            .filter(|(_, e)| !e.delivering)
            .filter_map(|(id, e)| match &e.state {
                // (Not the coordinator's own threads: they cannot be told to drop a job.)
                JobState::Running {
                    worker,
                    attempt,
                    leased_at,
                    ..
                } if now.saturating_duration_since(*leased_at) > deadline
                    && worker != LOCAL_WORKER =>
                {
                    Some((*id, worker.clone(), *attempt))
                }
                _ => None,
            })
            .collect();
        late.sort_unstable();
        if late.is_empty() {
            return Vec::new();
        }
        // Who could take the jobs, listed only when one is late (not on every reaper tick).
        let active = active();
        let active: Vec<&str> = active.iter().map(String::as_str).collect();
        let mut out = Vec::new();
        for (id, worker, attempt) in late {
            let failure = JobFailure::new(
                FailureKind::Timeout,
                format!(
                    "no result within the job deadline of {} s (a hung or far too slow evaluation)",
                    deadline.as_secs()
                ),
            );
            if let Some(e) = self.entries.get_mut(&id) {
                e.failures.push(AttemptFailure {
                    worker: worker.clone(),
                    attempt,
                    failure,
                });
            }
            self.dropped.entry(worker.clone()).or_default().insert(id);
            let outcome = self.settle(id, rule, &active, now, false);
            out.push((id, worker, outcome));
        }
        out
    }

    /// Worker `worker` gave lease `attempt` of `id` up at its own deadline: queued again,
    /// counting nothing (the coordinator's own deadline, which does not count its pauses,
    /// is what counts a hang). Whether it held that lease.
    pub fn give_back(&mut self, worker: &str, id: JobId, attempt: u32) -> bool {
        let holds = self.entries.get(&id).is_some_and(|e| {
            matches!(&e.state, JobState::Running { worker: w, attempt: a, .. } if w == worker && *a == attempt)
        });
        if holds {
            self.requeue(id);
        }
        holds
    }

    /// Of the jobs `worker` lists as running, those it must drop: their lease was taken back
    /// at the job deadline. A job it no longer lists is forgotten.
    pub fn to_drop(&mut self, worker: &str, running: &[JobId]) -> Vec<JobId> {
        let Some(set) = self.dropped.get_mut(worker) else {
            return Vec::new();
        };
        set.retain(|id| running.contains(id));
        let out: Vec<JobId> = set.iter().copied().collect();
        if set.is_empty() {
            self.dropped.remove(worker);
        }
        out
    }

    /// The job deadline: `fixed` when given, else 20 times the slowest result accepted so
    /// far (from lease to result), never under 10 minutes (docs/science.md has no say here:
    /// this is the dispatch's own rule, docs/distributed.md "What holds under faults").
    pub fn deadline(&self, fixed: Option<Duration>) -> Duration {
        fixed.unwrap_or_else(|| (20 * self.slowest).max(Duration::from_secs(600)))
    }

    /// The age of the oldest lease at `now` (zero when none).
    pub fn oldest_lease(&self, now: Instant) -> Duration {
        self.entries
            .values()
            .filter_map(|e| match &e.state {
                JobState::Running { leased_at, .. } => {
                    Some(now.saturating_duration_since(*leased_at))
                }
                _ => None,
            })
            .max()
            .unwrap_or_default()
    }

    /// How many jobs are where.
    pub fn counts(&self) -> QueueCounts {
        let mut c = QueueCounts::default();
        for e in self.entries.values() {
            match e.state {
                JobState::Queued => c.queued += 1,
                JobState::Running { .. } => c.running += 1,
                JobState::Done { .. } => c.done += 1,
                JobState::Failed => c.failed += 1,
            }
        }
        c
    }

    /// Leases expired so far, and leases queued again for any reason.
    pub fn lost_leases(&self) -> (u64, u64) {
        (self.lease_expiries, self.requeues)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use coevo_common::evaluate::placeholder;

    fn job(seed: u64) -> QueuedJob {
        let (candidates, _) =
            coevo_experiment::ea::initial(&coevo_experiment::config::Preset::Smoke.config());
        let job = candidates[seed as usize % candidates.len()].job.clone();
        QueuedJob::new(seed, seed as usize, WireJob::of(&job))
    }

    fn evaluated(q: &JobQueue, id: JobId) -> Evaluated {
        let e = &q.entries[&id];
        Evaluated {
            result: placeholder(&e.queued.job().unwrap()),
            cpu_seconds: 1.0,
        }
    }

    const RULE: PoisonRule = PoisonRule {
        workers: 2,
        failures: 3,
        crashes: 3,
        wait: Duration::ZERO,
    };
    const S: Duration = Duration::from_secs(1);

    fn owned(workers: &[&str]) -> Vec<String> {
        workers.iter().map(|w| w.to_string()).collect()
    }
    const AB: &[&str] = &["a", "b"];

    impl JobQueue {
        /// A lease while workers `a` and `b` are active.
        fn lease_t(&mut self, w: &str, n: usize, now: Instant, expires: Instant) -> Vec<Lease> {
            self.lease(w, n, now, expires, || AB.to_vec())
        }
    }

    #[test]
    fn a_broken_worker_cannot_make_a_job_poison_while_another_worker_can_try_it() {
        let t0 = Instant::now();
        let f = JobFailure::new(FailureKind::Panic, "out of memory");
        let mut q = queue(1);
        for _ in 0..5 {
            if let Some(l) = q.lease_t("a", 1, t0, t0 + S).pop() {
                assert_eq!(
                    q.fail("a", 0, l.attempt, f.clone(), RULE, AB, Instant::now()),
                    Some(FailureOutcome::Requeued)
                );
            }
        }
        assert_eq!(
            q.failures(0).len(),
            1,
            "a does not get the job back while b can take it"
        );
        let l = q.lease_t("b", 1, t0, t0 + S);
        assert_eq!(l.len(), 1);
        let ev = evaluated(&q, 0);
        match q.complete("b", 0, 1, ev, Instant::now()) {
            Some(ResultOutcome::Accepted {
                earlier_failures, ..
            }) => {
                assert_eq!(
                    earlier_failures.len(),
                    1,
                    "the failure before the success is reported"
                );
                assert_eq!(earlier_failures[0].worker, "a");
            }
            other => panic!("{other:?}"),
        }
    }

    fn queue(n: u64) -> JobQueue {
        let mut q = JobQueue::new();
        q.submit((0..n).map(job).collect());
        q
    }

    #[test]
    fn a_lease_runs_until_it_expires_unless_renewed() {
        let t0 = Instant::now();
        let mut q = queue(2);
        let l = q.lease_t("a", 1, t0, t0 + 3 * S);
        assert_eq!((l.len(), l[0].id, l[0].attempt), (1, 0, 1));
        assert_eq!(q.counts().running, 1);
        // Renewed by a heartbeat listing it: still running after the first expiry.
        assert!(q.renew("a", &[0], t0 + 2 * S, t0 + 5 * S, S).is_empty());
        assert!(q.expire(t0 + 4 * S).is_empty());
        // Not renewed again: queued, first in line, and the next lease is attempt 2.
        assert_eq!(q.expire(t0 + 6 * S), vec![0]);
        assert_eq!(q.state(0), Some(&JobState::Queued));
        let l = q.lease_t("b", 1, t0 + 6 * S, t0 + 9 * S);
        assert_eq!((l[0].id, l[0].attempt), (0, 2));
        // Lost leases are not failures.
        assert!(q.failures(0).is_empty());
        assert_eq!(q.lost_leases(), (1, 1));
    }

    #[test]
    fn a_job_missing_from_its_workers_heartbeats_is_requeued() {
        let t0 = Instant::now();
        let mut q = queue(3);
        q.lease_t("a", 2, t0, t0 + 10 * S);
        // Just leased: a heartbeat sent before the worker saw the lease does not requeue it.
        assert!(q.renew("a", &[], t0, t0 + 10 * S, S).is_empty());
        // Later the worker lists only job 1 (the fetch answer for job 0 was lost).
        assert_eq!(q.renew("a", &[1], t0 + 2 * S, t0 + 10 * S, S), vec![0]);
        assert_eq!(q.state(0), Some(&JobState::Queued));
        assert!(matches!(q.state(1), Some(JobState::Running { .. })));
        // Another worker's heartbeat touches nothing of a's.
        assert!(q.renew("b", &[], t0 + 3 * S, t0 + 10 * S, S).is_empty());
        assert_eq!(
            q.counts(),
            QueueCounts {
                queued: 2,
                running: 1,
                done: 0,
                failed: 0
            }
        );
    }

    #[test]
    fn a_leaving_worker_gives_its_leases_back() {
        let t0 = Instant::now();
        let mut q = queue(3);
        q.lease_t("a", 2, t0, t0 + S);
        q.lease_t("b", 1, t0, t0 + S);
        let mut back = q.release("a");
        back.sort();
        assert_eq!(back, vec![0, 1]);
        assert_eq!(q.held_by("b"), vec![2]);
        assert_eq!(q.counts().queued, 2);
    }

    #[test]
    fn the_first_valid_result_wins_from_any_worker_and_duplicates_are_compared() {
        let t0 = Instant::now();
        let mut q = queue(1);
        q.lease_t("a", 1, t0, t0 + S);
        q.expire(t0 + 2 * S);
        q.lease_t("b", 1, t0 + 2 * S, t0 + 3 * S);
        // a's late result (its lease expired) is accepted: the science is deterministic.
        let ev = evaluated(&q, 0);
        assert!(matches!(
            q.complete("a", 0, 7, ev.clone(), Instant::now()),
            Some(ResultOutcome::Accepted { index: 0, .. })
        ));
        assert_eq!(
            q.state(0),
            Some(&JobState::Done {
                worker: "a".into(),
                digest: 7
            })
        );
        // b's copy: identical, or not (nondeterminism, naming the first worker).
        assert!(matches!(
            q.complete("b", 0, 7, ev.clone(), Instant::now()),
            Some(ResultOutcome::Duplicate { identical: true, ref first_worker }) if first_worker == "a"
        ));
        assert!(matches!(
            q.complete("b", 0, 8, ev.clone(), Instant::now()),
            Some(ResultOutcome::Duplicate {
                identical: false,
                ..
            })
        ));
        // A later batch still compares this job's late copies.
        q.submit(vec![job(5)]);
        assert!(q.knows(0));
        assert!(matches!(
            q.complete("c", 0, 7, ev.clone(), Instant::now()),
            Some(ResultOutcome::Duplicate {
                identical: true,
                ..
            })
        ));
        assert!(
            q.complete("c", 99, 7, ev, Instant::now()).is_none(),
            "an unknown job"
        );
    }

    #[test]
    fn failures_count_only_from_the_lease_holder_and_poison_needs_two_workers() {
        let t0 = Instant::now();
        let f = |m: &str| JobFailure::new(FailureKind::Evaluation, m);
        let mut q = queue(2);
        let l = q.lease_t("a", 1, t0, t0 + S);
        assert_eq!(l[0].id, 0);
        // Not the holder, or an old attempt: ignored.
        assert_eq!(
            q.fail("b", 0, 1, f("x"), RULE, AB, Instant::now()),
            Some(FailureOutcome::Stale)
        );
        assert_eq!(
            q.fail("a", 0, 2, f("x"), RULE, AB, Instant::now()),
            Some(FailureOutcome::Stale)
        );
        assert_eq!(q.fail("a", 9, 1, f("x"), RULE, AB, Instant::now()), None);
        // The holder's failure counts and requeues; the job goes to another worker first.
        assert_eq!(
            q.fail("a", 0, 1, f("bad body"), RULE, AB, Instant::now()),
            Some(FailureOutcome::Requeued)
        );
        let l = q.lease_t("a", 1, t0, t0 + S);
        assert_eq!(
            l[0].id, 1,
            "a gets the other job, not the one that failed on it"
        );
        let l = q.lease_t("b", 1, t0, t0 + S);
        assert_eq!((l[0].id, l[0].attempt), (0, 2));
        match q.fail("b", 0, 2, f("bad body"), RULE, AB, Instant::now()) {
            Some(FailureOutcome::Poisoned { index, failure }) => {
                assert_eq!(index, 0);
                assert_eq!(failure.kind, FailureKind::Evaluation);
                assert!(
                    failure
                        .message
                        .starts_with("bad body (poison: failed 2 time(s) on 2 worker(s)"),
                    "{}",
                    failure.message
                );
                assert!(
                    failure.message.contains("attempt 1 on a")
                        && failure.message.contains("attempt 2 on b")
                );
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(q.counts().failed, 1);
        // A result arriving for a poison job changes nothing.
        let ev = evaluated(&q, 0);
        assert!(matches!(
            q.complete("c", 0, 1, ev, Instant::now()),
            Some(ResultOutcome::Duplicate { .. })
        ));
        assert_eq!(q.state(0), Some(&JobState::Failed));
    }

    #[test]
    fn a_job_that_failed_on_every_worker_there_is_gives_up_at_once() {
        let t0 = Instant::now();
        let refused = JobFailure::new(FailureKind::Evaluation, "a bad body");
        let mut q = queue(1);
        let l = q.lease("a", 1, t0, t0 + S, || vec!["a"]);
        let out = q
            .fail(
                "a",
                0,
                l[0].attempt,
                refused.clone(),
                RULE,
                &["a"],
                Instant::now(),
            )
            .unwrap();
        // Failed once: the science's own error, as a run on one machine stores it.
        assert_eq!(
            out,
            FailureOutcome::Poisoned {
                index: 0,
                failure: refused
            }
        );
        // A panic may not repeat: the only worker retries it up to the failure limit.
        let f = JobFailure::new(FailureKind::Panic, "boom");
        let mut q = queue(1);
        for attempt in 1..=3 {
            let l = q.lease("a", 1, t0, t0 + S, || vec!["a"]);
            assert_eq!(
                (l[0].id, l[0].attempt),
                (0, attempt),
                "retried on the only worker"
            );
            let out = q
                .fail("a", 0, attempt, f.clone(), RULE, &["a"], Instant::now())
                .unwrap();
            assert_eq!(matches!(out, FailureOutcome::Poisoned { .. }), attempt == 3);
        }
        assert_eq!(q.failures(0).len(), 3);
    }

    #[test]
    fn a_stall_extends_every_lease() {
        let t0 = Instant::now();
        let mut q = queue(2);
        q.lease_t("a", 2, t0, t0 + S);
        q.extend_all(t0 + 10 * S, Duration::ZERO);
        assert!(q.expire(t0 + 5 * S).is_empty());
        assert_eq!(q.expire(t0 + 11 * S).len(), 2);
    }

    #[test]
    fn a_lease_past_the_deadline_is_a_failure_its_holder_must_drop_and_three_are_poison() {
        let t0 = Instant::now();
        let mut q = queue(1);
        let deadline = 60 * S;
        for attempt in 1..=3u32 {
            // Leased at t, renewed for ever by heartbeats: only the deadline ends it.
            let t = t0 + (attempt - 1) * 2 * deadline;
            // "a" alone: it gets the job back after failing it.
            let l = q.lease("a", 1, t, t + 1000 * deadline, || vec!["a"]);
            assert_eq!(l.len(), 1, "attempt {attempt}");
            assert!(
                q.overdue(t + deadline, deadline, RULE, || owned(&["a"]))
                    .is_empty()
            );
            let late = q.overdue(t + deadline + S, deadline, RULE, || owned(&["a"]));
            assert_eq!(late.len(), 1);
            let (id, worker, outcome) = &late[0];
            assert_eq!((*id, worker.as_str()), (0, "a"));
            assert_eq!(
                matches!(outcome, FailureOutcome::Poisoned { .. }),
                attempt == 3,
                "{outcome:?}"
            );
            assert_eq!(
                q.failures(0).last().unwrap().failure.kind,
                FailureKind::Timeout
            );
            // The holder, still listing it, is told to drop it; once it stops listing it,
            // nothing more is said.
            assert_eq!(q.to_drop("a", &[0]), vec![0]);
            assert!(q.to_drop("b", &[0]).is_empty());
            assert!(q.to_drop("a", &[]).is_empty());
            assert!(q.to_drop("a", &[0]).is_empty());
        }
        assert_eq!(q.state(0), Some(&JobState::Failed));
    }

    #[test]
    fn a_drop_outlives_its_batch_until_the_holder_hears_it_or_leaves() {
        let t0 = Instant::now();
        let deadline = 60 * S;
        let mut q = queue(2);
        let l = q.lease("a", 1, t0, t0 + 1000 * deadline, || vec!["a", "b"]);
        let job = l[0].id;
        assert_eq!(
            q.overdue(t0 + deadline + S, deadline, RULE, || owned(&["a", "b"]))
                .len(),
            1
        );
        // Another worker does the job and the batch ends before a's next heartbeat: the next
        // batch is submitted, and a is still told.
        q.submit(Vec::new());
        assert_eq!(q.to_drop("a", &[job]), vec![job]);
        // A worker that says goodbye takes its drops with it.
        let mut q = queue(1);
        let job = q.lease("a", 1, t0, t0 + 1000 * deadline, || vec!["a"])[0].id;
        assert_eq!(
            q.overdue(t0 + deadline + S, deadline, RULE, || owned(&["a"]))
                .len(),
            1
        );
        q.release("a");
        assert!(q.to_drop("a", &[job]).is_empty());
    }

    #[test]
    fn the_deadline_is_20_times_the_slowest_result_never_under_10_minutes_and_a_stall_does_not_count()
     {
        let t0 = Instant::now();
        let mut q = queue(2);
        assert_eq!(q.deadline(None), 600 * S);
        assert_eq!(q.deadline(Some(5 * S)), 5 * S);
        let l = q.lease_t("a", 1, t0, t0 + 1000 * S);
        let ev = evaluated(&q, l[0].id);
        q.complete("a", l[0].id, 1, ev, t0 + 40 * S).unwrap();
        assert_eq!(q.deadline(None), 800 * S);
        // The other job, leased at t0; the coordinator was paused for 700 s at t0 + 200 s.
        q.lease_t("a", 1, t0, t0 + 1000 * S);
        q.extend_all(t0 + 903 * S, 700 * S);
        assert!(
            q.overdue(t0 + 950 * S, 800 * S, RULE, || owned(AB))
                .is_empty()
        );
        assert_eq!(q.oldest_lease(t0 + 950 * S), 250 * S);
        // Its holder says the result is on its way (a report held up by the network): no
        // deadline applies any more.
        let mut late = queue(2);
        late.lease_t("a", 1, t0, t0 + 1000 * S);
        late.lease_t("b", 1, t0, t0 + 1000 * S);
        late.delivering("a", &[0]);
        late.delivering("a", &[1]); // Not its lease: ignored.
        let overdue = late.overdue(t0 + 1501 * S, 800 * S, RULE, || owned(AB));
        assert_eq!(overdue.iter().map(|o| o.0).collect::<Vec<_>>(), vec![1]);
        assert_eq!(
            q.overdue(t0 + 1501 * S, 800 * S, RULE, || owned(AB)).len(),
            1
        );
    }

    #[test]
    fn a_job_that_loses_three_workers_is_poison_and_a_worker_that_returns_takes_its_crash_back() {
        let t0 = Instant::now();
        let mut q = queue(1);
        for (i, w) in ["a", "b"].into_iter().enumerate() {
            assert_eq!(q.lease(w, 1, t0, t0 + S, Vec::<&str>::new).len(), 1, "{w}");
            let lost = q.lost(w, RULE, &[], t0);
            assert_eq!(lost, vec![(0, FailureOutcome::Requeued)], "{w}");
            assert_eq!(q.failures(0).len(), i + 1);
        }
        assert_eq!(q.failures(0)[1].failure.kind, FailureKind::Crash);
        // "b" was partitioned, not crashed: it registered again; its crash is taken back.
        assert_eq!(q.forgive("b"), 1);
        assert_eq!(q.failures(0).len(), 1);
        for w in ["b", "c"] {
            q.lease(w, 1, t0, t0 + S, Vec::<&str>::new);
            let lost = q.lost(w, RULE, &[], t0);
            match &lost[0].1 {
                FailureOutcome::Requeued => assert_eq!(w, "b"),
                FailureOutcome::Poisoned { failure, .. } => {
                    assert_eq!(w, "c");
                    assert_eq!(failure.kind, FailureKind::Crash);
                    assert!(
                        failure
                            .message
                            .contains("every worker that held it was lost (3 of them"),
                        "{failure}"
                    );
                }
                other => panic!("{other:?}"),
            }
        }
        assert_eq!(q.state(0), Some(&JobState::Failed));
    }

    #[test]
    fn a_job_failed_by_one_remote_worker_alone_waits_for_another_before_it_is_given_up() {
        let t0 = Instant::now();
        let rule = PoisonRule {
            wait: 120 * S,
            ..RULE
        };
        let refused = JobFailure::new(FailureKind::InvalidJob, "cannot decode");
        let mut q = queue(1);
        let l = q.lease("a", 1, t0, t0 + S, || vec!["a"]);
        // Alone, and a deterministic refusal: today's rule would give it up at once.
        assert_eq!(
            q.fail("a", 0, l[0].attempt, refused.clone(), rule, &["a"], t0),
            Some(FailureOutcome::Requeued)
        );
        // It waits: not back to "a" before the wait is over ...
        assert!(
            q.lease("a", 1, t0 + 60 * S, t0 + 61 * S, || vec!["a"])
                .is_empty()
        );
        // ... but another worker that joins meanwhile gets it. If that one is lost (a
        // partition), the job still waits: a lost worker is no evidence against it.
        let l = q.lease("c", 1, t0 + 30 * S, t0 + 31 * S, || vec!["a", "c"]);
        assert_eq!(l.len(), 1);
        assert_eq!(
            q.lost("c", rule, &["a"], t0 + 40 * S),
            vec![(0, FailureOutcome::Requeued)]
        );
        // And it succeeds on the next one.
        let l = q.lease("b", 1, t0 + 60 * S, t0 + 61 * S, || vec!["a", "b"]);
        assert_eq!(l.len(), 1);
        let ev = evaluated(&q, 0);
        assert!(matches!(
            q.complete("b", 0, 1, ev, t0 + 70 * S),
            Some(ResultOutcome::Accepted { .. })
        ));
        // Nobody joins: after the wait the same worker tries again, and then it is given up.
        let mut q = queue(1);
        let l = q.lease("a", 1, t0, t0 + S, || vec!["a"]);
        q.fail("a", 0, l[0].attempt, refused.clone(), rule, &["a"], t0);
        let l = q.lease("a", 1, t0 + 121 * S, t0 + 122 * S, || vec!["a"]);
        assert_eq!(l.len(), 1);
        assert!(matches!(
            q.fail(
                "a",
                0,
                l[0].attempt,
                refused.clone(),
                rule,
                &["a"],
                t0 + 122 * S
            ),
            Some(FailureOutcome::Poisoned { .. })
        ));
        // The coordinator's own threads are this build's: no wait for them.
        let mut q = queue(1);
        let local = super::super::queue::LOCAL_WORKER;
        let l = q.lease(local, 1, t0, t0 + S, || vec![local]);
        assert!(matches!(
            q.fail(local, 0, l[0].attempt, refused, rule, &[local], t0),
            Some(FailureOutcome::Poisoned { .. })
        ));
    }

    impl JobQueue {
        /// The per-worker index equals what a scan of the batch finds.
        fn check_index(&self) {
            let mut scanned: HashMap<WorkerId, BTreeSet<JobId>> = HashMap::new();
            for (id, e) in &self.entries {
                if let JobState::Running { worker, .. } = &e.state {
                    scanned.entry(worker.clone()).or_default().insert(*id);
                }
            }
            assert_eq!(scanned, self.held);
        }
    }

    #[test]
    fn the_index_of_held_leases_follows_every_transition() {
        // A seeded walk through every operation that moves a job in or out of `Running`.
        let t0 = Instant::now();
        let workers = ["a", "b", "c"];
        let f = JobFailure::new(FailureKind::Panic, "crash");
        let mut q = queue(24);
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = |n: u64| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x % n
        };
        let mut leased: Vec<(String, Lease)> = Vec::new();
        let mut kinds = [0usize; 7];
        for step in 0..3000u64 {
            let now = t0 + Duration::from_millis(step * 10);
            let w = workers[next(3) as usize];
            let kind = next(7) as usize;
            kinds[kind] += 1;
            match kind {
                0 | 1 => {
                    let n = 1 + next(4) as usize;
                    for l in q.lease_t(w, n, now, now + S) {
                        leased.push((w.to_string(), l));
                    }
                }
                2 => {
                    let listed: Vec<JobId> = leased
                        .iter()
                        .filter(|(h, l)| h == w && l.id % 3 != step % 3)
                        .map(|(_, l)| l.id)
                        .collect();
                    q.renew(w, &listed, now, now + S, Duration::from_millis(30));
                }
                3 => {
                    q.expire(now);
                }
                4 => {
                    q.release(w);
                }
                5 if !leased.is_empty() => {
                    let (h, l) = leased.swap_remove(next(leased.len() as u64) as usize);
                    let ev = evaluated(&q, l.id);
                    q.complete(&h, l.id, step, ev, Instant::now());
                }
                6 if !leased.is_empty() => {
                    let (h, l) = leased.swap_remove(next(leased.len() as u64) as usize);
                    q.fail(&h, l.id, l.attempt, f.clone(), RULE, AB, Instant::now());
                }
                _ => {}
            }
            q.check_index();
            if q.counts().queued + q.counts().running == 0 {
                q = queue(24);
                leased.clear();
            }
        }
        assert!(
            kinds.iter().all(|&k| k > 300),
            "every operation ran: {kinds:?}"
        );
    }
}
