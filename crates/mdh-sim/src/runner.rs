//! The Monte-Carlo runner: (sweep point, run) units, their seeds, shards, parallel execution and
//! the run-level observers (JSONL writer, progress bar).
//!
//! A unit's seed is `derive_seed(master, [point, run])`: it depends on nothing else, so results
//! are identical whatever the thread count, the shard split or the order of completion.

use crate::SimError;
use crate::config::Spec;
use crate::episode::{EpisodeMetrics, EpisodeSetup, StepRecord};
use crate::problems::run_problem_episode;
use mdh_core::derive_seed;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// One unit of work: run `run` of sweep point `point`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Unit {
    /// Sweep point index.
    pub point: usize,
    /// Run index within the point.
    pub run: usize,
}

/// One self-describing line of `runs.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Hash of the config that produced the run.
    pub config_hash: String,
    /// Sweep point index.
    pub point: usize,
    /// Sweep point label (e.g. `resolution_time w=50`).
    pub label: String,
    /// Hypothesis reward kind.
    pub reward: String,
    /// Weight `w`.
    pub weight: f64,
    /// Run index within the point.
    pub run: usize,
    /// The run's seed.
    pub seed: u64,
    /// Episode metrics.
    pub metrics: EpisodeMetrics,
    /// Per-step trace (empty when the config's `record_trace` is false).
    pub trace: Vec<StepRecord>,
    /// Wall-clock time of the whole episode in seconds (non-deterministic).
    #[serde(default)]
    pub wall_time_s: f64,
}

impl RunRecord {
    /// The record's unit.
    pub fn unit(&self) -> Unit {
        Unit {
            point: self.point,
            run: self.run,
        }
    }

    /// A copy without the wall-clock timings (the only fields that differ between identical
    /// runs), for comparisons.
    pub fn without_timings(&self) -> Self {
        let mut r = self.clone();
        r.metrics.mean_plan_time_s = 0.0;
        r.wall_time_s = 0.0;
        for s in &mut r.trace {
            s.plan_time_s = 0.0;
        }
        r
    }
}

/// A share `index` of `count` (1-based) of the units.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, `1..=count`.
    pub index: usize,
    /// Number of shards, `>= 1`.
    pub count: usize,
}

impl Shard {
    /// The whole experiment.
    pub const ALL: Shard = Shard { index: 1, count: 1 };

    /// Parses `I/N` with `1 <= I <= N`.
    pub fn parse(s: &str) -> Result<Self, SimError> {
        let bad = || SimError::Usage(format!("--shard {s:?}: expected I/N with 1 <= I <= N"));
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            i.trim().parse::<usize>().map_err(|_| bad())?,
            n.trim().parse::<usize>().map_err(|_| bad())?,
        );
        if count == 0 || index == 0 || index > count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }

    /// Whether the unit with flat index `k` belongs to this shard (round robin).
    pub fn contains(&self, k: usize) -> bool {
        k % self.count == self.index - 1
    }

    /// The JSONL file name of this shard: `runs.jsonl` for the whole experiment, else
    /// `runs-shard-I-of-N.jsonl`.
    pub fn file_name(&self) -> String {
        if self.count == 1 {
            "runs.jsonl".into()
        } else {
            format!("runs-shard-{}-of-{}.jsonl", self.index, self.count)
        }
    }
}

/// Every unit of the experiment, in (point, run) order.
pub fn all_units(spec: &Spec) -> Vec<Unit> {
    (0..spec.points.len())
        .flat_map(|point| (0..spec.config.runs).map(move |run| Unit { point, run }))
        .collect()
}

/// The units of one shard: every `count`-th unit of [`all_units`], starting at `index - 1`.
pub fn shard_units(spec: &Spec, shard: Shard) -> Vec<Unit> {
    all_units(spec)
        .into_iter()
        .enumerate()
        .filter(|(k, _)| shard.contains(*k))
        .map(|(_, u)| u)
        .collect()
}

/// The seed of a unit: a pure function of the master seed, the point and the run.
pub fn unit_seed(master: u64, unit: Unit) -> u64 {
    derive_seed(master, &[unit.point as u64, unit.run as u64])
}

