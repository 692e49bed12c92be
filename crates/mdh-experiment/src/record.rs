//! What `runs.jsonl` holds: one [`RunRecord`] per (sweep point, run), with its episode metrics
//! and, optionally, its per-step trace (recorded by `run`'s trace observer). Plain data: the check
//! of a record against its spec is [`crate::spec::check_record`].

use mdh_core::HypothesisRewardKind;
use mdh_sim::{EpisodeMetrics, Unit};
use serde::{Deserialize, Serialize};

/// Root statistics of one action after a planning call.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RootStat {
    /// The action's label.
    pub action: String,
    /// Visit count `N(b, a)`.
    pub n: u64,
    /// Value estimate `Q(b, a)`.
    pub q: f64,
}

/// One step of an episode, as recorded in the trace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Step index `t` of the belief the action was planned from (0 = initial belief).
    pub t: usize,
    /// The action taken.
    pub action: String,
    /// Summary of the observation received.
    pub observation: serde_json::Value,
    /// The base reward with the true state, `R(s_t, a, s_{t+1}, o)` (undiscounted).
    pub base_reward: f64,
    /// `b_H` after the update with this step's observation.
    pub hypothesis_probs: Vec<f64>,
    /// The planner's root statistics.
    pub root: Vec<RootStat>,
    /// Tree queries the planner performed.
    pub queries: u64,
    /// Wall-clock planning time in seconds (the only non-deterministic field).
    pub plan_time_s: f64,
    /// Whether the action changed the nominal plan (`None` when the problem has none).
    pub plan_change: Option<bool>,
    /// Number of filter recoveries in this step's update (all hypotheses).
    pub recoveries: usize,
}

/// How often each action was taken in an episode, by the problem's action labels.
pub type ActionCounts = std::collections::BTreeMap<String, usize>;

/// What one episode produced: its metrics, its per-step trace (empty when not recorded) and how
/// often it took each action.
pub type EpisodeOutput = (EpisodeMetrics, Vec<StepRecord>, ActionCounts);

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
    pub reward: HypothesisRewardKind,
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
    /// How often each action was taken, by the problem's action labels (recorded whether or not
    /// the trace is; absent in records written before it was, which then count as empty).
    #[serde(default, skip_serializing_if = "ActionCounts::is_empty")]
    pub action_counts: ActionCounts,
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
