//! Summaries of the runs of each sweep point (`summary.csv`, `summary.md`) and the comparison with
//! the paper's Table 1.

use crate::config::{Spec, point_label};
use crate::runner::RunRecord;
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
        let mean = xs.iter().sum::<f64>() / n as f64;
        let sem = if n < 2 {
            0.0
        } else {
            let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            (var / n as f64).sqrt()
        };
        Self { mean, sem, n }
    }
}

/// The summary of one sweep point.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SummaryRow {
    /// Sweep point index.
    pub point: usize,
    /// Label (e.g. `resolution_time w=50`).
    pub label: String,
    /// Reward kind.
    pub reward: String,
    /// Weight `w`.
    pub weight: f64,
    /// Runs summarised.
    pub runs: usize,
    /// Discounted base reward with the true states.
    pub base_reward: MeanSem,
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
                reward: p.reward.clone(),
                weight: p.weight,
                runs: n,
                base_reward: MeanSem::of(&base),
                steps_to_decide: MeanSem::of(&decide),
                runs_with_decision: decide.len(),
                success_in_time_pct: pct(rs.iter().filter(|r| r.metrics.success_in_time).count()),
                success_late_pct: pct(rs.iter().filter(|r| r.metrics.success_late).count()),
                plan_changes: MeanSem::of(&changes),
                plan_time_ms: 1e3 * mean(&|r| r.metrics.mean_plan_time_s),
                queries_per_step: mean(&|r| r.metrics.mean_queries),
                run_seconds: rs.iter().map(|r| r.wall_time_s).sum(),
                success_in_time_by_truth: by_truth,
            }
        })
        .collect()
}

/// `summary.csv`: one line per sweep point.
pub fn to_csv(rows: &[SummaryRow]) -> String {
    let mut s = String::from(
        "point,label,reward,weight,runs,base_reward_mean,base_reward_sem,steps_to_decide_mean,\
         steps_to_decide_sem,runs_with_decision,success_in_time_pct,success_late_pct,\
         plan_changes_mean,plan_changes_sem,plan_time_ms,queries_per_step\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.point,
            r.label,
            r.reward,
            r.weight,
            r.runs,
            r.base_reward.mean,
            r.base_reward.sem,
            r.steps_to_decide.mean,
            r.steps_to_decide.sem,
            r.runs_with_decision,
            r.success_in_time_pct,
            r.success_late_pct,
            r.plan_changes.mean,
            r.plan_changes.sem,
            r.plan_time_ms,
            r.queries_per_step
        );
    }
    s
}

fn ms(m: &MeanSem, digits: usize) -> String {
    format!("{:.*} ({:.*})", digits, m.mean, digits, m.sem)
}

/// `summary.md`: the results table (mean (SEM)), and success in time by true hypothesis.
pub fn to_markdown(spec: &Spec, rows: &[SummaryRow]) -> String {
    let mut s = format!(
        "# {}\n\nConfig hash `{}`; {} runs per point; decision at b_H >= {} by tau = {} steps. \
         Steps to decide: mean over the runs with a decision (their count in its own column).\n\n",
        spec.config.name,
        spec.hash,
        spec.config.runs,
        spec.rule.threshold(),
        spec.rule.tau()
    );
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
    s
}

/// The results table in Markdown (what `mdh run` prints).
pub fn table(rows: &[SummaryRow]) -> String {
    let mut s = String::from(
        "| rho_H | runs | base reward | steps to decide | decided | success in time % | success late % | plan changes | plan ms/step |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {:.0} | {:.0} | {} | {:.1} |",
            r.label,
            r.runs,
            ms(&r.base_reward, 2),
            if r.runs_with_decision == 0 {
                "n/a".into()
            } else {
                ms(&r.steps_to_decide, 2)
            },
            r.runs_with_decision,
            r.success_in_time_pct,
            r.success_late_pct,
            ms(&r.plan_changes, 2),
            r.plan_time_ms
        );
    }
    s
}

/// One row of the paper's Table 1 (mean (SEM) over 50 runs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperRow {
    /// Problem (`vdptrack` or `sda`).
    pub problem: &'static str,
    /// Reward kind (config name).
    pub reward: &'static str,
    /// Weight `w`.
    pub weight: f64,
    /// Base reward mean and SEM.
    pub base_reward: (f64, f64),
    /// Steps to decide mean and SEM (`None`: n/a).
    pub steps_to_decide: Option<(f64, f64)>,
    /// Success in time, percent.
    pub success_in_time_pct: f64,
    /// Success late, percent.
    pub success_late_pct: f64,
}