/// Runs one unit.
pub fn run_unit(spec: &Spec, unit: Unit) -> Result<RunRecord, SimError> {
    let seed = unit_seed(spec.config.seed, unit);
    let setup = EpisodeSetup {
        seed,
        true_hypothesis: spec.true_hypothesis,
        max_steps: spec.max_steps,
    };
    let p = &spec.points[unit.point];
    let start = std::time::Instant::now();
    let (metrics, trace) = run_problem_episode(spec, unit.point, &setup, spec.config.record_trace)
        .map_err(|e| SimError::Run {
            point: unit.point,
            run: unit.run,
            message: e.to_string(),
        })?;
    Ok(RunRecord {
        config_hash: spec.hash.clone(),
        point: unit.point,
        label: p.label(),
        reward: p.reward.clone(),
        weight: p.weight,
        run: unit.run,
        seed,
        metrics,
        trace,
        wall_time_s: start.elapsed().as_secs_f64(),
    })
}

/// Receives each finished run, on the calling thread, in completion order.
pub trait RunObserver {
    /// Called once per finished run.
    fn on_run(&mut self, record: &RunRecord) -> Result<(), SimError>;
}

/// Collects the finished runs.
#[derive(Debug, Default)]
pub struct Collector(pub Vec<RunRecord>);

impl RunObserver for Collector {
    fn on_run(&mut self, r: &RunRecord) -> Result<(), SimError> {
        self.0.push(r.clone());
        Ok(())
    }
}

/// Appends one JSON line per run to a file, flushed after every line, so a killed process loses
/// at most the line being written (which `--resume` drops and redoes).
#[derive(Debug)]
pub struct JsonlWriter {
    path: PathBuf,
    file: std::fs::File,
}

impl JsonlWriter {
    /// Opens `path` for appending (creating it).
    pub fn append(path: &Path) -> Result<Self, SimError> {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| SimError::io(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
        })
    }
}

impl RunObserver for JsonlWriter {
    fn on_run(&mut self, r: &RunRecord) -> Result<(), SimError> {
        let mut line = serde_json::to_string(r).map_err(|e| SimError::Json {
            path: self.path.clone(),
            line: 0,
            message: e.to_string(),
        })?;
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .and_then(|()| self.file.flush())
            .map_err(|e| SimError::io(&self.path, e))
    }
}

/// A progress bar (runs done, ETA) on stderr; draws nothing when stderr is not a terminal.
#[derive(Debug)]
pub struct Progress(indicatif::ProgressBar);

impl Progress {
    /// A bar for `total` runs, `done` of which are already finished (resume).
    pub fn new(total: usize, done: usize, quiet: bool) -> Self {
        use std::io::IsTerminal;
        let bar = if quiet || !std::io::stderr().is_terminal() {
            indicatif::ProgressBar::hidden()
        } else {
            indicatif::ProgressBar::new(total as u64)
        };
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} runs  {elapsed_precise} elapsed, ETA {eta_precise}  {msg}",
        ) {
            bar.set_style(style);
        }
        bar.set_position(done as u64);
        Self(bar)
    }

    /// Removes the bar.
    pub fn finish(&self) {
        self.0.finish_and_clear();
    }
}

impl RunObserver for Progress {
    fn on_run(&mut self, r: &RunRecord) -> Result<(), SimError> {
        self.0.set_message(r.label.clone());
        self.0.inc(1);
        Ok(())
    }
}

/// Runs `units` on a pool of `threads` worker threads (0 = rayon's default, one per core) and
/// passes each finished run to every observer on the calling thread. The first error stops
/// further work and is returned.
pub fn execute(
    spec: &Spec,
    units: &[Unit],
    threads: usize,
    observers: &mut [&mut dyn RunObserver],
) -> Result<(), SimError> {
    use rayon::prelude::*;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| SimError::Usage(format!("cannot build a pool of {threads} threads: {e}")))?;
    let stop = std::sync::atomic::AtomicBool::new(false);
    let (tx, rx) = std::sync::mpsc::channel::<Result<RunRecord, SimError>>();
    std::thread::scope(|scope| {
        let stop = &stop;
        scope.spawn(move || {
            pool.install(|| {
                units.par_iter().for_each_with(tx, |tx, u| {
                    if stop.load(std::sync::atomic::Ordering::Relaxed) {
                        return;
                    }
                    let _ = tx.send(run_unit(spec, *u));
                });
            });
        });
        let mut first_error = None;
        for result in rx {
            if first_error.is_some() {
                continue;
            }
            let outcome = result.and_then(|r| observers.iter_mut().try_for_each(|o| o.on_run(&r)));
            if let Err(e) = outcome {
                stop.store(true, std::sync::atomic::Ordering::Relaxed);
                first_error = Some(e);
            }
        }
        first_error.map_or(Ok(()), Err)
    })
}

