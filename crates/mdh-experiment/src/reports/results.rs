//! Summaries of the runs of each sweep point (`summary.csv`, `summary.md`) and the comparison with
//! published results (a problem's [`Reference`], e.g. the paper's Table 1).

use crate::error::ExperimentError;
use crate::record::RunRecord;
use crate::reference::Reference;
use crate::spec::{Spec, point_label};
use mdh_core::{Decision, HypothesisReward, HypothesisRewardKind};
use serde::Serialize;
use std::fmt::Write as _;

/// Mean and standard error of the mean of a sample (SEM = sd / sqrt(n), sd with `n - 1`; 0 for
/// fewer than two values; NaN-free: an empty sample has mean 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanSem {
    /// Sample mean.
    pub mean: f64,
    /// Standard error of the mean.
    pub sem: f64,
    /// Sample size.
    pub n: usize,
}

impl MeanSem {
    /// Mean and SEM of `xs`.
    pub fn of(xs: &[f64]) -> Self {
        let n = xs.len();
        if n == 0 {
            return Self {
                mean: 0.0,
                sem: 0.0,
                n,
            };
        }
        let (mean, sem) = plain_mean_sem(xs);
        // Values near the top of the f64 range overflow the sum or the squared deviations: then
        // compute in units of the largest magnitude (the same numbers wherever the plain sums
        // stay finite, so ordinary summaries keep their bits).
        let (mean, sem) =
            if (mean.is_finite() && sem.is_finite()) || !xs.iter().all(|x| x.is_finite()) {
                (mean, sem)
            } else {
                let scale = xs.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                let scaled: Vec<f64> = xs.iter().map(|x| x / scale).collect();
                let (m, e) = plain_mean_sem(&scaled);
                (m * scale, e * scale)
            };
        Self { mean, sem, n }
    }
}

/// Mean and SEM by the textbook sums (SEM 0 for fewer than two values).
fn plain_mean_sem(xs: &[f64]) -> (f64, f64) {
    let n = xs.len();
    let mean = xs.iter().sum::<f64>() / n as f64;
    let sem = if n < 2 {
        0.0
    } else {
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        (var / n as f64).sqrt()
    };
    (mean, sem)
}

/// The summary of one sweep point.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SummaryRow {
    /// Sweep point index.
    pub point: usize,
    /// Label (e.g. `resolution_time w=50`).
    pub label: String,
    /// Reward kind.
    pub reward: HypothesisRewardKind,
    /// Weight `w`.
    pub weight: f64,
    /// Runs summarised.
    pub runs: usize,
    /// Discounted base reward with the true states.
    pub base_reward: MeanSem,
    /// Discounted return under the point's objective, base reward plus `w rho_H`
    /// ([`discounted_return`]): what the planner maximises. `None` for a negative-entropy point
    /// whose records hold no trace.
    pub discounted_return: Option<MeanSem>,
    /// Step of the decision, over the runs that made one.
    pub steps_to_decide: MeanSem,
    /// Runs with a decision.
    pub runs_with_decision: usize,
    /// Correct decision by `tau`, percent of runs.
    pub success_in_time_pct: f64,
    /// Correct decision by the end, percent of runs.
    pub success_late_pct: f64,
    /// Plan changes per run.
    pub plan_changes: MeanSem,
    /// Mean planning time per step in milliseconds (over runs).
    pub plan_time_ms: f64,
    /// Mean tree queries per step.
    pub queries_per_step: f64,
    /// Sum of the runs' wall-clock times in seconds (CPU-seconds of the row on one thread each).
    pub run_seconds: f64,
    /// Success in time percent by true hypothesis (`None` where no run had that truth).
    pub success_in_time_by_truth: Vec<Option<f64>>,
    /// Mean number of times each action was taken per run, by the problem's action labels (over
    /// the runs that recorded their counts).
    pub actions_per_run: std::collections::BTreeMap<String, f64>,
}

/// The mean count per run of each action over the records that hold counts.
fn mean_action_counts(rs: &[&RunRecord]) -> std::collections::BTreeMap<String, f64> {
    let with: Vec<_> = rs.iter().filter(|r| !r.action_counts.is_empty()).collect();
    let mut out = std::collections::BTreeMap::new();
    for r in &with {
        for (a, k) in &r.action_counts {
            *out.entry(a.clone()).or_insert(0.0) += *k as f64;
        }
    }
    for v in out.values_mut() {
        *v /= with.len() as f64;
    }
    out
}

