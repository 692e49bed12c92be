//! What `runs.jsonl` holds: one [`RunRecord`] per (sweep point, run), with its episode metrics
//! and, optionally, its per-step trace recorded by the trace observer of `run`.

use crate::problem::Labels;
use mdh_core::{HypothesisRewardKind, MdhBmdp, Pomdp, Updater};
use mdh_sim::{EpisodeMetrics, Observer, SimError, Step, Unit};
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

/// Records every step of an episode of the MDH-BMDP (POMDPs.jl's `HistoryRecorder`), with the
/// problem's labels, when enabled; counts the actions taken in any case.
pub(crate) struct TraceRecorder<'a, M: Pomdp> {
    labels: &'a dyn Labels<M>,
    enabled: bool,
    steps: Vec<StepRecord>,
    counts: ActionCounts,
}

impl<'a, M: Pomdp> TraceRecorder<'a, M> {
    pub fn new(labels: &'a dyn Labels<M>, enabled: bool) -> Self {
        Self {
            labels,
            enabled,
            steps: Vec::new(),
            counts: ActionCounts::new(),
        }
    }

    /// The recorded steps and the action counts.
    pub fn into_parts(self) -> (Vec<StepRecord>, ActionCounts) {
        (self.steps, self.counts)
    }
}

impl<M: Pomdp, U: Updater<Model = M>> Observer<M, MdhBmdp<U>> for TraceRecorder<'_, M> {
    fn on_step(&mut self, step: &Step<'_, M, MdhBmdp<U>>) -> Result<(), SimError> {
        *self
            .counts
            .entry(self.labels.action_label(step.action))
            .or_default() += 1;
        if !self.enabled {
            return Ok(());
        }
        let t = step.belief.t();
        let root = step
            .plan
            .root
            .iter()
            .map(|r| RootStat {
                action: self.labels.action_label(&r.action),
                n: r.visits,
                // An unvisited action's Q may be the planner's -inf/NaN sentinel: record it as 0
                // with its visit count 0 so the trace stays valid JSON.
                q: if r.q.is_finite() { r.q } else { 0.0 },
            })
            .collect();
        self.steps.push(StepRecord {
            t,
            action: self.labels.action_label(step.action),
            observation: self.labels.observation_summary(step.observation),
            base_reward: step.reward,
            hypothesis_probs: step.next_belief.hypothesis_probs(),
            root,
            queries: step.plan.queries,
            plan_time_s: step.plan.elapsed.as_secs_f64(),
            plan_change: self.labels.plan_change(t, step.action),
            recoveries: step.update.recoveries.len(),
        });
        Ok(())
    }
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
