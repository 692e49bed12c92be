//! The MDH decision metrics of an episode (the columns of the paper's Table 1), computed by an
//! [`Observer`] of the loop rather than inside it.

use crate::SimError;
use crate::episode::{EpisodeEnd, Observer, Step, stream};
use mdh_core::{DecisionRule, JointBelief, MdhBmdp, Pomdp, Updater, derive_seed, rng_from_seed};
use rand::RngExt;

/// The decision of an episode. (Serde derives behind the `serde` feature.)
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DecisionRecord {
    /// The step `t` of the belief at which `max b_H >= 1 - eps` first held.
    pub t: usize,
    /// The decided hypothesis.
    pub hypothesis: usize,
    /// `max b_H` at the decision.
    pub probability: f64,
    /// Whether the decided hypothesis is the true one.
    pub correct: bool,
    /// Whether the decision was made by the deadline `tau`.
    pub in_time: bool,
}

/// The metrics of one episode. (Serde derives behind the `serde` feature, with these field
/// names.)
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct EpisodeMetrics {
    /// The true hypothesis index of this episode.
    pub true_hypothesis: usize,
    /// Steps taken (actions executed).
    pub steps: usize,
    /// Discounted cumulative base reward with the true states, `sum_t gamma^t r_t`.
    pub discounted_base_reward: f64,
    /// Undiscounted cumulative base reward.
    pub total_base_reward: f64,
    /// The decision, if one was made.
    pub decision: Option<DecisionRecord>,
    /// Correct decision by `tau`.
    pub success_in_time: bool,
    /// Correct decision by the end of the episode.
    pub success_late: bool,
    /// `b_H` at the decision.
    pub probs_at_decision: Option<Vec<f64>>,
    /// `b_H` at the end of the episode.
    pub final_probs: Vec<f64>,
    /// Steps whose action changed the nominal plan.
    pub plan_changes: usize,
    /// Mean wall-clock planning time per step in seconds (non-deterministic).
    pub mean_plan_time_s: f64,
    /// Mean tree queries per step.
    pub mean_queries: f64,
    /// Filter recoveries over the episode.
    pub recoveries: usize,
}

/// Draws the true hypothesis from the prior with the episode's seed (its own sub-stream,
/// [`stream::TRUTH`]).
pub fn draw_true_hypothesis(prior: &[f64], seed: u64) -> usize {
    let mut rng = rng_from_seed(derive_seed(seed, &[stream::TRUTH]));
    let u: f64 = rng.random();
    let mut acc = 0.0;
    for (i, p) in prior.iter().enumerate() {
        acc += p;
        if u < acc {
            return i;
        }
    }
    prior.iter().rposition(|p| *p > 0.0).unwrap_or(0)
}

/// Whether an action departs from a problem's nominal plan at step `t` (`None` when the problem
/// has no nominal plan).
pub type PlanChange<'a, A> = &'a (dyn Fn(usize, &A) -> Option<bool> + Sync);

/// Computes [`EpisodeMetrics`] over an episode of the MDH-BMDP: the decision (`max b_H >= 1 - eps`,
/// correct, in time), `b_H` at the decision and at the end, plan changes, planning time and tree
/// queries per step, filter recoveries. A non-finite hypothesis probability is an error.
pub struct DecisionMetrics<'a, A> {
    truth: usize,
    rule: DecisionRule,
    plan_change: Option<PlanChange<'a, A>>,
    probs_at_decision: Option<Vec<f64>>,
    plan_changes: usize,
    plan_time: f64,
    queries: u64,
    recoveries: usize,
    metrics: Option<EpisodeMetrics>,
}

impl<'a, A> DecisionMetrics<'a, A> {
    /// Metrics for an episode whose true hypothesis is `truth`, decided by `rule`, with an
    /// optional plan-change test.
    pub fn new(truth: usize, rule: DecisionRule, plan_change: Option<PlanChange<'a, A>>) -> Self {
        Self {
            truth,
            rule,
            plan_change,
            probs_at_decision: None,
            plan_changes: 0,
            plan_time: 0.0,
            queries: 0,
            recoveries: 0,
            metrics: None,
        }
    }

    /// The metrics, once the episode has ended.
    pub fn into_metrics(self) -> Option<EpisodeMetrics> {
        self.metrics
    }
}

impl<W, U> Observer<W, MdhBmdp<U>> for DecisionMetrics<'_, W::Action>
where
    W: Pomdp,
    U: Updater<Model = W>,
{
    fn on_start(&mut self, _: &W::State, b: &JointBelief<U::Belief>) -> Result<(), SimError> {
        self.probs_at_decision = b.decision().map(|_| b.hypothesis_probs());
        Ok(())
    }

    fn on_step(&mut self, step: &Step<'_, W, MdhBmdp<U>>) -> Result<(), SimError> {
        let (b, b_next) = (step.belief, step.next_belief);
        let probs = b_next.hypothesis_probs();
        if let Some(p) = probs.iter().find(|p| !p.is_finite()) {
            return Err(mdh_core::Error::Model(format!(
                "hypothesis probability is {p} at step {}: non-finite values are not recorded",
                b.t()
            ))
            .into());
        }
        if b.decision().is_none() && b_next.decision().is_some() {
            self.probs_at_decision = Some(probs);
        }
        if self
            .plan_change
            .is_some_and(|f| f(b.t(), step.action) == Some(true))
        {
            self.plan_changes += 1;
        }
        self.plan_time += step.plan.elapsed.as_secs_f64();
        self.queries += step.plan.queries;
        self.recoveries += step.update.recoveries.len();
        Ok(())
    }

    fn on_end(&mut self, end: &EpisodeEnd, b: &JointBelief<U::Belief>) -> Result<(), SimError> {
        let decision = b.decision().map(|d| DecisionRecord {
            t: d.t,
            hypothesis: d.hypothesis,
            probability: d.probability,
            correct: d.hypothesis == self.truth,
            in_time: self.rule.in_time(&d),
        });
        let steps = end.steps;
        let per_step = |x: f64| if steps == 0 { 0.0 } else { x / steps as f64 };
        self.metrics = Some(EpisodeMetrics {
            true_hypothesis: self.truth,
            steps,
            discounted_base_reward: end.discounted_reward,
            total_base_reward: end.total_reward,
            success_in_time: decision.as_ref().is_some_and(|d| d.correct && d.in_time),
            success_late: decision.as_ref().is_some_and(|d| d.correct),
            decision,
            probs_at_decision: self.probs_at_decision.take(),
            final_probs: b.hypothesis_probs(),
            plan_changes: self.plan_changes,
            mean_plan_time_s: per_step(self.plan_time),
            mean_queries: per_step(self.queries as f64),
            recoveries: self.recoveries,
        });
        Ok(())
    }
}
