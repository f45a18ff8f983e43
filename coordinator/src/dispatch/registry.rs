//! The worker registry: who is connected, with how many slots, when each was last heard
//! from, whether it drains, what it completed, whether it stays after the study (`--stay`);
//! and who was lost without saying goodbye (they may come back). Pure state with time passed
//! in; the reaper in [`super::Dispatch::reap`] decides with it who is lost.

use super::queue::{LOCAL_WORKER, WorkerId};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// One registered worker.
#[derive(Debug, Clone, PartialEq)]
pub struct WorkerEntry {
    /// Its name (host name or `--name`), for people.
    pub name: String,
    /// Its evaluation slots.
    pub slots: u32,
    /// When it was last heard from.
    pub last_seen: Instant,
    /// Whether it drains (no new leases).
    pub draining: bool,
    /// Results it delivered that were accepted.
    pub completed: u64,
    /// The process it names itself by (empty: none).
    pub instance: String,
    /// It stays when the study is complete (`--stay`): a finished study does not wait for
    /// its goodbye.
    pub stays: bool,
}

/// A worker as the progress display shows it.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct WorkerSummary {
    /// Its id.
    pub id: WorkerId,
    /// Its name.
    pub name: String,
    /// Its evaluation slots.
    pub slots: u32,
    /// Results it delivered that were accepted.
    pub completed: u64,
}

/// The registered workers.
#[derive(Debug, Default)]
pub struct WorkerRegistry {
    workers: BTreeMap<WorkerId, WorkerEntry>,
    prefix: u64,
    next: u64,
    /// The id each worker process was given (by the instance it names itself by), so that a
    /// process that registers again (it was thought lost, or the coordinator forgot it) is
    /// the same worker: the poison rule counts processes, not registrations.
    instances: std::collections::HashMap<String, WorkerId>,
    /// Workers lost without a goodbye (silent past the lease timeout), with when and their
    /// instance: they may come back, and a finished study waits a while for them to hear
    /// that it is. Forgotten after [`FORGET_LOST`], with their instance.
    lost: BTreeMap<WorkerId, LostWorker>,
}

/// A worker lost without a goodbye.
#[derive(Debug, Clone)]
struct LostWorker {
    at: Instant,
    name: String,
    instance: String,
    /// A new process registered under its name (its host or pod, restarted): not waited for
    /// any more, though its instance is kept (should it come back after all, it is the same
    /// worker for the poison rule).
    replaced: bool,
}

/// How long a worker lost without a goodbye is remembered (its instance, so that the same
/// process coming back gets its id back; its place among the workers a finished study waits
/// for). A process cut off for longer is, for the poison rule, a new worker; the map of
/// instances stays as small as the workers of the last hour.
pub const FORGET_LOST: Duration = Duration::from_secs(3600);

/// A worker lost this recently may still come back to hear that the study is complete: a
/// worker leaves by itself once its coordinator has been unreachable for
/// `--coordinator-gone-secs`, 600 s by default.
pub const MAY_RETURN: Duration = Duration::from_secs(600);

impl WorkerRegistry {
    /// An empty registry whose ids start with `w<prefix>-` (the coordinator process's epoch,
    /// so ids of successive processes differ).
    pub fn new(prefix: u64) -> WorkerRegistry {
        WorkerRegistry {
            workers: BTreeMap::new(),
            prefix,
            next: 0,
            instances: std::collections::HashMap::new(),
            lost: BTreeMap::new(),
        }
    }

    /// Registers a worker: under a new id, or, for an `instance` registered before, under
    /// the id it had (returned with `true`). An empty instance (a worker that does not name
    /// one) always gets a new id.
    pub fn register(
        &mut self,
        name: &str,
        slots: u32,
        instance: &str,
        stays: bool,
        now: Instant,
    ) -> (WorkerId, bool) {
        let known = (!instance.is_empty())
            .then(|| self.instances.get(instance).cloned())
            .flatten();
        let again = known.is_some();
        let id = known.unwrap_or_else(|| {
            self.next += 1;
            format!("w{}-{}", self.prefix, self.next)
        });
        if !instance.is_empty() {
            self.instances.insert(instance.to_string(), id.clone());
        }
        // Not lost any more; and a new process under the name of a lost one (the same host
        // or pod, restarted) replaces it: the lost one is not waited for.
        self.lost.remove(&id);
        if !again {
            for lost in self.lost.values_mut().filter(|l| l.name == name) {
                lost.replaced = true;
            }
        }
        let completed = self.workers.get(&id).map_or(0, |w| w.completed);
        self.workers.insert(
            id.clone(),
            WorkerEntry {
                name: name.to_string(),
                slots,
                last_seen: now,
                draining: false,
                completed,
                instance: instance.to_string(),
                stays,
            },
        );
        (id, again)
    }

