//! What a tune found ([`KindTune`], one per reward kind), the report over kinds with its
//! recommendation ([`TuneReport`]), and its files (`tune.md`, `tune.json`, `tune-KIND.svg`).

use crate::check::WeightRuns;
use crate::model::{BaseModel, Interval, SuccessModel};
use crate::{TuneError, TuneSettings};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One run the tune made at a weight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunRow {
    /// The run index at this weight.
    pub run: usize,
    /// A correct decision by the deadline.
    pub success_in_time: bool,
    /// The discounted base reward.
    pub base_reward: f64,
}

/// A weight the tune tried, with its runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TriedWeight {
    /// The weight and its runs, summarised.
    #[serde(flatten)]
    pub summary: WeightRuns,
    /// Every run, by run index.
    pub outcomes: Vec<RunRow>,
}

/// The fitted curves at one grid weight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// The weight.
    pub weight: f64,
    /// Fitted success in time with its interval.
    pub success: Interval,
    /// Fitted mean base reward with its interval.
    pub base_reward: Interval,
    /// Whether the weight may be chosen: at least [`TuneSettings::support_runs`] runs at it or
    /// at its grid neighbours whose success, shrunk towards the fit, reaches the target, and a
    /// fit that does not put it more than one standard error below the target.
    #[serde(default)]
    pub feasible: bool,
}

/// A weight the tune reports (the chosen one, or the best found when the target is not
/// reached), with how sure it is of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Choice {
    /// Index on the grid.
    pub point: usize,
    /// The weight.
    pub weight: f64,
    /// Fitted success in time with its interval.
    pub success: Interval,
    /// Fitted mean base reward with its interval.
    pub base_reward: Interval,
    /// The model's probability that the success here reaches the target.
    pub p_reaches_target: f64,
    /// Runs made at this weight.
    pub runs: usize,
    /// Of which correct in time.
    pub successes: usize,
    /// Runs made at this weight and at its two grid neighbours (the evidence a chosen weight
    /// needs: at least [`TuneSettings::support_runs`], meeting the target within one binomial
    /// SE).
    #[serde(default)]
    pub nearby_runs: usize,
    /// Of which correct in time.
    #[serde(default)]
    pub nearby_successes: usize,
    /// Their mean base reward (0 without runs).
    pub base_reward_mean: f64,
}

/// What a tune concluded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Outcome {
    /// A weight whose fitted success reaches the target, of best fitted base reward among them.
    Chosen {
        /// The weight.
        choice: Choice,
    },
    /// No grid weight's fitted success reaches the target.
    NotReached {
        /// The weight of highest fitted success.
        best: Choice,
    },
}

/// Why the search stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// No weight that matters was uncertain at the settings' confidence.
    Converged,
    /// The budget was spent.
    BudgetSpent,
}

/// The tune of one reward kind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KindTune {
    /// The reward kind's name (as in configs: `resolution_time`, `entropy`).
    pub kind: String,
    /// The settings it ran with.
    pub settings: TuneSettings,
    /// What it concluded.
    pub outcome: Outcome,
    /// Why it stopped.
    pub stopped: StopReason,
    /// Runs made.
    pub runs_used: usize,
    /// The weights tried, by weight.
    pub tried: Vec<TriedWeight>,
    /// The success model of the last fit.
    pub success_model: SuccessModel,
    /// The base-reward model of the last fit.
    pub base_model: BaseModel,
    /// The fitted curves at every grid weight.
    pub curve: Vec<CurvePoint>,
    /// The trials in the order they were asked for, as `(point, run)` (the search's path).
    pub order: Vec<(usize, usize)>,
}

impl KindTune {
    /// The chosen weight, or [`TuneError::TargetNotReached`] naming the best found.
    pub fn chosen(&self) -> Result<&Choice, TuneError> {
        match &self.outcome {
            Outcome::Chosen { choice } => Ok(choice),
            Outcome::NotReached { best } => Err(TuneError::TargetNotReached {
                kind: self.kind.clone(),
                target: self.settings.target,
                min: self.settings.min_weight,
                max: self.settings.max_weight,
                runs_used: self.runs_used,
                budget: self.settings.budget,
                best_weight: best.weight,
                best_success: best.success.estimate,
                best_low: best.success.low,
                best_high: best.success.high,
                best_hits: best.successes,
                best_runs: best.runs,
            }),
        }
    }
}