/// A run's discounted return under its sweep point's objective (`reward`, the point's
/// [`crate::SweepPoint::hypothesis_reward`]): its discounted base reward (with
/// the true states) plus `sum_k gamma^k w rho_H(k)`, where `rho_H(k)` is the hypothesis reward
/// of step `k`'s transition as the MDH-BMDP pays it ([`mdh_core::HypothesisReward::weighted`]:
/// the negative entropy of `b_H` after the step, or the resolution-time reward at the step that
/// made the decision). This is the objective the planner maximises, so two planners are compared
/// on it as well as on base reward and success: a planner may rightly spend base reward to decide
/// earlier when `w` pays for it. `None` when the point's reward needs `b_H` at every step (negative
/// entropy) and the record holds no trace of them.
pub fn discounted_return(reward: &HypothesisReward, record: &RunRecord, gamma: f64) -> Option<f64> {
    let m = &record.metrics;
    if reward.kind() == HypothesisRewardKind::NegativeEntropy && record.trace.len() != m.steps {
        return None;
    }
    let decision = m.decision.as_ref().map(|d| Decision {
        hypothesis: d.hypothesis,
        t: d.t,
        probability: d.probability,
    });
    let decided_by = |t: usize| decision.filter(|d| d.t <= t);
    let t0 = record.trace.first().map_or(0, |s| s.t);
    let (mut total, mut discount) = (m.discounted_base_reward, 1.0);
    for k in 0..m.steps {
        let probs = record
            .trace
            .get(k)
            .map_or(&[][..], |s| s.hypothesis_probs.as_slice());
        let t = t0 + k;
        total += discount * reward.weighted(probs, t + 1, decided_by(t), decided_by(t + 1));
        discount *= gamma;
    }
    Some(total)
}

/// Summarises `records` (of any order) per sweep point of `spec`.
pub fn summarise(spec: &Spec, records: &[RunRecord]) -> Vec<SummaryRow> {
    spec.points
        .iter()
        .map(|p| {
            let rs: Vec<&RunRecord> = records.iter().filter(|r| r.point == p.index).collect();
            let n = rs.len();
            let pct = |k: usize| {
                if n == 0 {
                    0.0
                } else {
                    100.0 * k as f64 / n as f64
                }
            };
            let base: Vec<f64> = rs
                .iter()
                .map(|r| r.metrics.discounted_base_reward)
                .collect();
            let gamma = spec.problem.discount();
            let reward = p.hypothesis_reward(spec.rule).ok();
            let returns: Option<Vec<f64>> = rs
                .iter()
                .map(|r| discounted_return(reward.as_ref()?, r, gamma))
                .collect();
            let decide: Vec<f64> = rs
                .iter()
                .filter_map(|r| r.metrics.decision.as_ref().map(|d| d.t as f64))
                .collect();
            let changes: Vec<f64> = rs.iter().map(|r| r.metrics.plan_changes as f64).collect();
            let mean = |f: &dyn Fn(&RunRecord) -> f64| {
                if n == 0 {
                    0.0
                } else {
                    rs.iter().map(|r| f(r)).sum::<f64>() / n as f64
                }
            };
            let by_truth = (0..spec.hypotheses)
                .map(|h| {
                    let of_h: Vec<_> = rs
                        .iter()
                        .filter(|r| r.metrics.true_hypothesis == h)
                        .collect();
                    (!of_h.is_empty()).then(|| {
                        100.0 * of_h.iter().filter(|r| r.metrics.success_in_time).count() as f64
                            / of_h.len() as f64
                    })
                })
                .collect();
            SummaryRow {
                point: p.index,
                label: p.label(),
                reward: p.reward,
                weight: p.weight,
                runs: n,
                base_reward: MeanSem::of(&base),
                discounted_return: returns.as_deref().map(MeanSem::of),
                steps_to_decide: MeanSem::of(&decide),
                runs_with_decision: decide.len(),
                success_in_time_pct: pct(rs.iter().filter(|r| r.metrics.success_in_time).count()),
                success_late_pct: pct(rs.iter().filter(|r| r.metrics.success_late).count()),
                plan_changes: MeanSem::of(&changes),
                plan_time_ms: 1e3 * mean(&|r| r.metrics.mean_plan_time_s),
                queries_per_step: mean(&|r| r.metrics.mean_queries),
                run_seconds: rs.iter().map(|r| r.wall_time_s).sum(),
                success_in_time_by_truth: by_truth,
                actions_per_run: mean_action_counts(&rs),
            }
        })
        .collect()
}

/// The difference between two sweep points of one reward kind whose runs share their seeds (the
/// config's `common_seeds`): the later point minus the earlier, run by run, over the run indices
/// both have. Common seeds give both points of a pair the same true hypothesis, initial state and
/// random streams, so the paired standard errors are smaller than the unpaired ones wherever the
/// two points' runs are correlated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairedRow {
    /// The earlier point's label.
    pub from: String,
    /// The later point's label.
    pub to: String,
    /// The mean and SEM of the per-run difference of discounted base reward (`n`: the pairs).
    pub base_reward: MeanSem,
    /// The same for success in time, in percentage points (each run's difference is -100, 0 or
    /// 100).
    pub success_in_time_pp: MeanSem,
    /// The same for the discounted return under each point's own objective
    /// ([`discounted_return`]); `None` where a record cannot give its return.
    pub discounted_return: Option<MeanSem>,
    /// The correlation of the two points' base rewards over the pairs (NaN-free: 0 when either
    /// is constant): how much the pairing gains.
    pub base_correlation: f64,
}

/// One side of a pair: a sweep point's records by run index, with what prices its return.
struct Side<'a> {
    label: String,
    runs: std::collections::BTreeMap<usize, &'a RunRecord>,
    reward: Option<HypothesisReward>,
    gamma: f64,
}

