//! An output folder's commands: [`run_experiment`] (check the folder, lock, resume, run, write the
//! summary and plots), [`merge`], [`report`] and the readers [`load_folder`] and
//! [`load_folder_spec`].

use crate::error::ExperimentError;
use crate::files;
use crate::progress;
use crate::record::RunRecord;
use crate::reports::plots;
use crate::reports::results::{self, SummaryRow, summarise};
use crate::run::run_unit;
use crate::schema::{Config, config_hash};
use crate::spec::{Registry, Spec};
use crate::store::{self, CONFIG_FILE};
use mdh_sim::{Shard, Unit};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// How to run an experiment.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Worker threads (0 = one per core; at most `mdh_sim::runner::MAX_THREADS`).
    pub threads: usize,
    /// The share of the units to run.
    pub shard: Shard,
    /// Start this shard's runs file over (after every check has passed). Otherwise finished runs
    /// of the same config are kept and skipped (a torn last line is redone).
    pub fresh: bool,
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
            fresh: false,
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
    /// Units of the experiment with no run in the folder (report of an unfinished sweep).
    pub missing: Vec<Unit>,
    /// The summary rows, when the whole experiment was summarised.
    pub summary: Option<Vec<SummaryRow>>,
    /// Files written besides the runs (summary, plots).
    pub files: Vec<PathBuf>,
    /// Things the user should know that did not stop the command (a torn last line dropped or
    /// not counted, runs kept beyond the config's `runs`).
    pub notes: Vec<String>,
}

/// Loads and validates the resolved config of an output folder.
pub fn load_folder_spec(folder: &Path, registry: &Registry) -> Result<Spec, ExperimentError> {
    let path = folder.join(CONFIG_FILE);
    if !path.exists() {
        return Err(ExperimentError::Mismatch(format!(
            "{} has no {CONFIG_FILE}: not an mdh output folder (or its run never started)",
            folder.display()
        )));
    }
    let c = Config::from_file(&path)?;
    c.validate(registry)
        .map_err(|source| ExperimentError::ConfigFile { path, source })
}

/// Refuses a folder that holds another config's results: by its `config.json` or, when that is
/// missing, by the hashes in its runs files. Reads only; nothing is written or deleted.
fn check_folder(folder: &Path, spec: &Spec) -> Result<(), ExperimentError> {
    let cfg_path = folder.join(CONFIG_FILE);
    if cfg_path.exists() {
        let old = Config::from_file(&cfg_path)?;
        let old_hash = config_hash(&old).map_err(|source| ExperimentError::ConfigFile {
            path: cfg_path.clone(),
            source,
        })?;
        if old_hash != spec.hash {
            return Err(ExperimentError::Mismatch(format!(
                "{} holds results of another config (hash {old_hash}, this one {}): choose another \
                 output folder or delete it",
                folder.display(),
                spec.hash
            )));
        }
    }
    if let Some((h, file)) = store::hashes_in(folder)?
        .into_iter()
        .find(|(h, _)| *h != spec.hash)
    {
        return Err(ExperimentError::Mismatch(format!(
            "{} holds runs of another config (hash {h}, this one {}): choose another output \
             folder or delete it",
            file.display(),
            spec.hash
        )));
    }
    Ok(())
}

/// Runs an experiment (or one shard of it) into its output folder: checks the folder, takes the
/// shard file's lock, writes the resolved config, streams one JSON line per finished run, and
/// (for the whole experiment) writes the summary and plots. Nothing is written or deleted before
/// every check has passed.
pub fn run_experiment(spec: &Spec, opts: &RunOptions) -> Result<Outcome, ExperimentError> {
    run_selected(spec, opts, None)
}

/// [`run_experiment`] for the given units only (of this shard; their seeds are the ordinary
/// ones), without the summary and plots: for a caller that chooses which runs to make, as `mdh
/// tune` does. The returned records are those of these units, finished now or before.
pub fn run_units(
    spec: &Spec,
    opts: &RunOptions,
    units: &[Unit],
) -> Result<Outcome, ExperimentError> {
    run_selected(spec, opts, Some(units))
}

