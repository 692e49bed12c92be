//! The experiment layer of mdh: JSON config -> sweep over the hypothesis reward and its weight
//! `w` -> runs -> tables and plots, for any problem that has a [`Problem`] adapter.
//!
//! The modules are layers, each importing only from the ones before it (the order
//! `docs/ARCHITECTURE.md` lists and a workspace test checks):
//!
//! * [`error`], [`files`]: the errors (a [`ConfigError`] names its field) and whole-file writes.
//! * [`schema`]: the config as serde types (unknown fields rejected at every level, duplicate keys
//!   refused), and its hash; the library's own config types (`DpwConfig`,
//!   `ParticleFilterConfig`, `UkfConfig`, the reward kind) sit inside it.
//! * [`mod@reference`], [`record`]: published rows a problem declares; what `runs.jsonl` holds.
//! * [`spec`]: the one resolve, [`Config::validate`] into a typed [`Spec`] (each library config
//!   checked by its own `validate`, the problem's belief bound), and the [`Registry`].
//! * [`run`]: one (sweep point, run) unit: the planner the spec names (one dispatch) run through
//!   `mdh_sim::simulate` with the decision-metrics and trace observers.
//! * [`problem`]: the [`Problem`] adapter trait and the [`Beliefs`] a problem declares.
//! * [`store`]: the output folder's runs files, resume, locks, merge's reading.
//! * [`reports`]: `summary.csv`, `summary.md`, comparisons with published results
//!   ([`reports::results`]), SVG plots ([`reports::plots`]), the panels of the paper's Figures 2
//!   and 3 and comparisons across folders ([`reports::figures`]).
//! * [`folder`]: an output folder's commands ([`run_experiment`], [`merge`], [`report`]).
//! * [`tune`]: `mdh tune`, the weight `w` per reward kind for a target success rate, its runs
//!   those of a derived config in an ordinary folder (mdh-tune's search).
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
pub mod tune;

pub use error::{ConfigError, ExperimentError};
pub use folder::{
    Outcome, RunOptions, finalize, load_folder, load_folder_spec, merge, report,
    resolved_config_text, run_experiment, run_units,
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