impl<'a> Side<'a> {
    /// Point `point` of `spec`, its records among `records`, labelled `label`.
    fn of(spec: &Spec, point: usize, records: &'a [RunRecord], label: String) -> Self {
        Self {
            label,
            runs: records
                .iter()
                .filter(|r| r.point == point)
                .map(|r| (r.run, r))
                .collect(),
            reward: spec.points[point].hypothesis_reward(spec.rule).ok(),
            gamma: spec.problem.discount(),
        }
    }
}

/// `b` minus `a` over the run indices both have with the same seed; `None` without such a pair.
fn paired_row(a: &Side<'_>, b: &Side<'_>) -> Option<PairedRow> {
    let pairs: Vec<(&RunRecord, &RunRecord)> = a
        .runs
        .iter()
        .filter_map(|(run, x)| {
            b.runs
                .get(run)
                .filter(|y| y.seed == x.seed)
                .map(|y| (*x, *y))
        })
        .collect();
    if pairs.is_empty() {
        return None;
    }
    let base = |r: &RunRecord| r.metrics.discounted_base_reward;
    let hit = |r: &RunRecord| 100.0 * f64::from(u8::from(r.metrics.success_in_time));
    let diff = |f: &dyn Fn(&RunRecord) -> f64| -> Vec<f64> {
        pairs.iter().map(|(x, y)| f(y) - f(x)).collect()
    };
    let ret = |s: &Side<'_>, r: &RunRecord| discounted_return(s.reward.as_ref()?, r, s.gamma);
    let returns: Option<Vec<f64>> = pairs
        .iter()
        .map(|(x, y)| Some(ret(b, y)? - ret(a, x)?))
        .collect();
    let xs: Vec<f64> = pairs.iter().map(|(x, _)| base(x)).collect();
    let ys: Vec<f64> = pairs.iter().map(|(_, y)| base(y)).collect();
    Some(PairedRow {
        from: a.label.clone(),
        to: b.label.clone(),
        base_reward: MeanSem::of(&diff(&base)),
        success_in_time_pp: MeanSem::of(&diff(&hit)),
        discounted_return: returns.as_deref().map(MeanSem::of),
        base_correlation: correlation(&xs, &ys),
    })
}

/// The [`PairedRow`] of every two consecutive sweep points of the same reward kind (in sweep
/// order) when the spec's runs share their seeds across points; empty otherwise. Runs pair by run
/// index, and a pair counts only if both records carry the same seed.
pub fn paired_differences(spec: &Spec, records: &[RunRecord]) -> Vec<PairedRow> {
    if spec.seed_scheme() != mdh_sim::SeedScheme::Common {
        return Vec::new();
    }
    let mut out = Vec::new();
    for (i, a) in spec.points.iter().enumerate() {
        let Some(b) = spec.points[i + 1..].iter().find(|q| q.reward == a.reward) else {
            continue;
        };
        let side = |p: &crate::spec::SweepPoint| Side::of(spec, p.index, records, p.label());
        out.extend(paired_row(&side(a), &side(b)));
    }
    out
}

/// The [`PairedRow`]s of two experiments (`(name, spec, records)` each, as `mdh compare` loads
/// folders): `b` minus `a` for every sweep point label both have, over the runs of the same index
/// and the same seed. Two configs that differ in their planner or filter but not in their master
/// seed, sweep order or seed scheme give their points the same seeds, so a planner is compared
/// with another run by run; a label without a shared seed gives no row.
pub fn paired_between(
    a: (&str, &Spec, &[RunRecord]),
    b: (&str, &Spec, &[RunRecord]),
) -> Vec<PairedRow> {
    let (na, sa, ra) = a;
    let (nb, sb, rb) = b;
    sa.points
        .iter()
        .filter_map(|p| {
            let q = sb.points.iter().find(|q| q.label() == p.label())?;
            paired_row(
                &Side::of(sa, p.index, ra, format!("{na}: {}", p.label())),
                &Side::of(sb, q.index, rb, format!("{nb}: {}", q.label())),
            )
        })
        .collect()
}

/// The sample correlation of `xs` and `ys` (equal lengths); 0 when either has no spread.
fn correlation(xs: &[f64], ys: &[f64]) -> f64 {
    let n = xs.len() as f64;
    let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (x, y) in xs.iter().zip(ys) {
        sxy += (x - mx) * (y - my);
        sxx += (x - mx).powi(2);
        syy += (y - my).powi(2);
    }
    if sxx > 0.0 && syy > 0.0 {
        sxy / (sxx * syy).sqrt()
    } else {
        0.0
    }
}

/// The paired differences in Markdown: one line per [`PairedRow`].
pub fn paired_table(rows: &[PairedRow]) -> String {
    markdown_table(
        &[
            "from",
            "to",
            "pairs",
            "base reward",
            "success in time (pp)",
            "return",
            "base correlation",
        ],
        rows.iter().map(|r| {
            vec![
                r.from.clone(),
                r.to.clone(),
                r.base_reward.n.to_string(),
                ms(&r.base_reward, 2),
                ms(&r.success_in_time_pp, 1),
                r.discounted_return
                    .as_ref()
                    .map_or_else(|| "-".to_string(), |m| ms(m, 2)),
                // Rounded first, so that a correlation just below 0 prints as 0.00, not -0.00.
                format!("{:.2}", (r.base_correlation * 100.0).round() / 100.0 + 0.0),
            ]
        }),
    )
}

