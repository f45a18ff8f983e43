//! How many evaluation slots a worker runs when `--threads` is not given: its container's CPU
//! quota (cgroup v2 `cpu.max`, or cgroup v1 `cpu.cfs_quota_us` / `cpu.cfs_period_us`),
//! rounded up, never more than the cores it may run on; the core count when there is no quota.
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

/// The default number of slots for a process whose cgroup file system is at `cgroup_root`
/// (normally `/sys/fs/cgroup`) and which may run on `cores` cores.
pub fn default_threads(cgroup_root: &Path, cores: usize) -> (usize, Source) {
    let cores = cores.max(1);
    let v2 = cgroup_root.join("cpu.max");
    if let Ok(text) = std::fs::read_to_string(&v2)
        && let Some(n) = parse_cpu_max(&text)
    {
        return (n.min(cores), Source::Quota(v2.display().to_string()));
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
        let (n, source) = default_threads(dir.path(), 64);
        assert_eq!(n, 4);
        assert!(matches!(source, Source::Quota(f) if f.ends_with("cpu.max")));
        // A fractional quota rounds up (1.5 CPUs: two slots), never above the cores.
        std::fs::write(dir.path().join("cpu.max"), "150000 100000").unwrap();
        assert_eq!(default_threads(dir.path(), 64).0, 2);
        std::fs::write(dir.path().join("cpu.max"), "1600000 100000").unwrap();
        assert_eq!(default_threads(dir.path(), 8).0, 8);
    }

    #[test]
    fn no_quota_means_the_cores() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(default_threads(dir.path(), 6), (6, Source::Cores));
        std::fs::write(dir.path().join("cpu.max"), "max 100000\n").unwrap();
        assert_eq!(default_threads(dir.path(), 6), (6, Source::Cores));
        std::fs::write(dir.path().join("cpu.max"), "garbage").unwrap();
        assert_eq!(default_threads(dir.path(), 6), (6, Source::Cores));
    }

    #[test]
    fn a_cgroup_v1_quota_sets_the_slots() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("cpu")).unwrap();
        std::fs::write(dir.path().join("cpu/cpu.cfs_quota_us"), "300000\n").unwrap();
        std::fs::write(dir.path().join("cpu/cpu.cfs_period_us"), "100000\n").unwrap();
        assert_eq!(default_threads(dir.path(), 32).0, 3);
        std::fs::write(dir.path().join("cpu/cpu.cfs_quota_us"), "-1\n").unwrap();
        assert_eq!(default_threads(dir.path(), 32), (32, Source::Cores));
    }
}
