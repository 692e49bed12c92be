//! Choosing the weight `w` of a hypothesis reward: for one reward kind, the `w` that maximises
//! the mean base reward subject to the success rate in time being at least a target, found by an
//! adaptive search within a run budget, with intervals that say how sure the choice is.
//!
//! The crate knows nothing of problems, planners or configs: runs come from an [`Evaluator`],
//! which maps a [`Trial`] (a candidate weight and a run index) to one run's [`RunOutcome`] (success
//! in time, discounted base reward). An evaluator must be deterministic per trial (the same
//! weight and run index give the same outcome), so a tune is a pure function of its settings and
//! its evaluator: interrupted and started again over a store of finished runs, it asks for the same
//! trials in the same order, and the stored ones cost nothing.
//!
//! The search ([`tune`]) works on a fixed log-spaced grid of candidate weights
//! ([`TuneSettings::grid`]). It starts with a few runs at weights spread over the range, then
//! repeatedly fits
//!
//! * the success in time against `ln w` by a logistic regression on a polynomial in `ln w`
//!   (degree 1, i.e. monotone, unless the data call for a higher degree by a likelihood-ratio
//!   criterion: monotonicity is checked, never assumed), or by a logistic in `ln w` between a
//!   fitted floor and ceiling (a success that is flat at both ends away from 0 and 1, as the
//!   entropy reward's), whichever fits better by that criterion ([`SuccessModel`]), and
//! * the base reward against `ln w` by least squares on a polynomial of degree 0 to 2
//!   ([`BaseModel`]),
//!
//! takes as the candidate the grid weight of best fitted base reward among the *feasible* ones:
//! those with at least [`TuneSettings::support_runs`] runs at them or at a grid neighbour whose
//! success, shrunk towards the fit, reaches the target (a weight is never chosen on the fit
//! alone). It spends its next batch of runs on the cheaper weight, not yet ruled out (by both
//! model families, the plain logistic and the one with a floor and a ceiling), where a
//! batch is worth most (its probability of becoming feasible times the base reward it would
//! gain), or on the candidate while it is uncertain. So a flat, noisy success curve about the
//! target leads to the weight of best base reward among those whose runs support the target. It
//! stops when nothing is open and the candidate is certain at the chosen confidence, or when the
//! budget is spent. Its decisions depend only on the outcomes of the trials, never on the order in which
//! an evaluator finishes them ([`Evaluator::evaluate_batch`] returns the outcomes in trial order).
//!
//! [`TuneReport`] gathers the tunes of several reward kinds, recommends one, and is written as
//! `tune.md`, `tune.json` and one SVG plot per kind by [`write_report`].
//!
//! ```
//! use mdh_tune::{Evaluator, RunOutcome, Trial, TuneReport, TuneSettings, tune};
//!
//! /// A stand-in for a problem's runs: success rises with w, the base reward falls.
//! struct MyRuns;
//! impl Evaluator for MyRuns {
//!     type Error = std::convert::Infallible;
//!     fn evaluate(&mut self, t: Trial) -> Result<RunOutcome, Self::Error> {
//!         // Deterministic per (weight, run): a run's seed would come from t.point and t.run.
//!         let u = ((t.run * 7919 + t.point * 104_729) % 1000) as f64 / 1000.0;
//!         Ok(RunOutcome {
//!             success_in_time: u < t.weight / (t.weight + 2.0),
//!             base_reward: 10.0 - t.weight.ln(),
//!         })
//!     }
//! }
//!
//! let settings = TuneSettings::new(0.85, 1.0, 300.0);
//! let kind = tune("resolution_time", &settings, &mut MyRuns)?;
//! assert!(kind.runs_used <= settings.budget);
//! let choice = kind.chosen()?.clone(); // an error naming the best found if no w reaches 0.85
//! // Chosen on runs of its own: at least `support_runs` at it or at a grid neighbour.
//! assert!(choice.nearby_runs >= settings.support_runs);
//! let report = TuneReport::new("my problem", vec![kind]);
//! assert_eq!(report.recommendation.unwrap().weight, choice.weight);
//! # Ok::<(), mdh_tune::TuneError>(())
//! ```

mod check;
mod model;
mod plot;
mod report;
mod search;
pub mod synthetic;

pub use check::{GridChoice, WeightRuns, grid_choice, validate};
pub use model::{BaseModel, Interval, SuccessModel};
pub use plot::tune_plot;
pub use report::{
    Choice, CurvePoint, KindTune, Outcome, REPORT_JSON, Recommendation, RunRow, StopReason,
    TriedWeight, TuneReport, write_report,
};
pub use search::tune;

use serde::{Deserialize, Serialize};

/// One run to make: the candidate weight (its index on the grid and its value) and the run
/// index at that weight (0, 1, 2, ... in the order the tuner asks for them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    /// Index of the weight on [`TuneSettings::grid`].
    pub point: usize,
    /// The weight `w`.
    pub weight: f64,
    /// Run index at this weight.
    pub run: usize,
}