    /// Registers the coordinator's own threads.
    pub fn register_local(&mut self, slots: u32, now: Instant) {
        self.workers.insert(
            LOCAL_WORKER.to_string(),
            WorkerEntry {
                name: LOCAL_WORKER.to_string(),
                slots,
                last_seen: now,
                draining: false,
                completed: 0,
                instance: String::new(),
                stays: false,
            },
        );
    }

    /// Whether `id` is registered.
    pub fn contains(&self, id: &str) -> bool {
        self.workers.contains_key(id)
    }

    /// The worker `id`.
    pub fn get(&self, id: &str) -> Option<&WorkerEntry> {
        self.workers.get(id)
    }

    /// Heard from `id` (None: unknown).
    pub fn touch(&mut self, id: &str, now: Instant) -> Option<&mut WorkerEntry> {
        let w = self.workers.get_mut(id)?;
        w.last_seen = w.last_seen.max(now);
        Some(w)
    }

    /// A name for logs: the worker's name and id, or the id alone when it is unknown.
    pub fn describe(&self, id: &str) -> String {
        match self.workers.get(id) {
            Some(w) if w.name != id => format!("{} ({id})", w.name),
            _ => id.to_string(),
        }
    }

    /// `id` said goodbye: it is forgotten, with its instance (a process that deregistered
    /// does not come back under it), whether it was connected or thought lost (a worker reaped
    /// during a partition that drains afterwards). Whether it was known.
    pub fn remove(&mut self, id: &str) -> bool {
        if let Some(w) = self.workers.remove(id) {
            self.forget_instance(&w.instance, id);
            return true;
        }
        match self.lost.remove(id) {
            Some(lost) => {
                self.forget_instance(&lost.instance, id);
                true
            }
            None => false,
        }
    }

    /// `id` went silent at `now`: it is remembered as lost (see [`FORGET_LOST`]).
    pub fn lose(&mut self, id: &str, now: Instant) -> Option<WorkerEntry> {
        let w = self.workers.remove(id)?;
        self.lost.insert(
            id.to_string(),
            LostWorker {
                at: now,
                name: w.name.clone(),
                instance: w.instance.clone(),
                replaced: false,
            },
        );
        Some(w)
    }

    fn forget_instance(&mut self, instance: &str, id: &str) {
        if !instance.is_empty() && self.instances.get(instance).is_some_and(|i| i == id) {
            self.instances.remove(instance);
        }
    }

    /// Forgets the workers lost more than [`FORGET_LOST`] before `now`, and their instances.
    pub fn prune(&mut self, now: Instant) {
        let old: Vec<(WorkerId, String)> = self
            .lost
            .iter()
            .filter(|(_, lost)| now.saturating_duration_since(lost.at) > FORGET_LOST)
            .map(|(id, lost)| (id.clone(), lost.instance.clone()))
            .collect();
        for (id, instance) in old {
            self.lost.remove(&id);
            self.forget_instance(&instance, &id);
        }
    }

    /// How many instances are remembered (for tests: the map stays bounded).
    pub fn instances_known(&self) -> usize {
        self.instances.len()
    }

    /// The remote workers a finished study still waits for at `now`: every connected one
    /// that does not stay (`--stay`) until it says goodbye (a worker that heard the end says
    /// it at once; one whose answers are lost keeps calling and is told again), and every one
    /// lost without a goodbye within [`MAY_RETURN`] and not replaced by a new process of
    /// its name.
    pub fn awaited(&self, now: Instant) -> Vec<WorkerId> {
        let connected = self
            .workers
            .iter()
            .filter(|(id, w)| id.as_str() != LOCAL_WORKER && !w.stays);
        let lost = self.lost.iter().filter(|(_, lost)| {
            !lost.replaced && now.saturating_duration_since(lost.at) <= MAY_RETURN
        });
        connected
            .map(|(id, _)| id.clone())
            .chain(lost.map(|(id, _)| id.clone()))
            .collect()
    }

    /// The remote workers not heard from for longer than `timeout` at `now`.
    pub fn silent(&self, now: Instant, timeout: Duration) -> Vec<WorkerId> {
        self.workers
            .iter()
            .filter(|(id, w)| {
                id.as_str() != LOCAL_WORKER && now.saturating_duration_since(w.last_seen) > timeout
            })
            .map(|(id, _)| id.clone())
            .collect()
    }

    /// Counts every worker as heard from at `now` (after the coordinator stalled, nobody
    /// could reach it).
    pub fn grace(&mut self, now: Instant) {
        for w in self.workers.values_mut() {
            w.last_seen = w.last_seen.max(now);
        }
    }

