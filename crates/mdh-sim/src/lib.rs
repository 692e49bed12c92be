//! The thin orchestrator of mdh: the plan-act-observe-estimate loop and the seeded Monte-Carlo
//! runner, and nothing else.
//!
//! * [`episode`]: [`simulate`] runs one episode of any world [`mdh_core::Pomdp`] with any
//!   [`BeliefUpdater`] (the MDH-BMDP is one) and any [`mdh_core::Planner`], calling
//!   [`Observer`]s at the start, after every step and at the end.
//! * [`metrics`]: [`DecisionMetrics`], the observer that computes the MDH decision metrics
//!   (decision, success in time and late, plan changes, planning time, recoveries).
//! * [`runner`]: (sweep point, run) [`Unit`]s with seeds `derive_seed(master, [point, run])`
//!   (or shared across the points, [`SeedScheme`]), [`Shard`]s, and [`execute`], a rayon pool
//!   of a chosen size that runs any function of a unit and hands each result to
//!   [`RunObserver`]s.
//!
//! Design decision: the loop and the runner know no problem, no file layout, no JSON and no
//! plots. What a run records or writes is an observer's job, supplied by the application layer
//! (`mdh-experiment`), so the same loop serves configs, tests, examples and validation runs.

pub mod episode;
pub mod metrics;
pub mod runner;

pub use episode::{BeliefUpdater, EpisodeEnd, EpisodeSetup, Observer, Step, simulate};
pub use metrics::{DecisionMetrics, DecisionRecord, EpisodeMetrics, draw_true_hypothesis};
pub use runner::{
    Collector, RunObserver, SeedScheme, Shard, ShardParseError, Unit, execute, unit_seed,
};

/// Errors of the loop and the runner.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A model, filter or planner failed.
    #[error(transparent)]
    Core(#[from] mdh_core::Error),
    /// An observer failed (e.g. could not write its record).
    #[error("observer failed: {0}")]
    Observer(#[source] Box<dyn std::error::Error + Send + Sync>),
    /// More worker threads were asked for than [`runner::MAX_THREADS`].
    #[error(
        "{0} worker threads asked for: at most {max} (0 = one per core)",
        max = runner::MAX_THREADS
    )]
    Threads(usize),
    /// The thread pool could not be built.
    #[error("cannot build the worker pool: {0}")]
    Pool(String),
}
