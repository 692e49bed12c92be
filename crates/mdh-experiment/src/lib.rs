//! The experiment layer of mdh: JSON config -> sweep over the hypothesis reward and its weight
//! `w` -> runs -> tables and plots, for any problem that has a [`Problem`] adapter.
//!
//! * [`config`]: the config schema (serde, unknown fields rejected at every level) and its
//!   validation into a [`Spec`]; the library's own config types (`DpwConfig`,
//!   `ParticleFilterConfig`, `UkfConfig`, the reward kind) sit inside it and are checked by their
//!   own `validate`.
//! * [`problem`]: the [`Problem`] adapter trait, the [`Beliefs`] a problem declares, and the
//!   [`Registry`] of problems a config can name.
//! * [`run`]: one (sweep point, run) unit: the MDH-BMDP and the planner built from the spec and
//!   run through `mdh_sim::simulate` with the decision-metrics and trace observers.
//! * [`store`]: the output folder (`config.json`, `runs*.jsonl`), resume, locks, merge.
//! * [`results`], [`plots`] and [`figures`]: `summary.csv`, `summary.md`, comparisons with
//!   published results, SVG plots, and the panels of the paper's Figures 2 and 3.
//! * [`cli`]: the `mdh` command line over any registry ([`cli::main_with`]), so an outside crate
//!   gets `run`, `check`, `merge` and `report` for its own problems.
//!
//! Design decision: a problem enters through one adapter and one registry line; nothing here
//! names a problem. The loop, the seeds and the thread pool are mdh-sim's; this crate only
//! decides what to build from a config and what to write.

pub mod cli;
pub mod error;
pub mod files;
pub mod folder;
pub mod problem;
mod progress;
pub mod record;
pub mod reference;
pub mod reports;
pub mod run;
pub mod schema;
pub mod spec;
pub mod store;

pub use error::{ConfigError, ExperimentError};
pub use folder::{
    Outcome, RunOptions, finalize, load_folder, load_folder_spec, merge, report,
    resolved_config_text, run_experiment,
};
pub use mdh_sim::{Shard, Unit};
pub use problem::{Beliefs, Problem};
pub use record::{RootStat, RunRecord, StepRecord};
pub use reference::{Reference, ReferenceRow};
pub use reports::results::{MeanSem, SummaryRow, summarise};
pub use reports::{figures, plots, results};
pub use run::run_unit;
pub use schema::{
    BeliefConfig, BeliefKind, Config, DpwOptions, ParticleFilterOptions, PlannerConfig,
    PomcpowOptions, ProblemConfig, RolloutConfig, SearchOptions,
};
pub use spec::{ProblemEntry, ProblemFacts, Registry, ResolvedProblem, Spec, SweepPoint};
pub use store::CONFIG_FILE;
