//! The dispatch's lifecycle: the one place where "stop" lives. A signal, a failed server,
//! the end of the study and the coordinator's exit are transitions of one state, read under
//! the dispatch's lock by everything that must act on them: the lease calls, the gRPC
//! service (whether to tell workers the study is complete), the coordinator's own threads
//! (whether to end), the evaluator (whether to drain) and the end-of-study linger (whether a
//! signal ended it).
//!
//! ```text
//!          stop                complete
//!   Open ────────▶ Draining ────────────▶ Closed { complete: true }
//!    │                                          ▲
//!    │ complete                                 │ stop, close
//!    └──────────▶ Complete ─────────────────────┘
//!
//!   close from Open or Draining: Closed { complete: false }
//! ```
//!
//! A pure value: the transitions take the current state and return the next, so they are
//! tested without a dispatch, a clock or a thread.

/// Where the dispatch is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lifecycle {
    /// Jobs are leased.
    Open,
    /// A stop was asked for (a signal, the server failing, a benchmark's fake workers
    /// exiting): nothing new is leased; the results of the jobs in flight are still taken,
    /// and the evaluator waits for them up to its drain timeout.
    Draining,
    /// The study is done: nothing is leased again, and fetches and heartbeats say so
    /// (workers exit on it unless they stay); the coordinator lingers for the workers that
    /// may not have heard it yet.
    Complete,
    /// The coordinator is going: its own threads end and nothing lingers. `complete`:
    /// whether the study was complete (the service still says so until the server stops).
    Closed {
        /// Whether every run of the study was done.
        complete: bool,
    },
}

impl Lifecycle {
    /// Whether jobs are leased.
    pub fn leases(self) -> bool {
        self == Lifecycle::Open
    }

    /// Whether workers are told that the study is complete.
    pub fn study_complete(self) -> bool {
        matches!(
            self,
            Lifecycle::Complete | Lifecycle::Closed { complete: true }
        )
    }

    /// Whether the coordinator is going (its threads end, a linger ends).
    pub fn is_closed(self) -> bool {
        matches!(self, Lifecycle::Closed { .. })
    }

    /// A stop was asked for: an open dispatch drains; a complete study's linger ends (a
    /// signal while the coordinator waits for workers to hear the end); a draining or
    /// closed one is unchanged.
    pub fn stop(self) -> Lifecycle {
        match self {
            Lifecycle::Open => Lifecycle::Draining,
            Lifecycle::Complete => Lifecycle::Closed { complete: true },
            other => other,
        }
    }

    /// Every run of the study is done. After a stop (the signal came as the last
    /// generation was stored) the study is complete but nobody lingers for the workers: the
    /// stop asked for an exit.
    pub fn complete(self) -> Lifecycle {
        match self {
            Lifecycle::Open => Lifecycle::Complete,
            Lifecycle::Draining => Lifecycle::Closed { complete: true },
            other => other,
        }
    }

    /// The coordinator is going.
    pub fn close(self) -> Lifecycle {
        Lifecycle::Closed {
            complete: self.study_complete(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Lifecycle::{self, Closed, Complete, Draining, Open};

    const ALL: [Lifecycle; 5] = [
        Open,
        Draining,
        Complete,
        Closed { complete: false },
        Closed { complete: true },
    ];

    #[test]
    fn only_an_open_dispatch_leases() {
        for s in ALL {
            assert_eq!(s.leases(), s == Open, "{s:?}");
        }
    }

    #[test]
    fn a_stop_drains_an_open_dispatch_and_ends_a_linger() {
        assert_eq!(Open.stop(), Draining);
        assert_eq!(Draining.stop(), Draining);
        assert_eq!(Complete.stop(), Closed { complete: true });
        assert_eq!(
            Closed { complete: false }.stop(),
            Closed { complete: false }
        );
    }

    #[test]
    fn a_completed_study_stays_complete_through_a_stop_and_a_close() {
        for s in ALL {
            let done = s.complete();
            if s != (Closed { complete: false }) {
                assert!(done.study_complete(), "{s:?} -> {done:?}");
                assert!(done.stop().study_complete());
                assert!(done.close().study_complete());
            }
            // Nothing is leased once the study is done, whatever comes after.
            assert!(!done.leases() && !done.stop().leases() && !done.close().leases());
        }
        // A stop asked before the study completed: nobody lingers.
        assert!(Draining.complete().is_closed());
        assert!(!Open.complete().is_closed());
    }

    #[test]
    fn closing_is_final() {
        for s in ALL {
            let closed = s.close();
            assert!(closed.is_closed());
            assert_eq!(closed.stop(), closed);
            assert_eq!(closed.close(), closed);
            assert_eq!(
                closed.complete(),
                closed,
                "a closed dispatch is not reopened"
            );
            assert_eq!(closed.study_complete(), s.study_complete());
        }
    }
}
