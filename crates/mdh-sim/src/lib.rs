//! The orchestrator of mdh: joins a problem, its hypotheses, a belief updater, a planner and a
//! hypothesis reward into experiments, and runs them.
//!
//! * [`episode`]: the generic plan-act-observe-estimate loop ([`run_episode`]) with step
//!   observers, and the per-episode metrics.
//! * [`runner`]: (sweep point, run) units with seeds `derive_seed(master, [point, run])`, shards,
//!   parallel execution on a rayon pool of a chosen size, the JSONL writer and the progress bar.
//! * [`config`]: the JSON config (unknown fields rejected) and its validation into a [`Spec`].
//! * [`problems`]: the per-problem adapters that build models, updaters and planners.
//! * [`results`] and [`plots`]: summaries (`summary.csv`, `summary.md`), the comparison with the
//!   paper's Table 1, and SVG plots.
//! * [`run_experiment`], [`merge`], [`report`]: what `mdh run`, `mdh merge` and `mdh report` do.
//!
//! No algorithm lives here: filters are in `mdh-belief`, planners in `mdh-planner`, the MDH-BMDP
//! in `mdh-core`.

pub mod config;
pub mod episode;
pub mod planners;
pub mod plots;
pub mod problems;
pub mod results;
pub mod runner;
pub mod toy;

pub use config::{Config, ConfigError, Spec};
pub use episode::{
    EpisodeHooks, EpisodeMetrics, EpisodeSetup, StepObserver, StepRecord, TraceRecorder,
    run_episode,
};
pub use results::{SummaryRow, summarise};
pub use runner::{RunRecord, Shard, Unit};

use std::path::{Path, PathBuf};

/// Errors of the orchestrator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A config value is wrong.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A model, filter or planner failed.
    #[error(transparent)]
    Core(#[from] mdh_core::Error),
    /// One run failed.
    #[error("run {run} of sweep point {point} failed: {message}")]
    Run {
        /// Sweep point.
        point: usize,
        /// Run index.
        run: usize,
        /// What went wrong.
        message: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A results file is malformed.
    #[error("{path}, line {line}: {message}")]
    Json {
        /// The file.
        path: PathBuf,
        /// 1-based line number (0 when unknown).
        line: usize,
        /// The parse error.
        message: String,
    },
    /// Results do not belong to the config, or are incomplete.
    #[error("{0}")]
    Mismatch(String),
    /// A command-line usage error.
    #[error("{0}")]
    Usage(String),
}

impl SimError {
    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// How to run an experiment.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Worker threads (0 = one per core).
    pub threads: usize,
    /// The share of the units to run.
    pub shard: Shard,
    /// Skip finished runs found in the output folder (and redo a torn last line).
    pub resume: bool,
    /// No progress bar.
    pub quiet: bool,
    /// Output folder overriding the config's `output`.
    pub output: Option<PathBuf>,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            threads: 0,
            shard: Shard::ALL,
            resume: false,
            quiet: true,
            output: None,
        }
    }
}

/// What a run, merge or report produced.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The output folder.
    pub folder: PathBuf,
    /// All runs of this shard (or of the experiment), sorted by (point, run).
    pub records: Vec<RunRecord>,
    /// Runs executed now.
    pub ran: usize,
    /// Runs found finished (resume).
    pub skipped: usize,
    /// The summary rows, when the whole experiment was summarised.
    pub summary: Option<Vec<SummaryRow>>,
    /// Files written besides the runs (summary, plots).
    pub files: Vec<PathBuf>,
}

/// The name of the resolved config in an output folder.
pub const CONFIG_FILE: &str = "config.json";

fn write_atomic(path: &Path, text: &str) -> Result<(), SimError> {
    // A per-process temporary name: shards of a cluster job may write the same file at once.
    let tmp = path.with_extension(format!("tmp.{}", std::process::id()));
    std::fs::write(&tmp, text).map_err(|e| SimError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| SimError::io(path, e))
}

/// Loads and validates the resolved config of an output folder.
pub fn load_folder_spec(folder: &Path) -> Result<Spec, SimError> {
    let c = Config::from_file(&folder.join(CONFIG_FILE))?;
    Ok(c.validate()?)
}