/// The metrics of an [`Agreement`], in its order.
pub const AGREEMENT_METRICS: [&str; 5] = [
    "base reward",
    "steps to decide",
    "success in time",
    "success late",
    "plan changes",
];

/// How far one summary row lies from another of the same label, metric by metric
/// ([`AGREEMENT_METRICS`]), in combined standard errors: `(to - from) / sqrt(SE_from^2 +
/// SE_to^2)`, the success rates with their binomial standard errors. For runs that do not share
/// seeds (or whose bits differ, as after a change of floating-point arithmetic) this is the test
/// that two versions of an experiment agree: `|z| <= 2` on every metric.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Agreement {
    /// The first experiment's row label.
    pub from: String,
    /// The later experiment's row label.
    pub to: String,
    /// The difference of each metric in combined SEs; `None` where it is undefined (no decision
    /// on either side for steps to decide, or different values with no spread on both sides).
    pub z: [Option<f64>; 5],
}

impl Agreement {
    /// The largest `|z|` over the metrics that have one (0 when none has).
    pub fn max_abs_z(&self) -> f64 {
        self.z.iter().flatten().fold(0.0f64, |m, z| m.max(z.abs()))
    }
}

/// `(b - a) / sqrt(SE_a^2 + SE_b^2)`: 0 when both are the same value with no spread, `None` when
/// they differ with none.
fn combined_z(a: &MeanSem, b: &MeanSem) -> Option<f64> {
    let se = (a.sem * a.sem + b.sem * b.sem).sqrt();
    if se > 0.0 {
        Some((b.mean - a.mean) / se)
    } else if a.mean == b.mean {
        Some(0.0)
    } else {
        None
    }
}

/// The [`Agreement`] of every row of `b` with the row of `a` of the same label (`(name, rows)`
/// each, the names prefixed to the labels); a label only one side has gives no row.
pub fn agreement(a: (&str, &[SummaryRow]), b: (&str, &[SummaryRow])) -> Vec<Agreement> {
    a.1.iter()
        .filter_map(|ra| {
            let rb = b.1.iter().find(|r| r.label == ra.label)?;
            let steps = if ra.runs_with_decision > 0 && rb.runs_with_decision > 0 {
                combined_z(&ra.steps_to_decide, &rb.steps_to_decide)
            } else if ra.runs_with_decision == rb.runs_with_decision {
                Some(0.0)
            } else {
                None
            };
            Some(Agreement {
                from: format!("{}: {}", a.0, ra.label),
                to: format!("{}: {}", b.0, rb.label),
                z: [
                    combined_z(&ra.base_reward, &rb.base_reward),
                    steps,
                    combined_z(&success_in_time(ra), &success_in_time(rb)),
                    combined_z(
                        &rate(ra.success_late_pct, ra.runs),
                        &rate(rb.success_late_pct, rb.runs),
                    ),
                    combined_z(&ra.plan_changes, &rb.plan_changes),
                ],
            })
        })
        .collect()
}

/// The [`Agreement`]s in Markdown: one line per row, each metric's difference in combined SEs
/// (`n/a` where undefined) and the largest defined `|z|`.
pub fn agreement_table(rows: &[Agreement]) -> String {
    let z = |z: Option<f64>| z.map_or_else(|| "n/a".to_string(), |z| format!("{:+.2}", z + 0.0));
    let mut header = vec!["from", "to"];
    header.extend(AGREEMENT_METRICS);
    header.push("largest |z|");
    markdown_table(
        &header,
        rows.iter().map(|r| {
            let mut cells = vec![r.from.clone(), r.to.clone()];
            cells.extend(r.z.iter().map(|&v| z(v)));
            cells.push(format!("{:.2}", r.max_abs_z()));
            cells
        }),
    )
}

/// `summary.csv`: one line per sweep point (written with the `csv` crate, so a label with a comma
/// or a quote stays one field).
pub fn to_csv(rows: &[SummaryRow]) -> Result<String, ExperimentError> {
    let mut w = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    let header = [
        "point",
        "label",
        "reward",
        "weight",
        "runs",
        "base_reward_mean",
        "base_reward_sem",
        "steps_to_decide_mean",
        "steps_to_decide_sem",
        "runs_with_decision",
        "success_in_time_pct",
        "success_late_pct",
        "plan_changes_mean",
        "plan_changes_sem",
        "plan_time_ms",
        "queries_per_step",
        "discounted_return_mean",
        "discounted_return_sem",
    ];
    let actions = action_labels(rows.iter().flat_map(|r| r.actions_per_run.keys()));
    let bad = |e: csv::Error| ExperimentError::Mismatch(format!("summary.csv: {e}"));
    w.write_record(
        header
            .iter()
            .map(|h| h.to_string())
            .chain(actions.iter().map(|a| format!("actions_per_run:{a}"))),
    )
    .map_err(bad)?;
    for r in rows {
        let counts = actions.iter().map(|a| {
            r.actions_per_run
                .get(a)
                .map_or_else(|| "0".to_string(), f64::to_string)
        });
        let fields = [
            r.point.to_string(),
            r.label.clone(),
            r.reward.to_string(),
            r.weight.to_string(),
            r.runs.to_string(),
            r.base_reward.mean.to_string(),
            r.base_reward.sem.to_string(),
            r.steps_to_decide.mean.to_string(),
            r.steps_to_decide.sem.to_string(),
            r.runs_with_decision.to_string(),
            r.success_in_time_pct.to_string(),
            r.success_late_pct.to_string(),
            r.plan_changes.mean.to_string(),
            r.plan_changes.sem.to_string(),
            r.plan_time_ms.to_string(),
            r.queries_per_step.to_string(),
            r.discounted_return
                .map_or_else(String::new, |m| m.mean.to_string()),
            r.discounted_return
                .map_or_else(String::new, |m| m.sem.to_string()),
        ];
        w.write_record(fields.into_iter().chain(counts))
            .map_err(bad)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| ExperimentError::Mismatch(format!("summary.csv: {e}")))?;
    String::from_utf8(bytes).map_err(|e| ExperimentError::Mismatch(format!("summary.csv: {e}")))
}

