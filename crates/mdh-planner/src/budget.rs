//! The search budget every planner honours: a query count, and optionally wall-clock time and
//! the calling thread's CPU time, whichever runs out first.
//!
//! Thread CPU time is what a head-to-head on a shared machine needs: other processes' load
//! stretches wall-clock time, not the CPU time the search itself gets. It is read with
//! `clock_gettime(CLOCK_THREAD_CPUTIME_ID)` through `rustix` (a safe wrapper, so this crate keeps
//! `unsafe_code = "forbid"`), on Unix only.

use mdh_core::{Error, Result};
use std::time::{Duration, Instant};

/// The calling thread's CPU time so far, where the platform gives it.
pub(crate) fn thread_cpu_time() -> Option<Duration> {
    #[cfg(unix)]
    {
        let t = rustix::time::clock_gettime(rustix::time::ClockId::ThreadCPUTime);
        Some(Duration::new(
            u64::try_from(t.tv_sec).ok()?,
            u32::try_from(t.tv_nsec).ok()?,
        ))
    }
    #[cfg(not(unix))]
    {
        None
    }
}

/// Checks a CPU-time budget: positive when set, and readable on this platform.
pub(crate) fn check_cpu_budget(max_cpu: Option<Duration>) -> Result<()> {
    let Some(t) = max_cpu else {
        return Ok(());
    };
    if t.is_zero() {
        return Err(Error::invalid(
            "max_cpu",
            format!("{t:?}"),
            "must be positive (or none)",
        ));
    }
    if thread_cpu_time().is_none() {
        return Err(Error::invalid(
            "max_cpu",
            format!("{t:?}"),
            "thread CPU time cannot be read on this platform; use max_time",
        ));
    }
    Ok(())
}

/// One planning call's budget, started at `start` (and at the thread's CPU time when made).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Budget {
    tree_queries: u64,
    max_time: Option<Duration>,
    /// `(budget, thread CPU time at the start)`.
    max_cpu: Option<(Duration, Duration)>,
    start: Instant,
}

impl Budget {
    /// The budget of a call that started at `start` (the CPU clock is read now).
    pub(crate) fn new(
        tree_queries: u64,
        max_time: Option<Duration>,
        max_cpu: Option<Duration>,
        start: Instant,
    ) -> Self {
        Self {
            tree_queries,
            max_time,
            max_cpu: max_cpu.and_then(|b| thread_cpu_time().map(|t| (b, t))),
            start,
        }
    }

    /// Whether a time budget has run out.
    fn spent(&self) -> bool {
        if let Some(t) = self.max_time
            && self.start.elapsed() >= t
        {
            return true;
        }
        if let Some((b, t0)) = self.max_cpu
            && let Some(t) = thread_cpu_time()
        {
            return t.saturating_sub(t0) >= b;
        }
        false
    }
}

/// Runs `query` until `budget`'s queries are done or one of its time budgets has run out,
/// checking after each query; returns the number of queries run, or the first error.
pub(crate) fn run_queries<F: FnMut() -> Result<()>>(budget: Budget, mut query: F) -> Result<u64> {
    let mut queries = 0;
    while queries < budget.tree_queries {
        query()?;
        queries += 1;
        if budget.spent() {
            break;
        }
    }
    Ok(queries)
}