/// The paper's Table 1.
pub const PAPER_TABLE1: &[PaperRow] = &[
    PaperRow {
        problem: "vdptrack",
        reward: "none",
        weight: 0.0,
        base_reward: (52.9, 0.84),
        steps_to_decide: Some((30.5, 2.94)),
        success_in_time_pct: 34.0,
        success_late_pct: 62.0,
    },
    PaperRow {
        problem: "vdptrack",
        reward: "resolution_time",
        weight: 50.0,
        base_reward: (51.3, 0.83),
        steps_to_decide: Some((12.2, 0.85)),
        success_in_time_pct: 84.0,
        success_late_pct: 84.0,
    },
    PaperRow {
        problem: "vdptrack",
        reward: "resolution_time",
        weight: 75.0,
        base_reward: (50.1, 0.74),
        steps_to_decide: Some((12.1, 0.81)),
        success_in_time_pct: 86.0,
        success_late_pct: 88.0,
    },
    PaperRow {
        problem: "vdptrack",
        reward: "entropy",
        weight: 50.0,
        base_reward: (46.0, 0.66),
        steps_to_decide: Some((14.2, 1.11)),
        success_in_time_pct: 76.0,
        success_late_pct: 80.0,
    },
    PaperRow {
        problem: "sda",
        reward: "none",
        weight: 0.0,
        base_reward: (0.0, 0.0),
        steps_to_decide: None,
        success_in_time_pct: 0.0,
        success_late_pct: 0.0,
    },
    PaperRow {
        problem: "sda",
        reward: "resolution_time",
        weight: 150.0,
        base_reward: (-8.2, 0.27),
        steps_to_decide: Some((14.3, 0.93)),
        success_in_time_pct: 90.0,
        success_late_pct: 90.0,
    },
    PaperRow {
        problem: "sda",
        reward: "entropy",
        weight: 150.0,
        base_reward: (-13.6, 0.23),
        steps_to_decide: Some((13.2, 1.18)),
        success_in_time_pct: 80.0,
        success_late_pct: 80.0,
    },
];

/// Our rows beside the paper's Table 1 rows of `problem`: each paper row, then ours for the same
/// (reward, w) if the sweep has it, with the base-reward difference in combined SEMs.
pub fn compare_paper(problem: &str, rows: &[SummaryRow]) -> String {
    let mut s = String::from(
        "| rho_H | source | base reward | steps to decide | success in time % | success late % | base diff / combined SEM |\n\
         |---|---|---|---|---|---|---|\n",
    );
    let paper: Vec<_> = PAPER_TABLE1
        .iter()
        .filter(|p| p.problem == problem)
        .collect();
    if paper.is_empty() {
        return format!("(the paper's Table 1 has no rows for problem {problem:?})\n");
    }
    for p in paper {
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
                    if r.runs_with_decision == 0 {
                        "n/a".into()
                    } else {
                        ms(&r.steps_to_decide, 2)
                    },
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

    #[test]
    fn paper_table_has_every_row() {
        assert_eq!(
            PAPER_TABLE1
                .iter()
                .filter(|r| r.problem == "vdptrack")
                .count(),
            4
        );
        assert_eq!(
            PAPER_TABLE1.iter().filter(|r| r.problem == "sda").count(),
            3
        );
        assert!(compare_paper("toy", &[]).contains("no rows"));
    }
}

#[cfg(test)]
mod compare_tests {
    use super::*;

    #[test]
    fn comparison_reports_the_difference_in_combined_sems() {
        let row = SummaryRow {
            point: 0,
            label: "none".into(),
            reward: "none".into(),
            weight: 0.0,
            runs: 50,
            // 52.9 - 2 * sqrt(0.84^2 + 0.84^2) = 52.9 - 2.376: a -2.0 SEM difference.
            base_reward: MeanSem {
                mean: 52.9 - 2.0 * (2.0f64 * 0.84 * 0.84).sqrt(),
                sem: 0.84,
                n: 50,
            },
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
        };
        let s = compare_paper("vdptrack", &[row]);
        assert!(
            s.contains("| none | paper | 52.9 (0.84) | 30.5 (2.94) | 34 | 62 |"),
            "{s}"
        );
        assert!(
            s.contains("| none | ours (50 runs) | 50.52 (0.84) | 20.00 (1.00) | 50 | 60 | -2.0 |"),
            "{s}"
        );
        // Rows of the paper that the sweep lacks are listed as such.
        assert_eq!(s.matches("(not in this sweep)").count(), 3);
    }
}