/// The distinct action labels among `labels`, sorted.
fn action_labels<'a>(labels: impl Iterator<Item = &'a String>) -> Vec<String> {
    let set: std::collections::BTreeSet<&String> = labels.collect();
    set.into_iter().cloned().collect()
}

/// `runs.csv`: one row per run (sorted by sweep point and run), its metrics as columns and one
/// column per action with the number of times the run took it, for pandas or R.
pub fn runs_csv(records: &[RunRecord]) -> Result<String, ExperimentError> {
    let bad = |e: csv::Error| ExperimentError::Mismatch(format!("runs.csv: {e}"));
    let mut w = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    let actions = action_labels(records.iter().flat_map(|r| r.action_counts.keys()));
    let header = [
        "point",
        "label",
        "reward",
        "weight",
        "run",
        "seed",
        "true_hypothesis",
        "steps",
        "discounted_base_reward",
        "total_base_reward",
        "decided",
        "decision_t",
        "decided_hypothesis",
        "decision_probability",
        "success_in_time",
        "success_late",
        "plan_changes",
        "mean_queries",
        "mean_plan_time_s",
        "recoveries",
        "wall_time_s",
    ];
    w.write_record(
        header
            .iter()
            .map(|h| h.to_string())
            .chain(actions.iter().map(|a| format!("action:{a}"))),
    )
    .map_err(bad)?;
    let mut sorted: Vec<&RunRecord> = records.iter().collect();
    sorted.sort_by_key(|r| (r.point, r.run));
    for r in sorted {
        let m = &r.metrics;
        let d = m.decision.as_ref();
        let opt = |v: Option<String>| v.unwrap_or_default();
        let fields = [
            r.point.to_string(),
            r.label.clone(),
            r.reward.to_string(),
            r.weight.to_string(),
            r.run.to_string(),
            r.seed.to_string(),
            m.true_hypothesis.to_string(),
            m.steps.to_string(),
            m.discounted_base_reward.to_string(),
            m.total_base_reward.to_string(),
            d.is_some().to_string(),
            opt(d.map(|d| d.t.to_string())),
            opt(d.map(|d| d.hypothesis.to_string())),
            opt(d.map(|d| d.probability.to_string())),
            m.success_in_time.to_string(),
            m.success_late.to_string(),
            m.plan_changes.to_string(),
            m.mean_queries.to_string(),
            m.mean_plan_time_s.to_string(),
            m.recoveries.to_string(),
            r.wall_time_s.to_string(),
        ];
        let counts = actions
            .iter()
            .map(|a| r.action_counts.get(a).copied().unwrap_or(0).to_string());
        w.write_record(fields.into_iter().chain(counts))
            .map_err(bad)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| ExperimentError::Mismatch(format!("runs.csv: {e}")))?;
    String::from_utf8(bytes).map_err(|e| ExperimentError::Mismatch(format!("runs.csv: {e}")))
}

/// Steps to decide as `mean (SEM)`, or `n/a` when no run decided.
pub fn steps_cell(r: &SummaryRow) -> String {
    if r.runs_with_decision == 0 {
        "n/a".into()
    } else {
        ms(&r.steps_to_decide, 2)
    }
}

/// `mean (SEM)` with `digits` decimals, as every table writes it.
pub fn ms(m: &MeanSem, digits: usize) -> String {
    format!("{:.*} ({:.*})", digits, m.mean, digits, m.sem)
}

/// A Markdown table: the header line, the `|---|` line, one line per row (each row as many cells
/// as the header; a cell's text is written as it is).
pub fn markdown_table<R: AsRef<[String]>>(
    header: &[&str],
    rows: impl IntoIterator<Item = R>,
) -> String {
    let mut s = format!(
        "| {} |\n|{}\n",
        header.join(" | "),
        "---|".repeat(header.len())
    );
    for r in rows {
        let _ = writeln!(s, "| {} |", r.as_ref().join(" | "));
    }
    s
}

