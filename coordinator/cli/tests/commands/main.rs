//! The coordinator's commands end to end with the real binary, and its driver and dispatch
//! in-process, in one test binary (libtest runs all of them on every core at once): each
//! module is one part.

mod binary;
mod cli;
mod dispatch_faults;
mod errors;
mod experiments;
mod report;

/// The median of a non-empty sample, computed here independently of coevo's statistics.
pub fn median_of(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}