/// What one run produced, as far as the tuner cares.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunOutcome {
    /// A correct decision by the deadline `tau`.
    pub success_in_time: bool,
    /// The run's discounted base reward (must be finite).
    pub base_reward: f64,
}

/// The source of runs. It must be deterministic per trial: the same `(point, weight, run)` give
/// the same outcome whenever and in whatever order they are asked for (an experiment derives the
/// run's seed from the point and the run index).
pub trait Evaluator {
    /// The evaluator's error (a failed run).
    type Error: std::error::Error + Send + Sync + 'static;

    /// Makes one run.
    fn evaluate(&mut self, trial: Trial) -> Result<RunOutcome, Self::Error>;

    /// Makes a batch of runs and returns one result per trial, in the order of `trials` (the
    /// default makes them one after the other and stops after the first error). An override
    /// may run them in parallel and finish them in any order, as long as result `i` is trial
    /// `i`'s; it may stop early after an error (the results then end with that error).
    fn evaluate_batch(&mut self, trials: &[Trial]) -> Vec<Result<RunOutcome, Self::Error>> {
        let mut out = Vec::with_capacity(trials.len());
        for t in trials {
            let r = self.evaluate(*t);
            let failed = r.is_err();
            out.push(r);
            if failed {
                break;
            }
        }
        out
    }
}

/// What a tune is asked to do and with how many runs. [`TuneSettings::new`] fills in the
/// defaults; every field is checked by [`TuneSettings::validate`] before a run is made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuneSettings {
    /// The success rate in time to reach, in (0, 1).
    pub target: f64,
    /// The smallest candidate weight (> 0: the grid is logarithmic).
    pub min_weight: f64,
    /// The largest candidate weight (> `min_weight`).
    pub max_weight: f64,
    /// Runs the tune may make per reward kind (default 120, the paper's grid of 6 weights x 20
    /// runs).
    pub budget: usize,
    /// Candidate weights, log-spaced from `min_weight` to `max_weight` (default 49, at least 3).
    pub grid_points: usize,
    /// Weights of the opening design, spread evenly over the grid (default 5, at least 3).
    pub initial_weights: usize,
    /// Runs at each weight of the opening design (default 8).
    pub initial_runs: usize,
    /// Runs per later batch, all at one weight (default 8).
    pub batch_runs: usize,
    /// The normal quantile of the intervals and of the stopping rule (default 1.645: 90 %
    /// two-sided intervals; a weight is feasible with 95 % confidence when its lower bound
    /// reaches the target).
    pub z: f64,
    /// The highest polynomial degree in `ln w` the success model may take (default 3, at least
    /// 1).
    pub max_degree: usize,
    /// The runs a weight needs at it or at its grid neighbours before it can be chosen (default
    /// 16, two batches; at least 1, at most the budget): a weight is chosen on evidence of its
    /// own, not on the fit alone.
    #[serde(default = "default_support_runs")]
    pub support_runs: usize,
}

fn default_support_runs() -> usize {
    16
}

impl TuneSettings {
    /// Settings with the defaults for a target and a weight range.
    pub fn new(target: f64, min_weight: f64, max_weight: f64) -> Self {
        Self {
            target,
            min_weight,
            max_weight,
            budget: 120,
            grid_points: 49,
            initial_weights: 5,
            initial_runs: 8,
            batch_runs: 8,
            z: 1.645,
            max_degree: 3,
            support_runs: default_support_runs(),
        }
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), TuneError> {
        let bad = |field: &'static str, value: String, reason: &str| {
            Err(TuneError::Setting {
                field,
                value,
                reason: reason.to_string(),
            })
        };
        if !(self.target > 0.0 && self.target < 1.0) {
            return bad(
                "target",
                self.target.to_string(),
                "must be a success rate strictly between 0 and 1",
            );
        }
        if !(self.min_weight.is_finite() && self.min_weight > 0.0) {
            return bad(
                "min_weight",
                self.min_weight.to_string(),
                "must be a finite weight above 0 (the candidate weights are log-spaced)",
            );
        }
        if !self.max_weight.is_finite() {
            return bad("max_weight", self.max_weight.to_string(), "must be finite");
        }
        if self.max_weight <= self.min_weight {
            return Err(TuneError::EmptyWeightRange {
                min: self.min_weight,
                max: self.max_weight,
            });
        }
        if self.grid_points < 3 {
            return bad(
                "grid_points",
                self.grid_points.to_string(),
                "must be at least 3",
            );
        }
        if !(3..=self.grid_points).contains(&self.initial_weights) {
            return bad(
                "initial_weights",
                self.initial_weights.to_string(),
                &format!("must be from 3 to grid_points ({})", self.grid_points),
            );
        }
        if self.initial_runs == 0 {
            return bad("initial_runs", "0".into(), "must be at least 1");
        }
        if self.batch_runs == 0 {
            return bad("batch_runs", "0".into(), "must be at least 1");
        }
        let opening = self.initial_weights * self.initial_runs;
        if self.budget < opening {
            return bad(
                "budget",
                self.budget.to_string(),
                &format!(
                    "must cover the opening design: initial_weights x initial_runs = {opening} runs"
                ),
            );
        }
        if !(self.z.is_finite() && self.z > 0.0) {
            return bad("z", self.z.to_string(), "must be a finite quantile above 0");
        }
        if self.max_degree == 0 {
            return bad("max_degree", "0".into(), "must be at least 1");
        }
        if !(1..=self.budget).contains(&self.support_runs) {
            return bad(
                "support_runs",
                self.support_runs.to_string(),
                &format!("must be from 1 to the budget ({})", self.budget),
            );
        }
        Ok(())
    }

    /// The candidate weights: `grid_points` values log-spaced from `min_weight` to `max_weight`
    /// (both ends exact), the others rounded to the fewest significant digits (at least 4) that
    /// keep them distinct, so that they read well and survive a round trip through JSON or a
    /// config file bit for bit.
    pub fn grid(&self) -> Vec<f64> {
        let n = self.grid_points;
        let (a, b) = (self.min_weight.ln(), self.max_weight.ln());
        let exact: Vec<f64> = (0..n)
            .map(|i| (a + (b - a) * i as f64 / (n - 1) as f64).exp())
            .collect();
        for digits in 4..=15 {
            let g: Vec<f64> = (0..n)
                .map(|i| match i {
                    0 => self.min_weight,
                    i if i + 1 == n => self.max_weight,
                    i => round_significant(exact[i], digits),
                })
                .collect();
            if g.windows(2).all(|w| w[0] < w[1]) {
                return g;
            }
        }
        let mut g = exact;
        g[0] = self.min_weight;
        g[n - 1] = self.max_weight;
        g
    }

    /// The grid indices of the opening design: `initial_weights` indices spread evenly from the
    /// first to the last.
    pub fn initial_points(&self) -> Vec<usize> {
        let (k, n) = (self.initial_weights, self.grid_points);
        let mut v: Vec<usize> = (0..k)
            .map(|i| ((i * (n - 1)) as f64 / (k - 1) as f64).round() as usize)
            .collect();
        v.dedup();
        v
    }
}