/// `summary.md`: the results table (mean (SEM)), success in time by true hypothesis, the actions
/// taken, and the `paired` differences of a config with common seeds
/// ([`paired_differences`]); `missing` runs of the config not in the folder are stated at the
/// top.
pub fn to_markdown(
    spec: &Spec,
    rows: &[SummaryRow],
    paired: &[PairedRow],
    missing: usize,
) -> String {
    let mut s = format!(
        "# {}\n\nConfig hash `{}`; {} runs per point; decision at b_H >= {} by tau = {} steps. \
         Steps to decide: mean over the runs with a decision (their count in its own column).\n\n",
        spec.config.name,
        spec.hash,
        spec.config.runs,
        spec.rule.threshold(),
        spec.rule.tau()
    );
    if missing > 0 {
        let total = spec.points.len() * spec.config.runs;
        let _ = write!(
            s,
            "**Incomplete:** {} of the config's {total} runs are in the folder ({missing} \
             missing); each row's `runs` column says how many it summarises.\n\n",
            total - missing
        );
    }
    s.push_str(&table(rows));
    s.push_str("\nSuccess in time (%) by true hypothesis:\n\n| rho_H |");
    for h in 0..spec.hypotheses {
        let _ = write!(s, " H{} |", h + 1);
    }
    s.push_str("\n|---|");
    s.push_str(&"---|".repeat(spec.hypotheses));
    s.push('\n');
    for r in rows {
        let _ = write!(s, "| {} |", r.label);
        for v in &r.success_in_time_by_truth {
            match v {
                Some(p) => {
                    let _ = write!(s, " {p:.0} |");
                }
                None => s.push_str(" - |"),
            }
        }
        s.push('\n');
    }
    let actions = action_labels(rows.iter().flat_map(|r| r.actions_per_run.keys()));
    if !actions.is_empty() {
        s.push_str("\nActions taken per run (mean):\n\n| rho_H |");
        for a in &actions {
            let _ = write!(s, " {a} |");
        }
        s.push_str("\n|---|");
        s.push_str(&"---|".repeat(actions.len()));
        s.push('\n');
        for r in rows {
            let _ = write!(s, "| {} |", r.label);
            for a in &actions {
                let _ = write!(
                    s,
                    " {:.2} |",
                    r.actions_per_run.get(a).copied().unwrap_or(0.0)
                );
            }
            s.push('\n');
        }
    }
    if !paired.is_empty() {
        s.push_str(
            "\nPaired differences on common seeds (`common_seeds`): the later sweep point of a \
             reward kind minus the earlier one, run by run over the shared seeds, mean (SEM):\n\n",
        );
        s.push_str(&paired_table(paired));
    }
    s
}

/// The results table in Markdown (what `mdh run` prints).
pub fn table(rows: &[SummaryRow]) -> String {
    markdown_table(
        &[
            "rho_H",
            "runs",
            "base reward",
            "steps to decide",
            "decided",
            "success in time %",
            "success late %",
            "plan changes",
            "plan ms/step",
        ],
        rows.iter().map(|r| {
            vec![
                r.label.clone(),
                r.runs.to_string(),
                ms(&r.base_reward, 2),
                steps_cell(r),
                r.runs_with_decision.to_string(),
                format!("{:.0}", r.success_in_time_pct),
                format!("{:.0}", r.success_late_pct),
                ms(&r.plan_changes, 2),
                format!("{:.1}", r.plan_time_ms),
            ]
        }),
    )
}

