//! `mdh tune`: for each hypothesis-reward kind of a config, the weight `w` of best mean base
//! reward whose success in time reaches a target, found by mdh-tune's adaptive search.
//!
//! The runs are ordinary run records of a *derived config*: the user's config with its sweep
//! replaced by one entry per tuned kind over the tuner's grid of weights
//! ([`mdh_tune::TuneSettings::grid`]) and `runs` set to the budget. A trial `(grid point, run)`
//! of kind `k` is the unit `(k * grid_points + point, run)`, so its seed is the ordinary
//! `unit_seed` one, and the runs go through [`folder::run_units`] into an ordinary output folder
//! (lock, resume, checked records). A tune is a function of its outcomes, so one that is
//! interrupted and started again asks for the same trials in the same order and finds the
//! finished ones in the folder; the thread count changes nothing.

use crate::error::ExperimentError;
use crate::folder::{self, RunOptions};
use crate::schema::{Config, SweepEntry};
use crate::spec::{Registry, Spec};
use mdh_core::HypothesisRewardKind;
use mdh_sim::Unit;
use mdh_tune::{Evaluator, KindTune, RunOutcome, Trial, TuneReport, TuneSettings};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// What `mdh tune` was asked for.
#[derive(Debug, Clone)]
pub struct TuneOptions {
    /// The success rate in time the chosen `w` must reach, in `(0, 1)`.
    pub target: f64,
    /// The smallest candidate weight (default 1).
    pub min_weight: Option<f64>,
    /// The largest candidate weight (default: the kind's largest weight in the config's sweep).
    pub max_weight: Option<f64>,
    /// Runs per reward kind at most (default: mdh-tune's, 120).
    pub budget: Option<usize>,
    /// Candidate weights per kind, log-spaced over the range (default: mdh-tune's, 49).
    pub grid_points: Option<usize>,
    /// How the runs are made (threads, progress, output folder; `fresh` starts over).
    pub run: RunOptions,
}

impl TuneOptions {
    /// mdh-tune's defaults for `target`.
    pub fn new(target: f64) -> Self {
        Self {
            target,
            min_weight: None,
            max_weight: None,
            budget: None,
            grid_points: None,
            run: RunOptions::default(),
        }
    }
}

/// What a tune produced.
#[derive(Debug, Clone)]
pub struct TuneOutcome {
    /// The output folder (the derived config's runs, `tune.md`, `tune.json`, the plots).
    pub folder: PathBuf,
    /// The tune of every kind and the recommendation.
    pub report: TuneReport,
    /// Runs made now (the others were found finished).
    pub ran: usize,
    /// The report files written.
    pub files: Vec<PathBuf>,
}

/// The tuned kinds (the sweep's kinds other than `none`, in order) with their settings, and the
/// derived config whose sweep holds their grids (output: `output` + `-tune` unless the run
/// options name a folder).
pub fn derived_config(
    config: &Config,
    opts: &TuneOptions,
) -> Result<(Config, Vec<(HypothesisRewardKind, TuneSettings)>), ExperimentError> {
    if config.common_seeds {
        return Err(ExperimentError::Usage(
            "common_seeds = true: the tuner's fits treat the runs at different weights as \
             independent, and common seeds pair them; remove the field (or set it to false) to \
             tune, and keep it for validating the chosen weights"
                .into(),
        ));
    }
    let mut kinds: Vec<(HypothesisRewardKind, f64)> = Vec::new();
    for e in &config.sweep {
        if e.reward == HypothesisRewardKind::None {
            continue;
        }
        let top = e.weights.iter().copied().fold(0.0, f64::max);
        match kinds.iter_mut().find(|(k, _)| *k == e.reward) {
            Some((_, m)) => *m = m.max(top),
            None => kinds.push((e.reward, top)),
        }
    }
    if kinds.is_empty() {
        return Err(ExperimentError::Usage(
            "the config's sweep has no hypothesis reward to tune (only \"none\"): add an entry \
             such as {\"reward\": \"resolution_time\", \"weights\": [150]}"
                .into(),
        ));
    }
    let mut tuned = Vec::new();
    for (kind, top) in kinds {
        let mut s = TuneSettings::new(
            opts.target,
            opts.min_weight.unwrap_or(1.0),
            opts.max_weight.unwrap_or(top),
        );
        s.budget = opts.budget.unwrap_or(s.budget);
        s.grid_points = opts.grid_points.unwrap_or(s.grid_points);
        s.validate()
            .map_err(|e| ExperimentError::Usage(format!("{}: {e}", kind.name())))?;
        tuned.push((kind, s));
    }
    let mut derived = config.clone();
    derived.name = format!("{}-tune", config.name);
    derived.output = format!("{}-tune", config.output);
    derived.runs = tuned[0].1.budget;
    derived.sweep = tuned
        .iter()
        .map(|(kind, s)| SweepEntry {
            reward: *kind,
            weights: s.grid(),
        })
        .collect();
    Ok((derived, tuned))
}