fn run_selected(
    spec: &Spec,
    opts: &RunOptions,
    only: Option<&[Unit]>,
) -> Result<Outcome, ExperimentError> {
    if opts.threads > mdh_sim::runner::MAX_THREADS {
        return Err(mdh_sim::SimError::Threads(opts.threads).into());
    }
    let folder = opts
        .output
        .clone()
        .unwrap_or_else(|| PathBuf::from(&spec.config.output));
    if folder.exists() && !folder.is_dir() {
        return Err(ExperimentError::Usage(format!(
            "output folder {} exists and is not a folder",
            folder.display()
        )));
    }
    std::fs::create_dir_all(&folder).map_err(|e| ExperimentError::io(&folder, e))?;
    let cfg_path = folder.join(CONFIG_FILE);
    files::check_regular(&cfg_path)?;
    check_folder(&folder, spec)?;
    let runs_path = folder.join(store::shard_file_name(opts.shard));
    files::check_regular(&runs_path)?;
    let mut writer = store::LockedRuns::open(&runs_path)?;
    // Read (and check) before anything is written: a runs file that cannot be read, or that
    // holds a record that cannot belong to this config, leaves the folder as it was.
    let mut notes = Vec::new();
    let existing = if opts.fresh {
        writer.truncate()?;
        Vec::new()
    } else {
        let mut scan = store::scan_runs(&runs_path)?;
        let found = std::mem::take(&mut scan.records)
            .into_iter()
            .map(|(record, line)| store::Located {
                record,
                file: runs_path.clone(),
                line,
            })
            .collect();
        let existing = store::dedupe_checked(spec, found)?;
        // Checked: now the file may be made to end in a complete line before appending.
        scan.repair(&runs_path)?;
        notes.extend(scan.torn_message(&runs_path, true));
        existing
    };
    files::write_atomic(&cfg_path, &resolved_config_text(spec, &folder)?)?;

    let mut units = opts.shard.select(&spec.units());
    if let Some(only) = only {
        let wanted: std::collections::BTreeSet<Unit> = only.iter().copied().collect();
        units.retain(|u| wanted.contains(u));
    }
    let done: std::collections::BTreeSet<Unit> = existing.iter().map(RunRecord::unit).collect();
    let total = units.len();
    let todo: Vec<Unit> = units
        .iter()
        .copied()
        .filter(|u| !done.contains(u))
        .collect();
    let skipped = total - todo.len();

    let mut bar = progress::Progress::new(total, skipped, opts.quiet);
    let mut collected = mdh_sim::Collector::default();
    mdh_sim::execute(
        &todo,
        opts.threads,
        |u| run_unit(spec, u),
        &mut [&mut writer, &mut bar, &mut collected],
    )?;
    bar.finish();

    let ran = collected.0.len();
    let mine: std::collections::BTreeSet<Unit> = units.into_iter().collect();
    let mut records: Vec<RunRecord> = existing
        .into_iter()
        .filter(|r| mine.contains(&r.unit()))
        .chain(collected.into_sorted())
        .collect();
    records.sort_by_key(RunRecord::unit);
    let (summary, files) = if opts.shard.count == 1 && only.is_none() {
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
        missing: Vec::new(),
        summary,
        files,
        notes,
    })
}

/// The `config.json` that [`run_experiment`] writes into `folder` for `spec`: the resolved config
/// (defaults filled in) with `output` set to the folder.
pub fn resolved_config_text(spec: &Spec, folder: &Path) -> Result<String, ExperimentError> {
    let mut resolved = spec.config.clone();
    resolved.output = folder.display().to_string();
    serde_json::to_string_pretty(&resolved)
        .map(|t| t + "\n")
        .map_err(|e| ExperimentError::Json {
            path: folder.join(CONFIG_FILE),
            line: 0,
            message: e.to_string(),
        })
}

/// Whether `folder` is a tune's (it holds `mdh tune`'s report): its config's sweep is the
/// tuner's grid of candidate weights, of which only those the tuner tried have runs, so the
/// others are not missing runs.
fn is_tune_folder(folder: &Path) -> bool {
    folder.join(mdh_tune::REPORT_JSON).is_file()
}