/// Which reward kind to use, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Recommendation {
    /// The kind.
    pub kind: String,
    /// Its chosen weight.
    pub weight: f64,
    /// Why, in a sentence (and how sure: whether the base rewards of the kinds differ by more
    /// than their intervals).
    pub reason: String,
}

/// The tunes of every reward kind and the recommendation among them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TuneReport {
    /// A title (the config's name).
    pub name: String,
    /// One tune per kind.
    pub kinds: Vec<KindTune>,
    /// The kind to use: of the kinds that reached the target, the one of highest fitted base
    /// reward at its chosen weight; `None` when none reached it.
    pub recommendation: Option<Recommendation>,
}

impl TuneReport {
    /// The report over `kinds`, with its recommendation.
    pub fn new(name: &str, kinds: Vec<KindTune>) -> Self {
        let mut reached: Vec<(&KindTune, &Choice)> = kinds
            .iter()
            .filter_map(|k| k.chosen().ok().map(|c| (k, c)))
            .collect();
        reached.sort_by(|a, b| {
            b.1.base_reward
                .estimate
                .total_cmp(&a.1.base_reward.estimate)
        });
        let recommendation = reached.first().map(|(k, c)| {
            let reason = match reached.get(1) {
                None if kinds.len() == 1 => "the only kind tuned".to_string(),
                None => "the only kind that reaches the target".to_string(),
                Some((k2, c2)) => {
                    let sure = c.base_reward.low > c2.base_reward.high;
                    format!(
                        "the highest fitted base reward at the target: {:.3} against {:.3} for {} \
                         at w = {}; the intervals {}",
                        c.base_reward.estimate,
                        c2.base_reward.estimate,
                        k2.kind,
                        fmt_w(c2.weight),
                        if sure {
                            "do not overlap"
                        } else {
                            "overlap, so the difference is not established"
                        }
                    )
                }
            };
            Recommendation {
                kind: k.kind.clone(),
                weight: c.weight,
                reason,
            }
        });
        Self {
            name: name.to_string(),
            kinds,
            recommendation,
        }
    }

    /// `tune.json`: the whole report.
    pub fn to_json(&self) -> String {
        // Every number in the report is finite (the tuner refuses non-finite base rewards and
        // its fits are finite), so serialisation cannot fail.
        let mut s = serde_json::to_string_pretty(self).unwrap_or_default();
        s.push('\n');
        s
    }

