//! How many evaluation slots a worker runs when `--threads` is not given: its cgroup's CPU
//! quota (cgroup v2 `cpu.max` of its own cgroup or an ancestor, or cgroup v1
//! `cpu.cfs_quota_us` / `cpu.cfs_period_us`), rounded up, never more than the cores it may
//! run on (the affinity mask, which is how SLURM's cpusets confine a job); the core count when
//! there is no quota.
//! A Kubernetes pod with `limits.cpu: 4` on a 64-core node thus runs 4 slots, not 64.
//!
//! (The standard library's `available_parallelism` reads the quota too on recent Linux, but
//! not on every kernel and cgroup layout; reading it here makes the rule explicit, tested and
//! logged.)

use std::path::Path;

/// Where the quota came from, for the log line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// The cgroup's CPU quota (the file it was read from).
    Quota(String),
    /// No quota: the cores the process may run on.
    Cores,
}

/// The default number of slots for this process (its cgroup from `/proc/self/cgroup`, the
/// cgroup file system at `/sys/fs/cgroup`) when it may run on `cores` cores.
pub fn for_this_process(cores: usize) -> (usize, Source) {
    let own = std::fs::read_to_string("/proc/self/cgroup").unwrap_or_default();
    default_threads(Path::new("/sys/fs/cgroup"), own_cgroup(&own), cores)
}

/// The cgroup v2 path of a process from its `/proc/PID/cgroup` text (`0::/path`).
pub fn own_cgroup(proc_cgroup: &str) -> &str {
    proc_cgroup
        .lines()
        .find_map(|l| l.strip_prefix("0::"))
        .unwrap_or("/")
        .trim()
}

/// The default number of slots for a process in cgroup `own` (a path below `cgroup_root`,
/// normally `/sys/fs/cgroup`; `/` inside a container's own cgroup namespace) which may run
/// on `cores` cores: the tightest `cpu.max` of its cgroup and its ancestors.
pub fn default_threads(cgroup_root: &Path, own: &str, cores: usize) -> (usize, Source) {
    let cores = cores.max(1);
    let mut best: Option<(usize, String)> = None;
    let mut dir = cgroup_root.join(own.trim_start_matches('/'));
    loop {
        let file = dir.join("cpu.max");
        if let Ok(text) = std::fs::read_to_string(&file)
            && let Some(n) = parse_cpu_max(&text)
            && best.as_ref().is_none_or(|(b, _)| n < *b)
        {
            best = Some((n, file.display().to_string()));
        }
        if dir == cgroup_root || !dir.pop() || !dir.starts_with(cgroup_root) {
            break;
        }
    }
    if let Some((n, file)) = best {
        return (n.min(cores), Source::Quota(file));
    }
    let quota = cgroup_root.join("cpu/cpu.cfs_quota_us");
    let period = cgroup_root.join("cpu/cpu.cfs_period_us");
    if let (Ok(q), Ok(p)) = (
        std::fs::read_to_string(&quota),
        std::fs::read_to_string(&period),
    ) && let Some(n) = slots(q.trim(), p.trim())
    {
        return (n.min(cores), Source::Quota(quota.display().to_string()));
    }
    (cores, Source::Cores)
}

/// `cpu.max` is `QUOTA PERIOD` in microseconds, or `max PERIOD` without a limit.
pub fn parse_cpu_max(text: &str) -> Option<usize> {
    let mut parts = text.split_whitespace();
    let quota = parts.next()?;
    let period = parts.next().unwrap_or("100000");
    slots(quota, period)
}

/// ceil(quota / period) for a positive quota; None for no limit (`max`, `-1`) or nonsense.
fn slots(quota: &str, period: &str) -> Option<usize> {
    let quota: i64 = quota.parse().ok()?;
    let period: i64 = period.parse().ok()?;
    if quota <= 0 || period <= 0 {
        return None;
    }
    Some(((quota + period - 1) / period).max(1) as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cgroup_v2_quota_sets_the_slots() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("cpu.max"), "400000 100000\n").unwrap();
        let (n, source) = default_threads(dir.path(), "/", 64);
        assert_eq!(n, 4);
        assert!(matches!(source, Source::Quota(f) if f.ends_with("cpu.max")));
        // A fractional quota rounds up (1.5 CPUs: two slots), never above the cores.
        std::fs::write(dir.path().join("cpu.max"), "150000 100000").unwrap();
        assert_eq!(default_threads(dir.path(), "/", 64).0, 2);
        std::fs::write(dir.path().join("cpu.max"), "1600000 100000").unwrap();
        assert_eq!(default_threads(dir.path(), "/", 8).0, 8);
    }

    #[test]
    fn the_tightest_quota_of_the_own_cgroup_and_its_parents_counts() {
        // A host without a cgroup namespace (a SLURM or systemd job): the process's own
        // cgroup is below the root, and a parent may hold the limit.
        let dir = tempfile::tempdir().unwrap();
        let job = dir.path().join("system.slice/job_42/step_0");
        std::fs::create_dir_all(&job).unwrap();
        std::fs::write(
            dir.path().join("system.slice/job_42/cpu.max"),
            "300000 100000",
        )
        .unwrap();
        std::fs::write(job.join("cpu.max"), "max 100000").unwrap();
        let own = own_cgroup("0::/system.slice/job_42/step_0\n");
        assert_eq!(own, "/system.slice/job_42/step_0");
        let (n, source) = default_threads(dir.path(), own, 64);
        assert_eq!(n, 3);
        assert!(matches!(source, Source::Quota(f) if f.contains("job_42/cpu.max")));
        assert_eq!(
            own_cgroup("12:cpu:/x\n"),
            "/",
            "cgroup v1 lines are not v2 paths"
        );
    }

    #[test]
    fn no_quota_means_the_cores() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(default_threads(dir.path(), "/", 6), (6, Source::Cores));
        std::fs::write(dir.path().join("cpu.max"), "max 100000\n").unwrap();
        assert_eq!(default_threads(dir.path(), "/", 6), (6, Source::Cores));
        std::fs::write(dir.path().join("cpu.max"), "garbage").unwrap();
        assert_eq!(default_threads(dir.path(), "/", 6), (6, Source::Cores));
    }

    #[test]
    fn a_cgroup_v1_quota_sets_the_slots() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("cpu")).unwrap();
        std::fs::write(dir.path().join("cpu/cpu.cfs_quota_us"), "300000\n").unwrap();
        std::fs::write(dir.path().join("cpu/cpu.cfs_period_us"), "100000\n").unwrap();
        assert_eq!(default_threads(dir.path(), "/", 32).0, 3);
        std::fs::write(dir.path().join("cpu/cpu.cfs_quota_us"), "-1\n").unwrap();
        assert_eq!(default_threads(dir.path(), "/", 32), (32, Source::Cores));
    }
}
