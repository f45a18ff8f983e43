//! Idle evaluation threads lent to the jobs that are running. A machine with `total`
//! evaluation threads runs one job per thread while there are jobs enough; when there are
//! fewer (the end of a generation, a single robot learning, 25 offspring on a 64-core
//! machine) the idle threads would wait. Here a running job borrows them for each RevDE
//! batch: the batch's episodes are independent, so they run on the job's own thread and on
//! every idle one, and come back in candidate order ([`EpisodeRunner`]): the result is the
//! same bits however many threads ran it.
//!
//! The pool only counts: a job marks its thread busy while it runs ([`SpareThreads::job`]),
//! and a batch takes threads nobody marked, for as long as the batch lasts (a few episodes,
//! seconds at most), starting scoped threads for them. It takes its share, not all: the idle
//! threads divided among the running jobs, rounded up, so that 25 jobs on 64 threads each get
//! about two helpers rather than the first batch taking all 39. A job that arrives while its
//! thread is lent is not kept waiting: it starts at once, and until the lending batch ends the
//! machine runs more threads than it has slots (at most `total - 1` more, when every idle
//! thread was lent and as many jobs arrive; in a container at its CPU quota that is a few
//! seconds of throttling). The CPU time of the borrowed threads is added to the job's
//! ([`JobThreads::helper_cpu_seconds`]), so the compute table still sums what a job cost.
//!
//! The worker's slots share one pool, and so do the coordinator's local threads (which are
//! the worker's slots in all but the network); `coevo eval --learn` runs its one job on a
//! pool of its own.

use crate::thread_cpu_seconds;
use coevo_common::evaluate::EpisodeRunner;
use coevo_common::simulate::Episode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

/// The evaluation threads of one machine (or one process), and how many are busy.
#[derive(Debug)]
pub struct SpareThreads {
    total: usize,
    /// Threads running a job or lent to one.
    busy: AtomicUsize,
    /// Jobs running.
    jobs: AtomicUsize,
}

impl SpareThreads {
    /// A pool of `total` threads (0 or 1: nothing is ever lent).
    pub fn new(total: usize) -> Arc<SpareThreads> {
        Arc::new(SpareThreads {
            total,
            busy: AtomicUsize::new(0),
            jobs: AtomicUsize::new(0),
        })
    }

    /// Marks one thread busy with a job, for as long as the returned runner lives; the job
    /// runs its batches on it.
    pub fn job(self: &Arc<Self>) -> JobThreads {
        self.jobs.fetch_add(1, Ordering::SeqCst);
        self.busy.fetch_add(1, Ordering::SeqCst);
        JobThreads {
            pool: self.clone(),
            helper_cpu_seconds: Mutex::new(0.0),
        }
    }

    /// Threads busy now (jobs and lent threads).
    pub fn busy(&self) -> usize {
        self.busy.load(Ordering::SeqCst)
    }

    /// Takes up to `want` idle threads, at most one job's share of the threads no job runs
    /// on; returns how many it took.
    fn borrow(&self, want: usize) -> usize {
        let jobs = self.jobs.load(Ordering::SeqCst).max(1);
        let share = self.total.saturating_sub(jobs).div_ceil(jobs);
        let mut busy = self.busy.load(Ordering::SeqCst);
        loop {
            let take = want.min(share).min(self.total.saturating_sub(busy));
            if take == 0 {
                return 0;
            }
            match self.busy.compare_exchange_weak(
                busy,
                busy + take,
                Ordering::SeqCst,
                Ordering::SeqCst,
            ) {
                Ok(_) => return take,
                Err(now) => busy = now,
            }
        }
    }

    fn give_back(&self, n: usize) {
        self.busy.fetch_sub(n, Ordering::SeqCst);
    }
}

/// One running job's share of the pool: its own thread, and whatever is idle at each batch.
#[derive(Debug)]
pub struct JobThreads {
    pool: Arc<SpareThreads>,
    helper_cpu_seconds: Mutex<f64>,
}