/// Reads a JSONL file of run records. A last line without its newline that does not parse (a
/// write torn by a killed process) is dropped and, when `repair` is set, cut from the file; any
/// other unparsable line is an error.
pub fn read_runs(path: &Path, repair: bool) -> Result<Vec<RunRecord>, SimError> {
    let bytes = std::fs::read(path).map_err(|e| SimError::io(path, e))?;
    let mut records = Vec::new();
    let mut good_end = 0usize;
    let mut start = 0usize;
    let mut line_no = 0usize;
    while start < bytes.len() {
        line_no += 1;
        let (end, complete) = match bytes[start..].iter().position(|b| *b == b'\n') {
            Some(i) => (start + i, true),
            None => (bytes.len(), false),
        };
        let text = &bytes[start..end];
        if text.iter().all(u8::is_ascii_whitespace) {
            start = end + 1;
            if complete {
                good_end = start;
            }
            continue;
        }
        match serde_json::from_slice::<RunRecord>(text) {
            Ok(r) if complete => {
                records.push(r);
                good_end = end + 1;
            }
            // A complete record missing only its newline: keep it, and terminate it on repair.
            Ok(r) => {
                records.push(r);
                if repair {
                    let mut f = std::fs::OpenOptions::new()
                        .append(true)
                        .open(path)
                        .map_err(|e| SimError::io(path, e))?;
                    f.write_all(b"\n").map_err(|e| SimError::io(path, e))?;
                }
                good_end = bytes.len();
            }
            Err(_) if !complete => {
                if repair {
                    let f = std::fs::OpenOptions::new()
                        .write(true)
                        .open(path)
                        .map_err(|e| SimError::io(path, e))?;
                    f.set_len(good_end as u64)
                        .map_err(|e| SimError::io(path, e))?;
                }
                break;
            }
            Err(e) => {
                return Err(SimError::Json {
                    path: path.to_path_buf(),
                    line: line_no,
                    message: e.to_string(),
                });
            }
        }
        start = end + 1;
    }
    Ok(records)
}

/// Reads every `runs*.jsonl` file of a folder (sorted by name).
pub fn run_files(folder: &Path) -> Result<Vec<PathBuf>, SimError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(folder)
        .map_err(|e| SimError::io(folder, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("runs") && n.ends_with(".jsonl"))
        })
        .collect();
    files.sort();
    Ok(files)
}

/// Checks records against the spec (hash, point range), keeps those with `run < runs`, and drops
/// duplicate units (keeping the first; a duplicate with different content is an error).
pub fn dedupe_checked(spec: &Spec, records: Vec<RunRecord>) -> Result<Vec<RunRecord>, SimError> {
    let mut seen: std::collections::BTreeMap<Unit, RunRecord> = Default::default();
    for r in records {
        if r.config_hash != spec.hash {
            return Err(SimError::Mismatch(format!(
                "run (point {}, run {}) has config hash {} but the config's is {}: the folder holds \
                 runs of a different config (use another output folder)",
                r.point, r.run, r.config_hash, spec.hash
            )));
        }
        if r.point >= spec.points.len() {
            return Err(SimError::Mismatch(format!(
                "run (point {}, run {}) is outside the config's {} sweep points",
                r.point,
                r.run,
                spec.points.len()
            )));
        }
        // Runs beyond the config's count belong to a larger experiment of the same config (the
        // hash ignores `runs`): not part of this summary.
        if r.run >= spec.config.runs {
            continue;
        }
        match seen.get(&r.unit()) {
            Some(prev) if prev.without_timings() != r.without_timings() => {
                return Err(SimError::Mismatch(format!(
                    "run (point {}, run {}) appears twice with different results",
                    r.point, r.run
                )));
            }
            Some(_) => {}
            None => {
                seen.insert(r.unit(), r);
            }
        }
    }
    Ok(seen.into_values().collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_parsing_and_membership() {
        assert_eq!(Shard::parse("2/3").unwrap(), Shard { index: 2, count: 3 });
        for bad in ["0/3", "4/3", "1/0", "x/2", "3", "1/2/3"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        let s = Shard { index: 2, count: 3 };
        let mine: Vec<usize> = (0..9).filter(|k| s.contains(*k)).collect();
        assert_eq!(mine, vec![1, 4, 7]);
        assert_eq!(s.file_name(), "runs-shard-2-of-3.jsonl");
        assert_eq!(Shard::ALL.file_name(), "runs.jsonl");
    }

    #[test]
    fn unit_seeds_are_distinct_and_pure() {
        let a = unit_seed(1, Unit { point: 0, run: 1 });
        assert_eq!(a, unit_seed(1, Unit { point: 0, run: 1 }));
        assert_ne!(a, unit_seed(1, Unit { point: 1, run: 0 }));
        assert_ne!(a, unit_seed(2, Unit { point: 0, run: 1 }));
    }
}
