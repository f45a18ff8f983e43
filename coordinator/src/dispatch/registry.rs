//! The worker registry: who is connected, with how many slots, when each was last heard
//! from, whether it drains, what it completed. Pure state with time passed in; the reaper in
//! [`super::Dispatch::reap`] decides with it who is lost.

use super::queue::WorkerId;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// The name of the coordinator's own evaluation threads (never reaped, never heartbeats).
pub const LOCAL_WORKER: &str = "local";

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
}

impl WorkerRegistry {
    /// An empty registry whose ids start with `w<prefix>-` (the coordinator process's epoch,
    /// so ids of successive processes differ).
    pub fn new(prefix: u64) -> WorkerRegistry {
        WorkerRegistry {
            workers: BTreeMap::new(),
            prefix,
            next: 0,
            instances: std::collections::HashMap::new(),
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
        let completed = self.workers.get(&id).map_or(0, |w| w.completed);
        self.workers.insert(
            id.clone(),
            WorkerEntry {
                name: name.to_string(),
                slots,
                last_seen: now,
                draining: false,
                completed,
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

    /// Removes `id`.
    pub fn remove(&mut self, id: &str) -> Option<WorkerEntry> {
        self.workers.remove(id)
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
        let (a, _) = r.register("alpha", 2, "alpha/10/1", t0);
        let (b, _) = r.register("beta", 1, "", t0);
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
        r.remove(&a);
        assert_eq!(r.register("alpha", 2, "alpha/10/1", t0), (a.clone(), true));
        assert_eq!(
            r.register("alpha", 2, "alpha/11/2", t0),
            ("w7-3".to_string(), false)
        );
        assert!(!r.register("beta", 1, "", t0).1);
    }
}
