//! Published results a problem can declare (e.g. the paper's Table 1 rows), to print beside
//! ours (`mdh run --compare paper`); the comparison itself is [`crate::reports::results::compare`].

use mdh_core::HypothesisRewardKind;

/// One published result row to compare with: a (reward, w) sweep point's mean (SEM) figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceRow {
    /// Reward kind.
    pub reward: HypothesisRewardKind,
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

/// Published results of a problem (e.g. the paper's Table 1 rows), printed beside ours by
/// `--compare paper`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// Where the rows come from (e.g. `the paper's Table 1`).
    pub source: &'static str,
    /// The rows.
    pub rows: &'static [ReferenceRow],
}