/// Runs an experiment (or one shard of it) into its output folder: writes the resolved config,
/// streams one JSON line per finished run, and (for the whole experiment) writes the summary and
/// plots.
pub fn run_experiment(spec: &Spec, opts: &RunOptions) -> Result<Outcome, SimError> {
    let folder = opts
        .output
        .clone()
        .unwrap_or_else(|| PathBuf::from(&spec.config.output));
    std::fs::create_dir_all(&folder).map_err(|e| SimError::io(&folder, e))?;
    let cfg_path = folder.join(CONFIG_FILE);
    if cfg_path.exists() {
        let old = Config::from_file(&cfg_path)?;
        let old_hash = config::config_hash(&old);
        if old_hash != spec.hash {
            return Err(SimError::Mismatch(format!(
                "{} holds results of another config (hash {old_hash}, this one {}): choose another \
                 output folder or delete it",
                folder.display(),
                spec.hash
            )));
        }
    }
    let mut resolved = spec.config.clone();
    resolved.output = folder.display().to_string();
    let text = serde_json::to_string_pretty(&resolved).map_err(|e| SimError::Json {
        path: cfg_path.clone(),
        line: 0,
        message: e.to_string(),
    })?;
    write_atomic(&cfg_path, &(text + "\n"))?;

    let runs_path = folder.join(opts.shard.file_name());
    let existing = if runs_path.exists() {
        if !opts.resume {
            return Err(SimError::Usage(format!(
                "{} exists: pass --resume to continue it, or delete it to start again",
                runs_path.display()
            )));
        }
        runner::dedupe_checked(spec, runner::read_runs(&runs_path, true)?)?
    } else {
        Vec::new()
    };
    let done: std::collections::BTreeSet<Unit> = existing.iter().map(RunRecord::unit).collect();
    let units = runner::shard_units(spec, opts.shard);
    let total = units.len();
    let todo: Vec<Unit> = units.into_iter().filter(|u| !done.contains(u)).collect();
    let skipped = total - todo.len();

    let mut writer = runner::JsonlWriter::append(&runs_path)?;
    let mut progress = runner::Progress::new(total, skipped, opts.quiet);
    let mut collected = runner::Collector::default();
    runner::execute(
        spec,
        &todo,
        opts.threads,
        &mut [&mut writer, &mut progress, &mut collected],
    )?;
    progress.finish();

    let ran = collected.0.len();
    let mut records: Vec<RunRecord> = existing
        .into_iter()
        .filter(|r| runner::shard_units(spec, opts.shard).contains(&r.unit()))
        .chain(collected.0)
        .collect();
    records.sort_by_key(RunRecord::unit);
    let (summary, files) = if opts.shard.count == 1 {
        let (rows, files) = finalize(&folder, spec, &records)?;
        (Some(rows), files)
    } else {
        (None, Vec::new())
    };
    Ok(Outcome {
        folder,
        records,
        ran,
        skipped,
        summary,
        files,
    })
}

/// Writes `summary.csv`, `summary.md` and the plots for `records`.
pub fn finalize(
    folder: &Path,
    spec: &Spec,
    records: &[RunRecord],
) -> Result<(Vec<SummaryRow>, Vec<PathBuf>), SimError> {
    let rows = summarise(spec, records);
    let csv = folder.join("summary.csv");
    let md = folder.join("summary.md");
    write_atomic(&csv, &results::to_csv(&rows))?;
    write_atomic(&md, &results::to_markdown(spec, &rows))?;
    let mut files = vec![csv, md];
    files.extend(plots::write_plots(folder, spec, &rows, records)?);
    Ok((rows, files))
}

fn read_folder_runs(folder: &Path, spec: &Spec) -> Result<Vec<RunRecord>, SimError> {
    let mut all = Vec::new();
    for f in runner::run_files(folder)? {
        all.extend(runner::read_runs(&f, false)?);
    }
    runner::dedupe_checked(spec, all)
}

/// Merges the shard files of a folder: checks that every (point, run) unit is present, drops
/// duplicates, writes the complete `runs.jsonl` and the summary and plots.
pub fn merge(folder: &Path) -> Result<Outcome, SimError> {
    let spec = load_folder_spec(folder)?;
    let records = read_folder_runs(folder, &spec)?;
    let have: std::collections::BTreeSet<Unit> = records.iter().map(RunRecord::unit).collect();
    let missing: Vec<Unit> = runner::all_units(&spec)
        .into_iter()
        .filter(|u| !have.contains(u))
        .collect();
    if !missing.is_empty() {
        let list: Vec<String> = missing
            .iter()
            .take(10)
            .map(|u| format!("(point {}, run {})", u.point, u.run))
            .collect();
        return Err(SimError::Mismatch(format!(
            "{} of {} runs are missing, e.g. {}: run the missing shards (with --resume) first",
            missing.len(),
            have.len() + missing.len(),
            list.join(", ")
        )));
    }
    let mut text = String::new();
    for r in &records {
        let line = serde_json::to_string(r).map_err(|e| SimError::Json {
            path: folder.join("runs.jsonl"),
            line: 0,
            message: e.to_string(),
        })?;
        text.push_str(&line);
        text.push('\n');
    }
    write_atomic(&folder.join("runs.jsonl"), &text)?;
    summarised(folder, &spec, records)
}

/// Rebuilds the summary and plots of a folder from its runs files (incomplete sweeps are
/// summarised as they are).
pub fn report(folder: &Path) -> Result<Outcome, SimError> {
    let spec = load_folder_spec(folder)?;
    let records = read_folder_runs(folder, &spec)?;
    summarised(folder, &spec, records)
}

/// Writes the summary and plots of `records` into `folder` and reports them (nothing was run).
fn summarised(folder: &Path, spec: &Spec, records: Vec<RunRecord>) -> Result<Outcome, SimError> {
    let (rows, files) = finalize(folder, spec, &records)?;
    Ok(Outcome {
        folder: folder.to_path_buf(),
        ran: 0,
        skipped: records.len(),
        records,
        summary: Some(rows),
        files,
    })
}

/// The problem name of a spec as used in the paper comparison (`toy`, `vdptrack`, `sda`).
pub fn problem_name(spec: &Spec) -> &'static str {
    match spec.config.problem {
        problems::ProblemConfig::Toy(_) => "toy",
        problems::ProblemConfig::Vdptrack(_) => "vdptrack",
        problems::ProblemConfig::Sda(_) => "sda",
    }
}