    /// The remote workers, by id.
    pub fn summaries(&self) -> Vec<WorkerSummary> {
        self.workers
            .iter()
            .filter(|(id, _)| id.as_str() != LOCAL_WORKER)
            .map(|(id, w)| WorkerSummary {
                id: id.clone(),
                name: w.name.clone(),
                slots: w.slots,
                completed: w.completed,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: Duration = Duration::from_secs(1);

    #[test]
    fn silent_workers_are_found_and_a_stall_forgives_them() {
        let t0 = Instant::now();
        let mut r = WorkerRegistry::new(7);
        r.register_local(2, t0);
        let (a, _) = r.register("alpha", 2, "alpha/10/1", false, t0);
        let (b, _) = r.register("beta", 1, "", false, t0);
        assert_eq!((a.as_str(), b.as_str()), ("w7-1", "w7-2"));
        r.touch(&b, t0 + 2 * S);
        // The local threads never go silent.
        assert_eq!(r.silent(t0 + 4 * S, 3 * S), vec![a.clone()]);
        // The coordinator was paused: nobody is silent right after it.
        r.grace(t0 + 10 * S);
        assert!(r.silent(t0 + 11 * S, 3 * S).is_empty());
        assert_eq!(r.summaries().len(), 2);
        assert_eq!(r.describe(&a), "alpha (w7-1)");
        assert_eq!(r.describe("w9-9"), "w9-9");
        // The same process registering again is the same worker; another process is not.
        r.lose(&a, t0);
        assert_eq!(
            r.register("alpha", 2, "alpha/10/1", false, t0),
            (a.clone(), true)
        );
        assert_eq!(
            r.register("alpha", 2, "alpha/11/2", false, t0),
            ("w7-3".to_string(), false)
        );
        assert!(!r.register("beta", 1, "", false, t0).1);
    }

    #[test]
    fn a_goodbye_forgets_the_instance_and_the_lost_are_forgotten_after_an_hour() {
        let t0 = Instant::now();
        let mut r = WorkerRegistry::new(1);
        let (a, _) = r.register("a", 1, "a/1/1", false, t0);
        let (b, _) = r.register("b", 1, "b/1/1", false, t0);
        assert_eq!(r.instances_known(), 2);
        // A goodbye: the same instance later is a new worker.
        r.remove(&a);
        assert_eq!(r.instances_known(), 1);
        assert_eq!(r.register("a", 1, "a/1/1", false, t0).0, "w1-3");
        // Lost: remembered for an hour, then forgotten with its instance.
        r.lose(&b, t0);
        r.prune(t0 + FORGET_LOST);
        assert_eq!(r.instances_known(), 2);
        r.prune(t0 + FORGET_LOST + S);
        assert_eq!(r.instances_known(), 1);
        assert_eq!(
            r.register("b", 1, "b/1/1", false, t0 + FORGET_LOST + S).0,
            "w1-4"
        );
        // Thousands of workers lost over a long study leave nothing behind.
        for i in 0..5000 {
            let (id, _) = r.register(&format!("x{i}"), 1, &format!("x/{i}/1"), false, t0);
            r.lose(&id, t0);
        }
        assert_eq!(r.instances_known(), 5002);
        r.prune(t0 + 2 * FORGET_LOST);
        assert_eq!(r.instances_known(), 2);
    }

    #[test]
    fn a_finished_study_waits_for_who_has_not_said_goodbye_and_for_the_recently_lost() {
        let t0 = Instant::now();
        let mut r = WorkerRegistry::new(1);
        r.register_local(2, t0);
        let (a, _) = r.register("a", 1, "a/1/1", false, t0);
        let (b, _) = r.register("b", 1, "b/1/1", false, t0);
        let (c, _) = r.register("c", 1, "c/1/1", false, t0);
        let (stays, _) = r.register("s", 1, "s/1/1", true, t0);
        // The local threads and a worker that stays (--stay) are never waited for.
        assert_eq!(r.awaited(t0), vec![a.clone(), b.clone(), c.clone()]);
        assert!(r.contains(&stays));
        // a says goodbye; c is lost (it may be cut off and come back).
        assert!(r.remove(&a));
        r.lose(&c, t0);
        assert_eq!(r.awaited(t0 + S), vec![b.clone(), c.clone()]);
        // b, reaped during a partition, drains afterwards: its goodbye counts.
        r.lose(&b, t0 + S);
        assert!(r.remove(&b));
        assert!(!r.remove(&b));
        assert_eq!(r.awaited(t0 + S), vec![c.clone()]);
        // A worker lost long ago has left by itself: nobody is waited for.
        assert!(r.awaited(t0 + MAY_RETURN + S).is_empty());
        // A new process under c's name (its host, restarted) replaces it: the new one is
        // waited for, c no more; but c's instance is kept, so that c coming back after all
        // is still c (its crashes taken back), not a new worker.
        let (e, again) = r.register("c", 1, "c/2/9", false, t0 + 2 * S);
        assert!(!again);
        assert_eq!(r.awaited(t0 + 2 * S), vec![e]);
        assert_eq!(r.register("c", 1, "c/1/1", false, t0 + 3 * S), (c, true));
    }
}