impl JobThreads {
    /// The CPU seconds the borrowed threads spent on this job so far (the job's own thread
    /// is the caller's to time).
    pub fn helper_cpu_seconds(&self) -> f64 {
        *self
            .helper_cpu_seconds
            .lock()
            .unwrap_or_else(|p| p.into_inner())
    }
}

impl Drop for JobThreads {
    fn drop(&mut self) {
        self.pool.give_back(1);
        self.pool.jobs.fetch_sub(1, Ordering::SeqCst);
    }
}

/// Gives borrowed threads back even when an episode panics.
struct Borrowed<'a>(&'a SpareThreads, usize);

impl Borrowed<'_> {
    /// Gives `n` of them back now.
    fn give_back(&mut self, n: usize) {
        let n = n.min(self.1);
        self.0.give_back(n);
        self.1 -= n;
    }
}

impl Drop for Borrowed<'_> {
    fn drop(&mut self) {
        self.0.give_back(self.1);
    }
}

/// Warns once per process that threads cannot be started.
static SPAWN_WARNED: std::sync::Once = std::sync::Once::new();

impl EpisodeRunner for JobThreads {
    fn run_all(&self, n: usize, run: &(dyn Fn(usize) -> Episode + Sync)) -> Vec<Episode> {
        let mut borrowed = Borrowed(&self.pool, self.pool.borrow(n.saturating_sub(1)));
        if borrowed.1 == 0 {
            return (0..n).map(run).collect();
        }
        // Every thread takes the next episode not yet taken, so a slow body does not hold
        // the others back; each episode is stored at its index. A panic anywhere stops the
        // others after their current episode (`next` jumps to the end).
        let next = AtomicUsize::new(0);
        let episodes: Vec<OnceLock<Episode>> = (0..n).map(|_| OnceLock::new()).collect();
        let work = || {
            let done = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n {
                        break;
                    }
                    // Each index is taken once, so the cell is empty.
                    let _ = episodes[i].set(run(i));
                }
            }));
            if done.is_err() {
                next.store(n, Ordering::Relaxed);
            }
            done
        };
        let mut panic = None;
        std::thread::scope(|scope| {
            let helpers: Vec<_> = (0..borrowed.1)
                .map_while(|k| {
                    std::thread::Builder::new()
                        .name(format!("coevo-lent-{k}"))
                        .spawn_scoped(scope, || {
                            let start = thread_cpu_seconds();
                            work().map(|()| thread_cpu_seconds() - start)
                        })
                        // No thread to be had (a process limit): the others do its share.
                        .inspect_err(|e| {
                            SPAWN_WARNED.call_once(|| {
                                tracing::warn!(error = %e, "cannot start a lent thread");
                            });
                        })
                        .ok()
                })
                .collect();
            // Those that could not start are not busy.
            borrowed.give_back(borrowed.1 - helpers.len());
            if let Err(p) = work() {
                panic = Some(p);
            }
            let mut cpu = self
                .helper_cpu_seconds
                .lock()
                .unwrap_or_else(|p| p.into_inner());
            for helper in helpers {
                match helper.join() {
                    Ok(Ok(seconds)) => *cpu += seconds,
                    Ok(Err(p)) | Err(p) => {
                        panic.get_or_insert(p);
                    }
                }
            }
        });
        if let Some(p) = panic {
            // As if the job's own thread had panicked: the caller turns it into a failure.
            std::panic::resume_unwind(p);
        }
        episodes
            .into_iter()
            .map(|e| e.into_inner().expect("every index below n was run"))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;
    use std::thread::ThreadId;

    fn episode(i: usize) -> Episode {
        Episode {
            samples: Vec::new(),
            fitness: i as f64,
            steps: i as u64,
            invalid: false,
            sanity: None,
            targets: Vec::new(),
        }
    }

    /// Waits (5 s at most, then fails) until `done()`.
    fn wait_until(what: &str, done: impl Fn() -> bool) {
        let start = std::time::Instant::now();
        while !done() {
            assert!(
                start.elapsed() < std::time::Duration::from_secs(5),
                "waited 5 s for {what}"
            );
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }

    /// Runs a batch of `n` on `runner`; returns how many threads ran it and the most threads
    /// the pool counted busy meanwhile. Each episode waits (up to 5 s) until `expect` threads
    /// have been seen, so that every thread that should take a share does, however slowly
    /// threads start on a busy machine.
    fn threads_used(
        pool: &SpareThreads,
        runner: &JobThreads,
        n: usize,
        expect: usize,
    ) -> (usize, usize) {
        let seen = Mutex::new(HashSet::<ThreadId>::new());
        let most_busy = AtomicUsize::new(0);
        let out = runner.run_all(n, &|i| {
            seen.lock().unwrap().insert(std::thread::current().id());
            most_busy.fetch_max(pool.busy(), Ordering::SeqCst);
            let start = std::time::Instant::now();
            while seen.lock().unwrap().len() < expect
                && start.elapsed() < std::time::Duration::from_secs(5)
            {
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            episode(i)
        });
        let fitness: Vec<f64> = out.iter().map(|e| e.fitness).collect();
        assert_eq!(fitness, (0..n).map(|i| i as f64).collect::<Vec<_>>());
        (seen.into_inner().unwrap().len(), most_busy.into_inner())
    }

    #[test]
    fn a_lone_job_borrows_every_idle_thread_and_gives_them_back() {
        let pool = SpareThreads::new(4);
        let job = pool.job();
        assert_eq!(pool.busy(), 1);
        assert_eq!(threads_used(&pool, &job, 12, 4), (4, 4));
        assert_eq!(pool.busy(), 1, "the lent threads are back after the batch");
        // A batch of 2 takes one helper, not three.
        assert_eq!(threads_used(&pool, &job, 2, 2), (2, 2));
        // A batch of 1 takes none.
        assert_eq!(threads_used(&pool, &job, 1, 1), (1, 1));
        drop(job);
        assert_eq!(pool.busy(), 0);
    }

    #[test]
    fn busy_threads_are_not_lent() {
        let pool = SpareThreads::new(2);
        let a = pool.job();
        let b = pool.job();
        assert_eq!(
            threads_used(&pool, &a, 10, 1),
            (1, 2),
            "both threads run jobs: nothing to lend"
        );
        drop(b);
        assert_eq!(threads_used(&pool, &a, 10, 2), (2, 2));
        // One thread: never lends.
        let one = SpareThreads::new(1);
        assert_eq!(threads_used(&one, &one.job(), 10, 1), (1, 1));
    }

    #[test]
    fn a_job_takes_its_share_of_the_idle_threads_not_all() {
        // 6 threads, 2 jobs: 4 idle, 2 for each.
        let pool = SpareThreads::new(6);
        let a = pool.job();
        let b = pool.job();
        assert_eq!(threads_used(&pool, &a, 30, 3), (3, 4));
        drop(b);
        // Alone now: all 5 idle threads.
        assert_eq!(threads_used(&pool, &a, 30, 6), (6, 6));
    }

    #[test]
    fn a_job_arriving_while_threads_are_lent_starts_and_the_count_stays_right() {
        let pool = SpareThreads::new(2);
        let a = pool.job();
        let release = std::sync::atomic::AtomicBool::new(false);
        std::thread::scope(|s| {
            let batch = s.spawn(|| {
                a.run_all(4, &|i| {
                    wait_until("the release", || release.load(Ordering::SeqCst));
                    episode(i)
                })
            });
            wait_until("the batch to hold both threads", || pool.busy() == 2);
            // Both threads are a's: another job starts all the same (one thread too many).
            let b = pool.job();
            assert_eq!(pool.busy(), 3);
            drop(b);
            release.store(true, Ordering::SeqCst);
            assert_eq!(batch.join().unwrap().len(), 4);
        });
        assert_eq!(pool.busy(), 1);
    }

    #[test]
    fn a_panicking_episode_panics_the_job_and_gives_the_threads_back() {
        let pool = SpareThreads::new(3);
        let job = pool.job();
        let caught = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            job.run_all(9, &|i| {
                std::thread::sleep(std::time::Duration::from_millis(5));
                assert!(i != 4, "episode 4 breaks");
                episode(i)
            })
        }));
        let what = caught.expect_err("the panic reaches the job");
        let text = crate::panic_message(&*what);
        assert!(text.contains("episode 4 breaks"), "{text}");
        assert_eq!(pool.busy(), 1);
    }

    /// A real job (the first random genotype of seed 3 with two hinges or more, 5-s
    /// episodes, one RevDE iteration: batches of 10 and 30) learned on a pool of 3 gives the
    /// result of one thread, every field, bit for bit.
    #[test]
    fn a_job_on_lent_threads_gives_the_same_result() {
        use coevo_common::config::EvalConfig;
        use coevo_common::develop::{QueryMechanism, develop};
        use coevo_common::evaluate::{Job, evaluate, evaluate_with};
        use coevo_common::genotype::BodyGenotype;
        use coevo_common::genotype::brain::BrainGenotype;
        use coevo_common::genotype::cppn::{CppnMutationConfig, InnovationTracker};
        use coevo_common::rng::{Purpose, Seed, StreamId, stream};
        let mut config = EvalConfig::default();
        config.task.sim_seconds = 5.0;
        config.learning.iterations = 1;
        let mut tracker = InnovationTracker::new();
        let job = (0..)
            .map(|individual| {
                let id = |purpose| StreamId {
                    purpose,
                    generation: 0,
                    individual,
                };
                Job {
                    body: BodyGenotype::random(
                        &mut tracker,
                        &CppnMutationConfig::default(),
                        &mut stream(Seed(3), id(Purpose::InitialBody)),
                    ),
                    brain: BrainGenotype::random(&mut stream(Seed(3), id(Purpose::InitialBrain))),
                    query: QueryMechanism::Bfs,
                    config: config.clone(),
                    seed: 99,
                    learn: true,
                }
            })
            .find(|job| {
                let tree = develop(&job.body, job.query, &job.config.develop);
                coevo_common::measures::measure(&tree, 10).unwrap().h >= 2
            })
            .unwrap();
        let alone = evaluate(&job).unwrap();
        let pool = SpareThreads::new(3);
        let threads = pool.job();
        let lent = evaluate_with(&job, &threads).unwrap();
        assert_eq!(lent, alone);
        assert_eq!(lent.simulations, 40);
        assert!(threads.helper_cpu_seconds() > 0.0, "threads were lent");
    }

    #[test]
    fn helper_cpu_time_is_counted() {
        let pool = SpareThreads::new(2);
        let job = pool.job();
        let seen = Mutex::new(HashSet::<ThreadId>::new());
        job.run_all(2, &|i| {
            seen.lock().unwrap().insert(std::thread::current().id());
            // Both threads take one episode each.
            wait_until("both threads", || seen.lock().unwrap().len() == 2);
            // Burn a fixed amount of CPU (not of wall time, which a busy machine stretches).
            let mut x = 1u64;
            for _ in 0..50_000_000u64 {
                x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
            }
            std::hint::black_box(x);
            episode(i)
        });
        let helper = job.helper_cpu_seconds();
        // 50 million dependent multiply-adds take well over 10 ms on any machine.
        assert!(
            helper > 0.01,
            "the helper burnt CPU for one episode: {helper} s"
        );
        assert!(helper < 60.0, "{helper} s");
    }
}