/// `x > 0` rounded to `digits` significant digits: the f64 nearest to that short decimal (an
/// integer divided or multiplied by an exact power of ten), so its shortest decimal form is
/// the short decimal and it parses back to itself.
fn round_significant(x: f64, digits: i32) -> f64 {
    let m = digits - 1 - x.log10().floor() as i32;
    if m >= 0 {
        let d = 10f64.powi(m);
        (x * d).round() / d
    } else {
        let d = 10f64.powi(-m);
        (x / d).round() * d
    }
}

/// Why a tune could not be made or did not reach its target.
#[derive(Debug, thiserror::Error)]
pub enum TuneError {
    /// A setting is out of its range.
    #[error("invalid {field} = {value}: {reason}")]
    Setting {
        /// The setting's name (as the CLI's option without dashes).
        field: &'static str,
        /// The offending value.
        value: String,
        /// What is allowed.
        reason: String,
    },
    /// The weight range holds no weight to choose from.
    #[error(
        "the weight range is empty: min_weight = {min} is not below max_weight = {max} (give a \
         range of candidate weights, smallest first)"
    )]
    EmptyWeightRange {
        /// The smallest weight asked for.
        min: f64,
        /// The largest weight asked for.
        max: f64,
    },
    /// The evaluator failed on a run.
    #[error("run {run} at w = {weight} failed: {source}")]
    Evaluator {
        /// The run's weight.
        weight: f64,
        /// The run's index at that weight.
        run: usize,
        /// The evaluator's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The evaluator returned something the tuner cannot use.
    #[error("the evaluator's answer for run {run} at w = {weight} is unusable: {reason}")]
    BadOutcome {
        /// The run's weight.
        weight: f64,
        /// The run's index at that weight.
        run: usize,
        /// What is wrong.
        reason: String,
    },
    /// The models could not be fitted to the runs made (a numerical failure, not a user error).
    #[error("the tune's models could not be fitted: {0}")]
    Fit(String),
    /// No candidate weight reached the target within the budget.
    #[error(
        "{kind}: no weight in [{min}, {max}] reaches success in time >= {target} after \
         {runs_used} runs (budget {budget}); the best found is w = {best_weight} with success in \
         time {best_success:.3} (interval {best_low:.3} to {best_high:.3}) by the fit, {best_hits} \
         of {best_runs} runs there (widen the weight range, raise the budget or lower the target)"
    )]
    TargetNotReached {
        /// The reward kind.
        kind: String,
        /// The target success rate.
        target: f64,
        /// The smallest weight tried.
        min: f64,
        /// The largest weight tried.
        max: f64,
        /// The runs made.
        runs_used: usize,
        /// The budget.
        budget: usize,
        /// The weight of the highest fitted success.
        best_weight: f64,
        /// Its fitted success.
        best_success: f64,
        /// The lower end of its interval.
        best_low: f64,
        /// The upper end of its interval.
        best_high: f64,
        /// Successful runs at that weight.
        best_hits: usize,
        /// Runs made at that weight.
        best_runs: usize,
    },
    /// Writing a report file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The error.
        source: std::io::Error,
    },
}