/// Tunes every hypothesis-reward kind of `config` (see the module docs) and writes `tune.md`,
/// `tune.json` and one plot per kind into the output folder. A kind that reaches no target is
/// reported, not an error: [`KindTune::chosen`] says so, naming the best weight found.
pub fn tune(
    config: &Config,
    registry: &Registry,
    opts: &TuneOptions,
) -> Result<TuneOutcome, ExperimentError> {
    let (derived, tuned) = derived_config(config, opts)?;
    let spec = derived.validate(registry)?;
    let folder = opts
        .run
        .output
        .clone()
        .unwrap_or_else(|| PathBuf::from(&spec.config.output));
    let mut run = opts.run.clone();
    run.output = Some(folder.clone());
    let mut kinds = Vec::new();
    let mut ran = 0;
    for (i, (kind, settings)) in tuned.iter().enumerate() {
        let mut runs = FolderRuns {
            spec: &spec,
            first_point: i * settings.grid_points,
            run: run.clone(),
            ran: 0,
        };
        let k: KindTune = mdh_tune::tune(kind.name(), settings, &mut runs)
            .map_err(|e| ExperimentError::Usage(format!("tuning {}: {e}", kind.name())))?;
        // Only the first batch of a fresh tune starts the runs file over.
        run.fresh = false;
        ran += runs.ran;
        kinds.push(k);
    }
    let report = TuneReport::new(&config.name, kinds);
    let files = mdh_tune::write_report(&folder, &report)
        .map_err(|e| ExperimentError::Usage(format!("writing the tune report: {e}")))?;
    Ok(TuneOutcome {
        folder,
        report,
        ran,
        files,
    })
}

/// One kind's runs: a trial is the derived config's unit `(first_point + point, run)`.
struct FolderRuns<'a> {
    spec: &'a Spec,
    first_point: usize,
    run: RunOptions,
    ran: usize,
}

impl FolderRuns<'_> {
    fn unit(&self, t: &Trial) -> Result<Unit, ExperimentError> {
        let point = self.first_point + t.point;
        // The grid the tuner asks from is the one the derived sweep holds.
        match self.spec.points.get(point) {
            Some(p) if p.weight == t.weight => Ok(Unit { point, run: t.run }),
            _ => Err(ExperimentError::Usage(format!(
                "trial at w = {} (grid point {}) is not sweep point {point} of the tune's config",
                t.weight, t.point
            ))),
        }
    }
}

impl Evaluator for FolderRuns<'_> {
    type Error = ExperimentError;

    fn evaluate(&mut self, trial: Trial) -> Result<RunOutcome, ExperimentError> {
        self.evaluate_batch(&[trial]).remove(0)
    }

    /// Runs the batch's missing units in one go (on the run options' threads) and answers every
    /// trial, in trial order, from its record.
    fn evaluate_batch(&mut self, trials: &[Trial]) -> Vec<Result<RunOutcome, ExperimentError>> {
        let units: Result<Vec<Unit>, ExperimentError> =
            trials.iter().map(|t| self.unit(t)).collect();
        let out = units.and_then(|u| folder::run_units(self.spec, &self.run, &u));
        let out = match out {
            Ok(out) => out,
            Err(e) => {
                let msg = e.to_string();
                let mut all = vec![Err(e)];
                all.extend(
                    trials[1..]
                        .iter()
                        .map(|_| Err(ExperimentError::Usage(format!("not run: {msg}")))),
                );
                return all;
            }
        };
        self.ran += out.ran;
        self.run.fresh = false;
        let by_unit: BTreeMap<Unit, RunOutcome> = out
            .records
            .iter()
            .map(|r| {
                (
                    r.unit(),
                    RunOutcome {
                        success_in_time: r.metrics.success_in_time,
                        base_reward: r.metrics.discounted_base_reward,
                    },
                )
            })
            .collect();
        trials
            .iter()
            .map(|t| {
                let u = self.unit(t)?;
                by_unit.get(&u).copied().ok_or_else(|| {
                    ExperimentError::Usage(format!(
                        "run {} of sweep point {} has no record after running",
                        u.run, u.point
                    ))
                })
            })
            .collect()
    }
}