/// Writes `summary.csv`, `summary.md`, `runs.csv` (one row per run) and the plots for `records`;
/// in a tune's folder, only for the weights the tuner tried.
pub fn finalize(
    folder: &Path,
    spec: &Spec,
    records: &[RunRecord],
) -> Result<(Vec<SummaryRow>, Vec<PathBuf>), ExperimentError> {
    let tune = is_tune_folder(folder);
    let mut rows = summarise(spec, records);
    if tune {
        rows.retain(|r| r.runs > 0);
    }
    let csv = folder.join("summary.csv");
    let md = folder.join("summary.md");
    files::write_atomic(&csv, &results::to_csv(&rows)?)?;
    let missing = if tune {
        0
    } else {
        store::missing_units(spec, records).len()
    };
    let paired = results::paired_differences(spec, records);
    let mut text = results::to_markdown(spec, &rows, &paired, missing);
    if tune {
        let _ = writeln!(
            text,
            "\nA tune's folder (`tune.md`): the {} runs `mdh tune` made, at the {} of the config's \
             {} candidate weights it tried; it never asked for the others, so none is missing.",
            records.len(),
            rows.len(),
            spec.points.len()
        );
    }
    files::write_atomic(&md, &text)?;
    let per_run = folder.join("runs.csv");
    files::write_atomic(&per_run, &results::runs_csv(records)?)?;
    let mut files = vec![csv, md, per_run];
    files.extend(plots::write_plots(folder, spec, &rows, records)?);
    Ok((rows, files))
}

/// Merges the shard files of a folder: checks every record against the folder's config, drops
/// duplicates, checks that every (point, run) unit the config counts is present, writes
/// `runs.jsonl` with **every** valid run found (also runs beyond the config's `runs`, which a
/// later, larger config of the same hash counts: nothing finished is dropped) and the summary and
/// plots of the counted runs. `runs.jsonl` is locked while it is rewritten.
pub fn merge(folder: &Path, registry: &Registry) -> Result<Outcome, ExperimentError> {
    let spec = load_folder_spec(folder, registry)?;
    let runs_path = folder.join("runs.jsonl");
    files::check_regular(&runs_path)?;
    let _lock = store::LockedRuns::open(&runs_path)?;
    let (all, mut notes) = store::read_folder_all(folder, &spec)?;
    let records = store::counted(&spec, all.clone());
    let missing = store::missing_units(&spec, &records);
    if !missing.is_empty() {
        return Err(ExperimentError::Mismatch(format!(
            "{} of {} runs are missing, e.g. {}: run the missing shards first (a rerun of a shard \
             keeps its finished runs)",
            missing.len(),
            records.len() + missing.len(),
            store::list_units(&missing)
        )));
    }
    if all.len() > records.len() {
        notes.push(format!(
            "{} runs beyond the config's {} runs per sweep point are kept in runs.jsonl (a config \
             with more runs counts them)",
            all.len() - records.len(),
            spec.runs()
        ));
    }
    let mut text = String::new();
    for r in &all {
        let line = serde_json::to_string(r).map_err(|e| ExperimentError::Json {
            path: runs_path.clone(),
            line: 0,
            message: e.to_string(),
        })?;
        text.push_str(&line);
        text.push('\n');
    }
    files::write_atomic(&runs_path, &text)?;
    let mut out = summarised(folder, &spec, records)?;
    out.notes = notes;
    Ok(out)
}

/// Rebuilds the summary and plots of a folder from its runs files. An unfinished sweep is
/// summarised as it is, and [`Outcome::missing`] (and `summary.md`) say what is missing.
pub fn report(folder: &Path, registry: &Registry) -> Result<Outcome, ExperimentError> {
    let (spec, records, notes) = load_folder(folder, registry)?;
    let mut out = summarised(folder, &spec, records)?;
    out.notes = notes;
    Ok(out)
}

/// An output folder's spec, the runs it counts (checked and deduplicated) and the notes on its
/// runs files (a torn last line): what `report`, `figures` and `compare` read.
pub fn load_folder(
    folder: &Path,
    registry: &Registry,
) -> Result<(Spec, Vec<RunRecord>, Vec<String>), ExperimentError> {
    let spec = load_folder_spec(folder, registry)?;
    let (all, notes) = store::read_folder_all(folder, &spec)?;
    let records = store::counted(&spec, all);
    Ok((spec, records, notes))
}

/// Writes the summary and plots of `records` into `folder` and reports them (nothing was run).
fn summarised(
    folder: &Path,
    spec: &Spec,
    records: Vec<RunRecord>,
) -> Result<Outcome, ExperimentError> {
    let (rows, files) = finalize(folder, spec, &records)?;
    Ok(Outcome {
        folder: folder.to_path_buf(),
        ran: 0,
        skipped: records.len(),
        missing: if is_tune_folder(folder) {
            Vec::new()
        } else {
            store::missing_units(spec, &records)
        },
        records,
        summary: Some(rows),
        files,
        notes: Vec::new(),
    })
}