    /// `tune.md`: per kind, the chosen weight with its intervals, then the weights tried.
    pub fn to_markdown(&self) -> String {
        let mut s = format!("# Choosing w: {}\n\n", self.name);
        if let Some(k) = self.kinds.first() {
            let t = &k.settings;
            let _ = writeln!(
                s,
                "Target success in time >= {}; candidate weights {} from {} to {} (log-spaced); \
                 budget {} runs per reward kind; intervals are the fits' {:.0} % intervals \
                 (z = {}).\n",
                t.target,
                t.grid_points,
                fmt_w(t.min_weight),
                fmt_w(t.max_weight),
                t.budget,
                100.0 * (2.0 * crate::model::normal_cdf(t.z) - 1.0),
                t.z
            );
        }
        match &self.recommendation {
            Some(r) => {
                let _ = writeln!(
                    s,
                    "**Recommended:** {} with w = {} ({}).\n",
                    r.kind,
                    fmt_w(r.weight),
                    r.reason
                );
            }
            None => s.push_str("**No reward kind reaches the target within its budget.**\n\n"),
        }
        s.push_str(
            "| reward | status | w | success in time (fit) | base reward (fit) | P(success >= target) | runs at w (successes) | runs at or next to w (successes) | runs used | stopped |\n\
             |---|---|---|---|---|---|---|---|---|---|\n",
        );
        for k in &self.kinds {
            let (status, c) = match &k.outcome {
                Outcome::Chosen { choice } => ("chosen", choice),
                Outcome::NotReached { best } => ("not reached (best found)", best),
            };
            let _ = writeln!(
                s,
                "| {} | {status} | {} | {} | {} | {:.2} | {} ({}) | {} ({}) | {} | {} |",
                k.kind,
                fmt_w(c.weight),
                fmt_interval(&c.success, 3),
                fmt_interval(&c.base_reward, 2),
                c.p_reaches_target,
                c.runs,
                c.successes,
                c.nearby_runs,
                c.nearby_successes,
                k.runs_used,
                match k.stopped {
                    StopReason::Converged => "converged",
                    StopReason::BudgetSpent => "budget spent",
                }
            );
        }
        for k in &self.kinds {
            let m = &k.success_model;
            let _ = write!(
                s,
                "\n## {}\n\nSuccess model: {}, {} over the \
                 range (deviance {:.2} on {} weights). Base-reward model: degree-{} polynomial of \
                 ln w, residual sd {:.3}. Plot: `tune-{}.svg`.\n\n\
                 | w | runs | success in time | fit | base reward mean (SEM) | fit |\n\
                 |---|---|---|---|---|---|\n",
                k.kind,
                m.describe(),
                m.shape,
                m.deviance,
                k.tried.len(),
                k.base_model.degree,
                k.base_model.residual_sd,
                k.kind
            );
            for t in k.tried.iter().map(|t| &t.summary) {
                let c = &k.curve[t.point];
                let _ = writeln!(
                    s,
                    "| {} | {} | {:.3} ({}/{}) | {} | {:.2} ({:.2}) | {} |",
                    fmt_w(t.weight),
                    t.runs,
                    t.success_rate(),
                    t.successes,
                    t.runs,
                    fmt_interval(&c.success, 3),
                    t.base_reward_mean,
                    t.base_reward_sem,
                    fmt_interval(&c.base_reward, 2)
                );
            }
        }
        s
    }
}

/// `estimate (low to high)`.
fn fmt_interval(i: &Interval, digits: usize) -> String {
    format!(
        "{:.*} ({:.*} to {:.*})",
        digits, i.estimate, digits, i.low, digits, i.high
    )
}

/// A weight with at most four significant digits (grid weights are irrational).
pub(crate) fn fmt_w(w: f64) -> String {
    if w == 0.0 || !w.is_finite() {
        return w.to_string();
    }
    let digits = (3 - w.abs().log10().floor() as i32).max(0) as usize;
    let s = format!("{w:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// The file name of a tune's JSON report ([`write_report`]): its presence marks a folder whose
/// runs are a tune's, made at the weights the tuner chose to try.
pub const REPORT_JSON: &str = "tune.json";

/// Writes `tune.md`, `tune.json` and `tune-KIND.svg` per kind into `folder` (created if
/// missing), each through a temporary file and a rename; returns the paths.
pub fn write_report(folder: &Path, report: &TuneReport) -> Result<Vec<PathBuf>, TuneError> {
    std::fs::create_dir_all(folder).map_err(|source| TuneError::Io {
        path: folder.to_path_buf(),
        source,
    })?;
    let mut files = vec![
        (folder.join("tune.md"), report.to_markdown()),
        (folder.join(REPORT_JSON), report.to_json()),
    ];
    for k in &report.kinds {
        files.push((
            folder.join(format!("tune-{}.svg", k.kind)),
            crate::plot::tune_plot(&report.name, k),
        ));
    }
    files
        .into_iter()
        .map(|(path, text)| {
            let tmp = path.with_extension(format!("tmp.{}", std::process::id()));
            std::fs::write(&tmp, text)
                .and_then(|()| std::fs::rename(&tmp, &path))
                .map_err(|source| TuneError::Io {
                    path: path.clone(),
                    source,
                })?;
            Ok(path)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_print_with_four_significant_digits() {
        assert_eq!(fmt_w(25.0), "25");
        assert_eq!(fmt_w(31.622_776), "31.62");
        assert_eq!(fmt_w(1000.0), "1000");
        assert_eq!(fmt_w(0.012_345_6), "0.01235");
    }
}