/// Our rows beside the reference rows: each reference row, then ours for the same (reward, w) if
/// the sweep has it, with the base-reward difference in combined SEMs.
pub fn compare(reference: &Reference, rows: &[SummaryRow]) -> String {
    let mut s = String::from(
        "| rho_H | source | base reward | steps to decide | success in time % | success late % | base diff / combined SEM |\n\
         |---|---|---|---|---|---|---|\n",
    );
    if reference.rows.is_empty() {
        return format!("({} has no rows)\n", reference.source);
    }
    for p in reference.rows {
        let label = point_label(p.reward, p.weight);
        let steps = p
            .steps_to_decide
            .map_or("n/a".to_string(), |(m, e)| format!("{m:.1} ({e:.2})"));
        let _ = writeln!(
            s,
            "| {label} | paper | {:.1} ({:.2}) | {steps} | {:.0} | {:.0} | |",
            p.base_reward.0, p.base_reward.1, p.success_in_time_pct, p.success_late_pct
        );
        match rows
            .iter()
            .find(|r| r.reward == p.reward && r.weight == p.weight)
        {
            Some(r) => {
                let comb = (r.base_reward.sem.powi(2) + p.base_reward.1.powi(2)).sqrt();
                let diff = if comb > 0.0 {
                    format!("{:+.1}", (r.base_reward.mean - p.base_reward.0) / comb)
                } else {
                    format!("{:+.2} (abs)", r.base_reward.mean - p.base_reward.0)
                };
                let _ = writeln!(
                    s,
                    "| {label} | ours ({} runs) | {} | {} | {:.0} | {:.0} | {diff} |",
                    r.runs,
                    ms(&r.base_reward, 2),
                    steps_cell(r),
                    r.success_in_time_pct,
                    r.success_late_pct
                );
            }
            None => {
                let _ = writeln!(s, "| {label} | ours | (not in this sweep) | | | | |");
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_sem_by_hand() {
        let m = MeanSem::of(&[1.0, 2.0, 3.0, 6.0]);
        assert_eq!(m.mean, 3.0);
        // sample variance (4 + 1 + 0 + 9) / 3 = 14/3; SEM = sqrt(14/3 / 4)
        assert!((m.sem - (14.0f64 / 12.0).sqrt()).abs() < 1e-15);
        assert_eq!(MeanSem::of(&[]).mean, 0.0);
        assert_eq!(MeanSem::of(&[5.0]).sem, 0.0);
    }

    /// A record of `steps` steps with discounted base reward -1, `b_H` = `probs` after every step
    /// (no trace when `probs` is `None`) and a decision at belief step `decided_at`.
    fn record(steps: usize, probs: Option<Vec<f64>>, decided_at: Option<usize>) -> RunRecord {
        let trace = probs.map_or_else(Vec::new, |p| {
            (0..steps)
                .map(|t| crate::record::StepRecord {
                    t,
                    action: "a".into(),
                    observation: serde_json::Value::Null,
                    base_reward: 0.0,
                    hypothesis_probs: p.clone(),
                    root: vec![],
                    queries: 0,
                    plan_time_s: 0.0,
                    plan_change: None,
                    recoveries: 0,
                })
                .collect()
        });
        RunRecord {
            config_hash: String::new(),
            point: 0,
            label: String::new(),
            reward: HypothesisRewardKind::None,
            weight: 0.0,
            run: 0,
            seed: 0,
            metrics: mdh_sim::EpisodeMetrics {
                true_hypothesis: 0,
                steps,
                discounted_base_reward: -1.0,
                total_base_reward: -1.0,
                decision: decided_at.map(|t| mdh_sim::DecisionRecord {
                    t,
                    hypothesis: 0,
                    probability: 0.9,
                    correct: true,
                    in_time: t <= 4,
                }),
                success_in_time: false,
                success_late: false,
                probs_at_decision: None,
                final_probs: vec![1.0],
                plan_changes: 0,
                mean_plan_time_s: 0.0,
                mean_queries: 0.0,
                recoveries: 0,
            },
            trace,
            action_counts: Default::default(),
            wall_time_s: 0.0,
        }
    }

    fn point(kind: HypothesisRewardKind, w: f64) -> HypothesisReward {
        let rule = mdh_core::DecisionRule::new(0.2, 4).unwrap();
        HypothesisReward::new(kind, w, rule).unwrap()
    }

    #[test]
    fn discounted_return_by_hand() {
        use HypothesisRewardKind::{NegativeEntropy, ResolutionTime};
        let g = 0.5;
        // Resolution time, w 10, decided at belief step 3 (the transition of step 2): -1 + 10 g^2.
        let res = point(ResolutionTime, 10.0);
        let r = discounted_return(&res, &record(6, None, Some(3)), g).unwrap();
        assert!((r - (-1.0 + 10.0 * 0.25)).abs() < 1e-12, "{r}");
        // Decided after tau = 4: no resolution reward; decided in the initial belief: none either.
        assert_eq!(
            discounted_return(&res, &record(6, None, Some(5)), g),
            Some(-1.0)
        );
        assert_eq!(
            discounted_return(&res, &record(6, None, Some(0)), g),
            Some(-1.0)
        );
        assert_eq!(
            discounted_return(&res, &record(6, None, None), g),
            Some(-1.0)
        );
        // Negative entropy, w 2, b_H = (0.5, 0.5) after both steps: -1 + 2 (-ln 2) (1 + g).
        let ent = point(NegativeEntropy, 2.0);
        let r = discounted_return(&ent, &record(2, Some(vec![0.5, 0.5]), None), g).unwrap();
        let want = -1.0 - 2.0 * std::f64::consts::LN_2 * 1.5;
        assert!((r - want).abs() < 1e-12, "{r} against {want}");
        // Without a trace the entropy is unknown.
        assert_eq!(discounted_return(&ent, &record(2, None, None), g), None);
        // No hypothesis reward: the discounted base reward.
        assert_eq!(
            discounted_return(
                &point(HypothesisRewardKind::None, 0.0),
                &record(2, None, Some(1)),
                g
            ),
            Some(-1.0)
        );
    }

    #[test]
    fn csv_has_one_line_per_row_and_quotes_what_needs_it() {
        let mut row = sample_row();
        row.label = "a, \"b\"".into();
        let text = to_csv(&[row.clone(), sample_row()]).unwrap();
        assert_eq!(text.lines().count(), 3);
        assert!(
            text.lines()
                .nth(1)
                .unwrap()
                .starts_with("0,\"a, \"\"b\"\"\",none,0,50,")
        );
        assert!(
            text.lines()
                .nth(2)
                .unwrap()
                .starts_with("0,none,none,0,50,")
        );
    }
}

#[cfg(test)]
fn sample_row() -> SummaryRow {
    SummaryRow {
        point: 0,
        label: "none".into(),
        reward: HypothesisRewardKind::None,
        weight: 0.0,
        runs: 50,
        // 52.9 - 2 * sqrt(0.84^2 + 0.84^2) = 52.9 - 2.376: a -2.0 SEM difference from the row
        // below.
        base_reward: MeanSem {
            mean: 52.9 - 2.0 * (2.0f64 * 0.84 * 0.84).sqrt(),
            sem: 0.84,
            n: 50,
        },
        discounted_return: None,
        steps_to_decide: MeanSem {
            mean: 20.0,
            sem: 1.0,
            n: 40,
        },
        runs_with_decision: 40,
        success_in_time_pct: 50.0,
        success_late_pct: 60.0,
        plan_changes: MeanSem {
            mean: 0.0,
            sem: 0.0,
            n: 50,
        },
        plan_time_ms: 1.0,
        queries_per_step: 1000.0,
        run_seconds: 1.0,
        success_in_time_by_truth: vec![],
        actions_per_run: Default::default(),
    }
}

#[cfg(test)]
mod agreement_tests {
    use super::*;

    #[test]
    fn agreement_is_the_difference_in_combined_standard_errors() {
        let a = sample_row();
        // the same row agrees exactly
        let same = agreement(
            ("a", std::slice::from_ref(&a)),
            ("b", std::slice::from_ref(&a)),
        );
        assert_eq!(same.len(), 1);
        assert_eq!(same[0].z, [Some(0.0); 5]);
        assert_eq!(same[0].max_abs_z(), 0.0);
        // shifts of known size on every metric
        let mut b = a.clone();
        b.base_reward.mean += 2.0 * (2.0f64 * 0.84 * 0.84).sqrt();
        b.steps_to_decide.mean -= 2.0f64.sqrt(); // SEs 1 and 1: -1 combined SE
        b.success_in_time_pct = 60.0; // SEs 7.07 and 6.93
        b.plan_changes.mean = 1.0; // no spread on either side
        let r = &agreement(
            ("a", std::slice::from_ref(&a)),
            ("b", std::slice::from_ref(&b)),
        )[0];
        assert_eq!((r.from.as_str(), r.to.as_str()), ("a: none", "b: none"));
        assert!((r.z[0].unwrap() - 2.0).abs() < 1e-12);
        assert!((r.z[1].unwrap() + 1.0).abs() < 1e-12);
        let se = (binomial_se(50.0, 50).powi(2) + binomial_se(60.0, 50).powi(2)).sqrt();
        assert!((r.z[2].unwrap() - 10.0 / se).abs() < 1e-12);
        assert_eq!(r.z[3], Some(0.0));
        assert_eq!(r.z[4], None);
        assert!((r.max_abs_z() - 2.0).abs() < 1e-12);
        let table = agreement_table(std::slice::from_ref(r));
        assert!(
            table.contains("| a: none | b: none | +2.00 | -1.00 |"),
            "{table}"
        );
        assert!(table.ends_with("| n/a | 2.00 |\n"), "{table}");
        // no decision on one side: steps to decide undefined, the rest still compared
        b.plan_changes.mean = 0.0;
        b.runs_with_decision = 0;
        let r = &agreement(("a", std::slice::from_ref(&a)), ("b", &[b]))[0];
        assert_eq!(r.z[1], None);
        assert_eq!(r.z[4], Some(0.0));
        assert!((r.max_abs_z() - 2.0).abs() < 1e-12);
        // a label only one side has gives no row
        let mut c = a.clone();
        c.label = "other".into();
        assert!(agreement(("a", &[a]), ("c", &[c])).is_empty());
    }
}

#[cfg(test)]
mod compare_tests {
    use super::*;
    use crate::reference::ReferenceRow;

    #[test]
    fn comparison_reports_the_difference_in_combined_sems() {
        const ROWS: &[ReferenceRow] = &[
            ReferenceRow {
                reward: HypothesisRewardKind::None,
                weight: 0.0,
                base_reward: (52.9, 0.84),
                steps_to_decide: Some((30.5, 2.94)),
                success_in_time_pct: 34.0,
                success_late_pct: 62.0,
            },
            ReferenceRow {
                reward: HypothesisRewardKind::ResolutionTime,
                weight: 50.0,
                base_reward: (51.3, 0.83),
                steps_to_decide: None,
                success_in_time_pct: 84.0,
                success_late_pct: 84.0,
            },
        ];
        let reference = Reference {
            source: "a test table",
            rows: ROWS,
        };
        let s = compare(&reference, &[sample_row()]);
        assert!(
            s.contains("| none | paper | 52.9 (0.84) | 30.5 (2.94) | 34 | 62 |"),
            "{s}"
        );
        assert!(
            s.contains("| none | ours (50 runs) | 50.52 (0.84) | 20.00 (1.00) | 50 | 60 | -2.0 |"),
            "{s}"
        );
        // Rows of the reference that the sweep lacks are listed as such.
        assert_eq!(s.matches("(not in this sweep)").count(), 1);
        assert!(
            compare(
                &Reference {
                    source: "nothing",
                    rows: &[]
                },
                &[]
            )
            .contains("no rows")
        );
    }
}

/// A row's success in time (%) with its binomial standard error `100 sqrt(p (1 - p) / n)`, for
/// plots and comparisons.
pub fn success_in_time(r: &SummaryRow) -> MeanSem {
    rate(r.success_in_time_pct, r.runs)
}

/// A rate of `pct` % over `n` runs with its binomial standard error ([`binomial_se`]).
pub fn rate(pct: f64, n: usize) -> MeanSem {
    MeanSem {
        mean: pct,
        sem: binomial_se(pct, n),
        n,
    }
}

/// The binomial standard error, in percentage points, of a rate of `pct` % over `n` runs.
pub fn binomial_se(pct: f64, n: usize) -> f64 {
    let p = pct / 100.0;
    100.0 * (p * (1.0 - p) / n.max(1) as f64).sqrt()
}
